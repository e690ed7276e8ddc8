"""What the command groups share: the one-line error, the checks of common option values, and the
option types that several commands declare alike (typer's ``Annotated`` options).

Errors a user can cause (a bad path, a missing file, an unknown name) print one ``error: ...``
line and exit 2 (``fail``); they never end in a traceback.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

import typer

if TYPE_CHECKING:
    from tqdm import tqdm

    from vsgm_bench.agents.base import ActionLevel, Track
    from vsgm_bench.evaluation.metrics import Accounting

Choice = TypeVar("Choice", bound=StrEnum)

Tasks = Annotated[list[str], typer.Option("--tasks", help="Task types (ALFRED names or env ids), or all.")]
"""``--tasks``: read with ``task_names``."""
Workers = Annotated[int, typer.Option(min=1, help="Processes; the outputs do not depend on it.")]
Width = Annotated[int, typer.Option(min=16, help="Head-camera width in pixels.")]
Height = Annotated[int, typer.Option(min=16, help="Head-camera height in pixels.")]
Checkpoint = Annotated[
    Path | None, typer.Option(help="The agent's checkpoint (learned agents; default: the shipped one).")
]
TrackName = Annotated[
    str,
    typer.Option(
        "--track",
        metavar="oracle|rgbd|rgb",
        help="Low level: what the agent may see; the env is made without what the track forbids "
        "(oracle: every channel, the simulator's segmentation included; rgbd: RGB-D, camera, poses; rgb: RGB only).",
    ),
]
"""``--track``: read with ``track_and_perception``."""
PerceptionName = Annotated[
    str | None,
    typer.Option(
        "--perception",
        help="Learned agents (seq2seq, moca, vsgm): the perception source (oracle, sgg); default the "
        "checkpoint's, sgg in the rgbd track.",
    ),
]
AgentOptions = Annotated[
    list[str] | None,
    typer.Option(
        "--agent-option",
        metavar="KEY=VALUE",
        help="A keyword of the agent's factory (repeat), e.g. use_prior=false for modular; bool (true/false), "
        "int, float and str keywords; recorded in the manifest.",
    ),
]
"""``--agent-option``: read with ``parse_agent_options``."""
Splits = Annotated[list[str], typer.Option("--split", help="Splits (repeat).")]
"""A repeatable ``--split``: each checked with ``check_split``."""
RayAddress = Annotated[
    str | None,
    typer.Option(
        "--ray",
        metavar="ADDRESS",
        help="Run the work as Ray tasks on the head at HOST:PORT (every node sees the same folders), or on a "
        "one-machine Ray: local; the outputs do not depend on it.",
    ),
]
"""``--ray``: checked with ``check_ray``."""


def fail(message: str) -> None:
    """Prints a one-line error and exits with status 2."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code=2)


def check_ray(address: str | None) -> None:
    """``--ray``: an address that parses and where a Ray head answers (``core.workers.check_ray_address``),
    checked before any work starts; a one-line error otherwise."""
    if address is None:
        return
    from vsgm_bench.core.workers import RayAddressError, check_ray_address

    try:
        check_ray_address(address)
    except RayAddressError as err:
        fail(str(err))


def task_names(tasks: list[str]) -> list[str]:
    """ALFRED task-type names for the ``--tasks`` values (ALFRED names, env ids or ``all``), in
    order, without repeats."""
    from vsgm_bench.tasks.definitions import TASK_TYPES

    by_id = {t.env_id: name for name, t in TASK_TYPES.items()}
    chosen = []
    for name in tasks:
        if name == "all":
            chosen.extend(TASK_TYPES)
        elif name in TASK_TYPES or name in by_id:
            chosen.append(by_id.get(name, name))
        else:
            fail(f"unknown task {name!r}; choose ALFRED names or env ids: {', '.join(by_id)}")
    return list(dict.fromkeys(chosen))


def per_type_caps(values: list[str], chosen: list[str]) -> dict[str, int] | None:
    """``--per-type``'s caps for the chosen task types: ``N`` (or ``all=N``) caps every type, ``TYPE=N``
    (an ALFRED name or env id) one type, over the plain ``N``; None when none is given (all listed)."""
    caps: dict[str, int] = {}
    default = None
    for value in values:
        name, _, count = value.rpartition("=")
        if not count.isdecimal() or int(count) < 1:
            fail(f"--per-type {value!r}: give N or TYPE=N with a whole number N >= 1")
        if name in ("", "all"):
            default = int(count)
            continue
        (task,) = task_names([name])
        if task not in chosen:
            fail(f"--per-type {value!r}: {task} is not one of the --tasks ({', '.join(chosen)})")
        caps[task] = int(count)
    chosen_caps = {task: caps.get(task, default) for task in chosen}
    return {task: cap for task, cap in chosen_caps.items() if cap is not None} or None


