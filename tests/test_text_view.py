"""ALFWorld's text view (tasks/skills/text.py): the welcome text and admissible commands of a start
state, each command's feedback and "Nothing happens.", closed receptacles, the env's limit and
checker, and the text agents."""

from __future__ import annotations

from dataclasses import replace

import pytest
from gymnasium.utils.env_checker import check_env

from vsgm_bench.agents.base import ActionLevel, AgentTask, make_agent
from vsgm_bench.evaluation.skill import aggregate_skill_results, evaluate_skill_agent, evaluate_skill_episode
from vsgm_bench.tasks.episodes import load_episodes
from vsgm_bench.tasks.expert import put_lands_in_view, put_view
from vsgm_bench.tasks.skills.text import NOTHING_HAPPENS, WELCOME, TextEnv, listing, make_text_env


def evaluate_text_episode(env, agent, episode):
    return evaluate_skill_episode(env, agent, episode, level=ActionLevel.TEXT)


SIMPLE = 0
"""valid_seen's pick_and_place_simple-Tomato-None-Fridge-13: a kitchen with a closed fridge."""
MOVABLE, TWO, LIGHT, HEAT_SLICED, COOL, CLEAN = 10, 20, 30, 42, 50, 60
"""valid_seen's first episodes of the movable-receptacle, pick-two, look-at, cool and clean types,
and a heat episode with a slice (pick_heat_then_place_in_recep-BreadSliced-None-CounterTop-28)."""
SIMPLE_START = (
    "go to cabinet 1",
    "go to cabinet 2",
    "go to coffeemachine 1",
    "go to countertop 1",
    "go to countertop 2",
    "go to drawer 1",
    "go to fridge 1",
    "go to garbagecan 1",
    "go to microwave 1",
    "go to shelf 1",
    "go to sinkbasin 1",
    "go to stoveburner 1",
    "go to toaster 1",
    "help",
    "inventory",
    "look",
)
"""SIMPLE's admissible commands as it starts: every location, and the commands without a place."""
FRIDGE_CONTENTS = "a bread 1, a cup 1, a plate 1, a plate 2, a pan 1, and a pot 1"


@pytest.fixture(scope="module")
def env():
    # a reset without an episode option (the checker's) gives SIMPLE: no floor plan rebuilt for it
    text_env = make_text_env(split="valid_seen", episode=SIMPLE)
    yield text_env
    text_env.close()


def say(env: TextEnv, command: str) -> tuple[str, bool, dict]:
    obs, _, terminated, _, info = env.step(command)
    assert obs["text"] == info["feedback"] and obs["admissible_commands"] == info["admissible_commands"]
    return obs["text"], terminated, info


def test_listing_is_textworlds():
    assert listing([]) == "nothing"
    assert listing(["apple 1"]) == "a apple 1"
    assert listing(["apple 1", "egg 2"]) == "a apple 1, and a egg 2"
    assert listing(["apple 1", "egg 2", "cup 1"]) == "a apple 1, a egg 2, and a cup 1"


def test_start_state_text_and_admissible_commands(env):
    obs, info = env.reset(seed=0, options={"episode": SIMPLE})
    assert obs["admissible_commands"] == SIMPLE_START == info["admissible_commands"]
    locations = listing([command.removeprefix("go to ") for command in SIMPLE_START if command.startswith("go to ")])
    assert obs["text"] == (
        f"{WELCOME}\n\nYou are in the middle of a room. Looking quickly around you, you see {locations}.\n\n"
        "Your task is to: Place a tomato in the refrigerator."
    )
    assert obs["goal"] == "Place a tomato in the refrigerator." and info["goal_conditions"] == (0, 1)
    assert say(env, "look")[0] == f"You are in the middle of a room. Looking quickly around you, you see {locations}."
    assert say(env, "inventory")[0] == "You are not carrying anything."