def check_agent(agent: str, checkpoint: Path | None, track: str | None = None, perception: str | None = None) -> None:
    """A registered agent and, for a learned one, a readable checkpoint of its own kind (given, or
    shipped) and a perception source that loads; with a ``track``, a low-level agent that reads
    only what the track gives (``agents.base.check_track``): checked before any episode starts, so
    that a bad one is a one-line error."""
    from vsgm_bench.agents import AGENTS
    from vsgm_bench.agents.base import LEARNED_AGENTS, ActionLevel, AgentRequirements, Track, check_track
    from vsgm_bench.agents.perception import SGGPerception
    from vsgm_bench.agents.skills.bc import AGENT_NAME as SKILL_BC

    if agent not in AGENTS:
        fail(f"unknown agent {agent!r}; registered agents: {', '.join(sorted(AGENTS))}")
    if checkpoint is not None and not checkpoint.exists():
        fail(f"checkpoint {checkpoint} does not exist")
    requirements: AgentRequirements | None = getattr(AGENTS[agent], "requirements", None)
    try:
        if agent in LEARNED_AGENTS:
            from vsgm_bench.agents.learned import learned_requirements

            requirements = learned_requirements(agent, checkpoint, perception)
        elif agent == SKILL_BC:
            from vsgm_bench.agents.skills.bc import load_skill_bc

            load_skill_bc(checkpoint)
        elif perception is not None:  # an agent that perceives through a source of its choice (modular)
            from vsgm_bench.agents import make_agent

            requirements = make_agent(agent, perception=perception).requirements
        if perception == SGGPerception.name:  # the SGG model loads here: a missing or mismatched one fails now
            from vsgm_bench.agents.perception.sgg import load_shipped_predictor

            load_shipped_predictor()
    except ValueError as err:
        fail(str(err))
    offers_sgg = (
        agent in LEARNED_AGENTS
        and track is not None
        and perception != SGGPerception.name
        and SGGPerception.channels <= Track(track).channels
    )
    hint = f"run it with --perception {SGGPerception.name} (the learned SGG on RGB-D)" if offers_sgg else ""
    if track is not None and requirements is not None and requirements.level == ActionLevel.LOW:
        try:
            check_track(agent, requirements, Track(track), hint)
        except ValueError as err:
            fail(str(err))


def parse_choice(kind: type[Choice], name: str, what: str) -> Choice:
    """The member of the string enum ``kind`` named ``name`` (in any case), else a one-line error
    naming ``what`` and the choices."""
    try:
        return kind(name.lower())
    except ValueError:
        fail(f"unknown {what} {name!r}; choose from {', '.join(kind)}")


def takes_perception(agent: str) -> bool:
    """Whether the registered ``agent`` is made with a perception source (``perception=``)."""
    import inspect

    from vsgm_bench.agents import AGENTS

    return agent in AGENTS and "perception" in inspect.signature(AGENTS[agent]).parameters


def track_and_perception(
    agent: str, checkpoint: Path | None, track: str, perception: str | None
) -> tuple[Track, str | None]:
    """The ``--track`` and the ``--perception`` of an agent that perceives (the learned agents, the
    modular agent: ``sgg`` by default in the rgbd track), with ``check_agent`` passed: a one-line
    error before any episode otherwise."""
    from vsgm_bench.agents.base import Track
    from vsgm_bench.agents.perception import SGGPerception

    chosen = parse_choice(Track, track, "track")
    perceives = takes_perception(agent)
    if perception is not None and not perceives:
        fail(f"--perception is an option of the learned agents and the modular agent, which perceive; not of {agent}")
    if perceives and perception is None and chosen == Track.RGBD:
        perception = SGGPerception.name
    check_agent(agent, checkpoint, chosen, perception)
    return chosen, perception


def writable_dir(path: Path) -> Path:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".vsgm-write-test"
        probe.touch()
        probe.unlink()
    except OSError as err:
        fail(f"cannot write to {path}: {err.strerror}")
    return path


def parse_accounting(name: str) -> Accounting:
    """The ``metrics.Accounting`` named ``name`` (``--accounting``)."""
    from vsgm_bench.evaluation.metrics import Accounting

    return parse_choice(Accounting, name, "accounting")


def parse_level(
    name: str,
    agent: str,
    split: str,
    subset: str | None,
    subgoals: bool,
    accounting: Accounting,
    resolution: int | None,
) -> ActionLevel:
    """The ``--level`` named ``name``, checked against the agent's own level and the options that
    belong to one level only."""
    from vsgm_bench.agents.base import ActionLevel, agent_level
    from vsgm_bench.evaluation.metrics import Accounting

    level = parse_choice(ActionLevel, name, "level")
    own = agent_level(agent)
    if own != level:
        fail(f"agent {agent} acts through the {own} level; run it with --level {own}")
    if level != ActionLevel.LOW:
        if subgoals:
            fail(f"--subgoals is ALFRED's subgoal evaluation of the low level; the {level} level has none")
        if accounting != Accounting.BENCHMARK:
            fail(f"--accounting counts low-level steps; the {level} level counts its own steps")
        if subset is not None:
            from vsgm_bench.tasks.skills.subsets import load_subset

            try:
                load_subset(split, subset)
            except ValueError as err:
                fail(str(err))
    else:
        for option, value in (("--subset", subset), ("--resolution", resolution)):
            if value is not None:
                fail(f"{option} is an option of the skill and text levels (--level skill or text)")
    return level


LLM_FLAGS = {"timeout_s": "--llm-timeout", "backoff_s": "--llm-backoff"}
"""The ``--llm-*`` flag of each ``agents.skills.chat.LlmSettings`` field whose flag is not its name's."""

LlmImages = Annotated[
    bool | None,
    typer.Option(
        "--llm-images/--no-llm-images",
        help="The llm agent (skill level): send the head image (default) or not, for text-only models.",
    ),
]
LlmJsonSchema = Annotated[
    bool | None,
    typer.Option(
        "--llm-json-schema/--no-llm-json-schema",
        help="The llm agents: send the reply's JSON schema as a response format (default), or spell its "
        "fields out in the prompt (servers that reject response_format).",
    ),
]
LlmTimeout = Annotated[
    float | None,
    typer.Option("--llm-timeout", min=0.001, metavar="SECONDS", help="The llm agents: one request's limit (120)."),
]
LlmMaxTokens = Annotated[
    int | None, typer.Option("--llm-max-tokens", min=1, help="The llm agents: reply tokens (2048).")
]
LlmTemperature = Annotated[
    float | None, typer.Option("--llm-temperature", min=0.0, max=2.0, help="The llm agents: sampling temperature (0).")
]
LlmExamples = Annotated[
    int | None,
    typer.Option(
        "--llm-examples",
        min=0,
        metavar="N",
        help="The llm agents: the first N in-context examples (default all; --subset long_horizon shows the "
        "skill level's set written for long chains).",
    ),
]
LlmMaxFailures = Annotated[
    int | None,
    typer.Option(
        "--llm-max-failures",
        min=1,
        metavar="N",
        help="The llm agents: give up after N unusable replies in a row (default: ask again until the "
        "episode's 10 invalid actions, as EB does).",
    ),
]
LlmRetries = Annotated[
    int | None,
    typer.Option(
        "--llm-retries",
        min=0,
        help="The llm agents: retries of a request after a connection error, HTTP 429/5xx or a timeout (3).",
    ),
]
LlmBackoff = Annotated[
    float | None,
    typer.Option(
        "--llm-backoff", min=0.0, metavar="SECONDS", help="The llm agents: the first retry's wait, doubled after (2)."
    ),
]


def llm_agent_for(agent: str, level: str) -> str:
    """The agent that ``--agent`` names at ``--level``: ``llm`` is the skill level's planner and, at
    the text level, ``text-llm`` (``agents.skills.chat.LLM_AGENTS``); any other name is itself."""
    from vsgm_bench.agents.skills.chat import LLM_AGENTS

    return LLM_AGENTS.get(level.lower(), agent) if agent == LLM_AGENTS["skill"] else agent


def llm_options(
    agent: str,
    base_url: str | None,
    model: str | None,
    api_key_env: str | None = None,
    **settings: object,
) -> dict[str, object]:
    """The options of a language-model agent (``llm``, ``text-llm``), as ``run.json`` keeps them:
    those given (not None), the server's required, any of them refused for another agent.
    ``settings``: the other ``agents.skills.chat.LlmSettings`` fields, by name, checked by making
    the settings (a value out of range is a one-line error). A named ``api_key_env``
    (``--llm-api-key-env``) must be set and is checked against ``base_url`` here, before any
    episode (``agents.skills.chat.api_key_headers``: a key goes only over https or to a loopback host)."""
    import os

    from vsgm_bench.agents.skills.chat import LLM_AGENTS, LlmSettings, api_key_headers

    options = {"base_url": base_url, "model": model, "api_key_env": api_key_env, **settings}
    given = {key: value for key, value in options.items() if value is not None}
    flags = [LLM_FLAGS.get(key, f"--llm-{key.replace('_', '-')}") for key in given]
    if agent not in LLM_AGENTS.values():
        if given:
            fail(f"{', '.join(flags)}: options of the llm agent, not of {agent}")
        return given
    missing = [f"--llm-{key.replace('_', '-')}" for key in ("base_url", "model") if key not in given]
    if missing:
        fail(f"the llm agent needs {' and '.join(missing)}")
    if agent == LLM_AGENTS["text"] and "images" in given:
        fail("--llm-images/--no-llm-images: the text level's llm agent sends no image")
    try:
        LlmSettings(**given)
    except ValueError as err:
        fail(str(err))
    if api_key_env is not None:
        if not os.environ.get(api_key_env):
            fail(f"--llm-api-key-env {api_key_env}: the environment variable ${api_key_env} is not set")
        try:
            api_key_headers(given["base_url"], api_key_env)
        except ValueError as err:
            fail(str(err))
    return given