def test_each_command_and_nothing_happens(env):
    env.reset(seed=0, options={"episode": SIMPLE})
    text, _, info = say(env, "take tomato 1 from countertop 2")  # not there yet
    assert text == NOTHING_HAPPENS and not info["last_skill_success"] and info["invalid_actions"] == 1
    assert say(env, "jump")[0] == NOTHING_HAPPENS
    text, _, info = say(env, "go to countertop 2")
    assert text.startswith("You arrive at countertop 2. On the countertop 2, you see a apple 1, a tomato 1, ")
    assert info["last_skill_success"] and info["low_level_steps"] > 0 and info["invalid_actions"] == 2
    assert "take tomato 1 from countertop 2" in info["admissible_commands"]
    assert "go to countertop 2" not in info["admissible_commands"]  # where it is already
    assert say(env, "look")[0] == "You are facing the countertop 2. Next to it, you see nothing."
    assert say(env, "examine tomato 1")[0] == "There's nothing special about tomato 1."
    assert say(env, "take tomato 1 from countertop 2")[0] == "You pick up the tomato 1 from the countertop 2."
    assert env.world.held == "Tomato|1"
    text, _, info = say(env, "inventory")
    assert text == "You are carrying: a tomato 1."
    assert not any(c.startswith("take ") for c in info["admissible_commands"])  # the hand is full
    assert say(env, "take apple 1 from countertop 2")[0] == NOTHING_HAPPENS
    assert say(env, "go to microwave 1")[0] == "You arrive at microwave 1. The microwave 1 is closed."
    assert say(env, "heat tomato 1 with microwave 1")[0] == "You heat the tomato 1 using the microwave 1."
    assert env.world.held == "Tomato|1" and "Tomato|1" in env.world.heated
    assert say(env, "examine tomato 1")[0] == "This is a hot tomato 1."
    assert say(env, "go to fridge 1")[0] == "You arrive at fridge 1. The fridge 1 is closed."
    assert say(env, "move tomato 1 to fridge 1")[0] == NOTHING_HAPPENS  # closed
    text, _, info = say(env, "cool tomato 1 with fridge 1")
    assert text == "You cool the tomato 1 using the fridge 1." and "Tomato|1" in env.world.cooled
    assert say(env, "examine tomato 1")[0] == "This is a cold tomato 1."
    text, terminated, info = say(env, "put tomato 1 in/on fridge 1")  # the older grammar's put, still closed
    assert text == NOTHING_HAPPENS and not terminated
    opened = say(env, "open fridge 1")[0]
    assert opened == f"You open the fridge 1. The fridge 1 is open. In it, you see {FRIDGE_CONTENTS}."
    assert say(env, "close fridge 1")[0] == "You close the fridge 1."
    assert say(env, "open fridge 1")[0].startswith("You open the fridge 1.")
    text, terminated, info = say(env, "put tomato 1 in/on fridge 1")
    assert text == "You move the tomato 1 to the fridge 1."
    assert terminated and info["success"] and info["goal_conditions"] == (1, 1) and info["progress"] == 1.0
    assert info["invalid_actions"] == 5 and info["skill_steps"] == 20


def test_closed_receptacle_contents_are_hidden(env):
    env.reset(seed=0, options={"episode": SIMPLE})
    text, _, info = say(env, "go to fridge 1")
    assert text == "You arrive at fridge 1. The fridge 1 is closed."
    assert say(env, "examine fridge 1")[0] == "The fridge 1 is closed."
    commands = say(env, "look")[2]["admissible_commands"]
    assert "open fridge 1" in commands and "close fridge 1" not in commands
    assert not any(c.startswith(("take ", "examine bread")) for c in commands)
    assert say(env, "take bread 1 from fridge 1")[0] == NOTHING_HAPPENS
    text, _, info = say(env, "open fridge 1")
    assert "take bread 1 from fridge 1" in info["admissible_commands"]
    assert say(env, "examine fridge 1")[0] == f"The fridge 1 is open. In it, you see {FRIDGE_CONTENTS}."


def test_step_limit_and_bad_actions(env):
    short = TextEnv(env.task_env, max_steps=3)
    short.reset(seed=0, options={"episode": SIMPLE})
    ends = [short.step("look")[3] for _ in range(3)]
    assert ends == [False, False, True]
    with pytest.raises(ValueError, match="a command is a string"):
        env.step(3)
    with pytest.raises(ValueError, match="max_steps must be at least 1"):
        TextEnv(env.task_env, max_steps=0)


def test_text_env_passes_the_checker(env):
    check_env(env, skip_render_check=True)