def check_llm_server(agent: str, options: dict[str, object]) -> None:
    """Before a language-model agent's first episode: the agent made with ``options`` (a setting it
    refuses is a one-line error) and one short request to its server (``ChatClient.preflight``),
    whose failure (unreachable, an unknown model, a rejected response format) is a one-line error
    naming the URL and the server's answer."""
    from vsgm_bench.agents import make_agent

    try:
        problem = make_agent(agent, **options).client.preflight()
    except ValueError as err:
        fail(str(err))
    if problem is not None:
        fail(problem)


def clocked_progress(bar: tqdm) -> Callable[[int, int], None]:
    """A ``progress(done, total)`` callback for ``bar`` whose clock (rate, ETA) starts at its first
    report: what was done before (resumed from a record, or while an env was built) does not count."""
    started = False

    def progress(done: int, total: int) -> None:
        nonlocal started
        if not started:
            started = True
            bar.reset(total)
            bar.initial = done
        bar.update(done - bar.n)

    return progress


def check_split(split: str) -> None:
    from vsgm_bench.envs.floor_plans import SPLITS

    if split not in SPLITS:
        fail(f"unknown split {split!r}; choose from {', '.join(SPLITS)}")


OPTION_TYPES: dict[str, Callable[[str], Any]] = {
    "bool": lambda text: {"true": True, "false": False}[text.lower()],
    "int": int,
    "float": float,
    "str": str,
}
"""How a ``--agent-option`` value is read, by its keyword's annotation (``X | None`` read as ``X``)."""

OWN_FLAG_KEYWORDS = {"perception": "--perception", "checkpoint": "--checkpoint"}
"""Agent keywords that ``run`` sets from options of their own (checked against the track, digested)."""


def _annotation_name(annotation: Any) -> str:
    """A keyword annotation's type name, ``X | None`` as ``X`` (a string under postponed annotations)."""
    text = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", str(annotation))
    parts = [part.strip() for part in text.split("|") if part.strip() != "None"]
    return parts[0] if len(parts) == 1 else text


def parse_agent_options(agent: str, values: list[str], taken: Mapping[str, Any]) -> dict[str, Any]:
    """``--agent-option KEY=VALUE``s: each KEY a keyword parameter of ``agent``'s registered factory
    whose annotation is in ``OPTION_TYPES``, its VALUE converted by it; a key set by another option
    (``taken``, ``OWN_FLAG_KEYWORDS``) is refused. One-line error naming the bad key or value."""
    if not values:
        return {}
    import inspect

    from vsgm_bench.agents import AGENTS

    if agent not in AGENTS:
        fail(f"unknown agent {agent!r}; registered agents: {', '.join(sorted(AGENTS))}")
    keyword = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    parameters = {
        name: _annotation_name(p.annotation)
        for name, p in inspect.signature(AGENTS[agent]).parameters.items()
        if p.kind in keyword
    }
    settable = sorted(n for n, kind in parameters.items() if kind in OPTION_TYPES and n not in OWN_FLAG_KEYWORDS)
    options: dict[str, Any] = {}
    for value in values:
        key, equals, text = value.partition("=")
        if not equals or not key:
            fail(f"--agent-option {value!r} is not KEY=VALUE")
        if key in OWN_FLAG_KEYWORDS or key in taken:
            fail(f"--agent-option {key}: set by its own option ({OWN_FLAG_KEYWORDS.get(key, 'an --llm-* option')})")
        if key not in parameters:
            fail(f"--agent-option {key}: agent {agent!r} has no such keyword; it takes {', '.join(settable) or 'none'}")
        kind = parameters[key]
        if kind not in OPTION_TYPES:
            fail(f"--agent-option {key}: a {kind} cannot be given on the command line; it takes {', '.join(settable)}")
        try:
            options[key] = OPTION_TYPES[kind](text)
        except (KeyError, ValueError):
            article = "an" if kind == "int" else "a"
            fail(f"--agent-option {key}={text}: not {article} {kind}{' (true or false)' if kind == 'bool' else ''}")
    return options