@pytest.mark.parametrize(
    ("episode", "feedback"),
    [
        (SIMPLE, "You move the tomato 1 to the fridge 1."),
        (MOVABLE, "You move the cd 1 to the box 1."),
        (TWO, "You move the creditcard 1 to the sofa 1."),
        (LIGHT, "You turn on the desklamp 1."),
        (HEAT_SLICED, "You sliced the bread 1 with the knife 1."),
        (COOL, "You cool the egg 1 using the fridge 1."),
        (CLEAN, "You clean the cloth 1 using the sinkbasin 1."),
    ],
)
def test_text_expert_solves_episodes_of_several_types(env, episode, feedback):
    result = evaluate_text_episode(env, make_agent("text-expert"), episode)
    assert result.success and result.invalid_actions == 0 and not result.empty_plan
    assert result.task_type == load_episodes("valid_seen")[episode].params.task_type
    assert feedback in [step.feedback for step in result.trace]


def test_text_random_is_seeded_and_admissible(env):
    short = TextEnv(env.task_env, max_steps=4)
    runs = [evaluate_text_episode(short, make_agent("text-random", seed=3), SIMPLE) for _ in range(2)]
    assert runs[0].trace == runs[1].trace and runs[0].steps == 4
    assert all(step.feedback != NOTHING_HAPPENS for step in runs[0].trace)  # an admissible command did its part


def test_agents_of_other_levels_and_the_unprivileged_expert(env):
    with pytest.raises(ValueError, match="acts through the skill level"):
        evaluate_text_episode(env, make_agent("skill-random"), SIMPLE)
    with pytest.raises(ValueError, match="privileged"):
        make_agent("text-expert").reset(AgentTask(goal="", instructions=(), env=None))


@pytest.mark.slow
def test_text_expert_solves_every_valid_seen_episode():
    results = evaluate_skill_agent("text-expert", "valid_seen", level=ActionLevel.TEXT)
    assert len(results) == len(load_episodes("valid_seen"))
    assert [r.episode_name for r in results if not r.success] == []
    assert aggregate_skill_results(results)["all"]["invalid_actions"] == 0


def test_the_text_expert_stops_when_a_command_of_its_plan_failed():
    """After "Nothing happens." the rest of its plan does not hold (tests_unseen's dish sponge, not
    picked up again after a clean, is moved two commands later): the plan ends (None). A command
    that is not admissible after a success is a bug of the plan and raises."""
    expert = make_agent("text-expert")
    expert.commands_run = 0
    expert.plan = iter(["go to countertop 1", "move dishsponge 1 to countertop 1"])
    assert expert.act({"text": NOTHING_HAPPENS, "admissible_commands": ("go to countertop 1",)}) is None
    expert.plan = iter(["move dishsponge 1 to countertop 1"])
    with pytest.raises(ValueError, match="is not admissible here"):
        expert.act({"text": "You arrive at countertop 1.", "admissible_commands": ("look",)})


def test_a_treated_object_is_put_where_it_lands_in_view():
    """tests_unseen's dish sponge: put into the basin from the pose where ``go to sinkbasin`` arrives,
    it lands out of every view and ``clean`` could not take it out again; the clean puts it from
    the nearest pose whose put lands in view (``put_view``), which leaves the world as it was."""
    episodes = load_episodes("tests_unseen")
    index = next(i for i, e in enumerate(episodes) if e.id.endswith("DishSponge-None-CounterTop-404/5"))
    env = make_text_env(split="tests_unseen", episode=index)
    try:
        env.reset(seed=0, options={"episode": index})
        for command in ("go to bathtubbasin 1", "take dishsponge 1 from bathtubbasin 1", "go to sinkbasin 1"):
            say(env, command)
        basin, sponge, here = env.location, env.held(), replace(env.sim.nav)
        assert not put_lands_in_view(env.sim, basin)
        view = put_view(env.sim, basin)
        assert view is not None and view != here
        assert env.sim.nav == here and env.world.held == sponge.object_id
        text, _, _ = say(env, "clean dishsponge 1 with sinkbasin 1")
        assert text == "You clean the dishsponge 1 using the sinkbasin 1."
        assert env.world.held == sponge.object_id and sponge.object_id in env.world.cleaned
    finally:
        env.close()
