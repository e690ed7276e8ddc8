"""``skill-bc``: a skill-level planner learned offline by behaviour cloning (issue 17, item 5).

The track's learned non-LLM baseline: an instruction-to-skill-sequence model trained on
``skill-expert``'s runs of the train split (``tasks/skills/demos.py``). At each step it scores every
skill of the episode's list (``obs["skills"]``) from

* the goal: its words (``agents/vocabulary.py``, the low-level agents' vocabulary) through a
  bidirectional GRU, as ALFRED's Seq2Seq encodes its language (``models/model/seq2seq_im_mask.py``
  ``encode_lang``);
* the history: a GRU cell over the skills run so far and the success flag of each one's feedback,
  started from the goal's encoding;
* the skill, composed from its parts (``tasks/skills/names.py``'s ``Skill``): an embedding of its
  verb, the words of its object type (``CellPhone`` -> ``cellphone``, ``cell``, ``phone``, in the
  goal's vocabulary) and its instance number (``Cabinet_3`` -> 3), plus the goal words the skill
  attends to. A skill is thus scored by what it is, not by its position, so lists the model never
  saw are scored as well as the training ones.

Training (``train_skill_bc``) is cross-entropy over the episode's list at every expert step
(ALFRED's Seq2Seq loss on the action head, the list as the classes), with a validation loss on a
held-out share of the train episodes, in the loop every training shares (``agents/trainer.py``:
seeded, a tqdm bar, an atomic ``last.pt`` per epoch that a rerun resumes from, ``best.pt`` and
``history.json``); at the end it writes the final checkpoint (``best.pt``'s: the epoch of the lowest
validation loss, as MOCA picks its checkpoint; no optimizer state; vocabulary and model config
inside) and a JSON training log.
The expert's demos never fail a skill, so the history's failure flag would be untrained: at a
fraction ``failure_rate`` of the steps, training inserts a failed random skill of the list into the
history, and the target stays the expert's next skill (recover by carrying on with the plan).

Acting with feedback (``SkillBCAgent``): the skill just run and whether its feedback says it
succeeded (``SUCCESS_FEEDBACK``) enter the history before the next choice, and **a skill that
failed is not chosen again until some skill succeeds** (it is masked out; a success may have
changed what the failed skill would meet), so the agent never repeats the skill that just failed,
nor alternates between failing ones until EB-ALFRED's invalid-action limit; the next-best skill
(often another instance of the same type) is tried instead. The agent is not privileged: it reads
the observation's goal, skills and feedback only.
"""

from __future__ import annotations

import math
import random
import re
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from vsgm_bench.agents.base import ActionLevel, AgentDebug, AgentRequirements, AgentTask, register_agent
from vsgm_bench.agents.learned import load_checkpoint, shipped_checkpoint_path
from vsgm_bench.agents.trainer import (
    BEST_CHECKPOINT,
    EpochResult,
    LoopSettings,
    RunFiles,
    StepLoss,
    TrainerState,
    TrainMean,
    fit,
    resume_point,
)
from vsgm_bench.agents.vocabulary import Vocabulary, tokenize
from vsgm_bench.core.files import write_bytes, write_json
from vsgm_bench.tasks.skills.executor import SUCCESS_FEEDBACK
from vsgm_bench.tasks.skills.names import INSTANCE_SEPARATOR, Skill, Verb

AGENT_NAME = "skill-bc"
FINAL_CHECKPOINT = "skill_bc.pt"
"""The name of the final checkpoint ``train_skill_bc`` writes (and of the shipped one)."""
TRAINING_LOG = "training_log.json"
"""The JSON log ``train_skill_bc`` writes next to its checkpoints."""
VERBS = tuple(Verb)
"""The verbs in their embedding's order."""
_CAMEL = re.compile(r"[A-Z]+(?![a-z])|[A-Z][a-z]*|[a-z]+|[0-9]+")
"""The words of a CamelCase type name: ``CellPhone`` -> ``Cell``, ``Phone``; ``CD`` -> ``CD``."""
START, SUCCEEDED, FAILED = range(3)
"""The history's flag of a step: the episode's start (no skill run yet), a skill that succeeded, one that failed."""


def parse_skill(text: str) -> Skill:
    """The ``Skill`` of a skill text of the list (``find a Cabinet_2`` -> FIND, ``Cabinet_2``);
    ValueError for a text no verb of EB-ALFRED's starts."""
    for verb in sorted(VERBS, key=lambda v: -len(v.value)):
        if text == verb.value and not verb.takes_target:
            return Skill(verb)
        if verb.takes_target and text.startswith(verb.value + " "):
            return Skill(verb, text[len(verb.value) + 1 :])
    raise ValueError(f"{text!r} is not a skill text (no EB-ALFRED verb starts it)")


def split_target(target: str | None) -> tuple[str | None, int]:
    """A skill target's type and instance number: ``Cabinet_3`` -> (``Cabinet``, 3), ``Cabinet``
    -> (``Cabinet``, 1), None (a hand skill) -> (None, 0)."""
    if target is None:
        return None, 0
    name, _, number = target.rpartition(INSTANCE_SEPARATOR)
    if name and number.isdigit():
        return name, int(number)
    return target, 1


def type_words(type_name: str | None) -> list[str]:
    """The vocabulary words of an object type: its whole lower-cased name and its CamelCase parts
    (``CellPhone`` -> ``cellphone``, ``cell``, ``phone``), so that goals that write either match."""
    if type_name is None:
        return []
    words = tokenize(type_name) + tokenize(" ".join(_CAMEL.findall(type_name)))
    return list(dict.fromkeys(words))


@dataclass(frozen=True)
class SkillBCConfig:
    """The model's sizes (saved in its checkpoint)."""

    vocab_size: int
    word_dim: int = 64
    hidden: int = 128
    max_instance: int = 16
    """Instance numbers above this share its embedding."""
    dropout: float = 0.1


@dataclass(frozen=True)
class SkillBCTrainConfig:
    """A ``train_skill_bc`` run (saved in its checkpoints; resuming needs the same values, epochs aside)."""

    epochs: int = 12
    seed: int = 0
    lr: float = 2e-3
    batch_size: int = 8
    """Episodes per optimizer step."""
    valid_fraction: float = 0.1
    """The share of the train episodes held out for the validation loss."""
    failure_rate: float = 0.15
    """The share of steps before which a failed random skill is inserted into the history."""
    success_only: bool = True
    """Train only on the demos whose episode the expert solved."""
    word_dim: int = 64
    hidden: int = 128
    threads: int = 1


@dataclass(frozen=True)
class EncodedSkills:
    """An episode's skill list as the model's inputs."""

    verbs: torch.Tensor
    """(S,) verb ids (``VERBS``)."""
    words: torch.Tensor
    """(S, W) type word ids, 0-padded (none for the hand skills)."""
    instances: torch.Tensor
    """(S,) instance numbers, 0 for the hand skills, capped at ``max_instance``."""


def encode_skills(skills: tuple[str, ...] | list[str], vocab: Vocabulary, max_instance: int) -> EncodedSkills:
    """The model's inputs for a skill list (texts)."""
    verbs, words, instances = [], [], []
    for text in skills:
        skill = parse_skill(text)
        type_name, number = split_target(skill.target)
        verbs.append(VERBS.index(skill.verb))
        words.append(torch.tensor(vocab.ids(type_words(type_name)) or [0], dtype=torch.long))
        instances.append(min(number, max_instance))
    return EncodedSkills(
        torch.tensor(verbs),
        nn.utils.rnn.pad_sequence(words, batch_first=True),
        torch.tensor(instances),
    )


class SkillBCModel(nn.Module):
    """Scores an episode's skills at every step from the goal and the history of skills run."""

    def __init__(self, config: SkillBCConfig):
        super().__init__()
        self.config = config
        d, h = config.word_dim, config.hidden
        self.words = nn.Embedding(config.vocab_size, d, padding_idx=0)
        self.goal_rnn = nn.GRU(d, h // 2, batch_first=True, bidirectional=True)
        self.verbs = nn.Embedding(len(VERBS), d)
        self.instances = nn.Embedding(config.max_instance + 1, d)
        self.skill = nn.Sequential(nn.Linear(3 * d, h), nn.Tanh())
        self.flags = nn.Embedding(3, d)
        self.start = nn.Linear(h, h)
        self.history = nn.GRUCell(h + d, h)
        self.attend = nn.Linear(h, h, bias=False)
        self.score = nn.Sequential(nn.Linear(4 * h, h), nn.Tanh(), nn.Dropout(config.dropout), nn.Linear(h, 1))
        self.drop = nn.Dropout(config.dropout)

    def encode_goal(self, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(L,) goal word ids -> the words' states (L, H) and the history's start state (H,)."""
        states, _ = self.goal_rnn(self.drop(self.words(goal)).unsqueeze(0))
        states = states[0]
        return states, torch.tanh(self.start(states.mean(0)))

    def encode_skills(self, skills: EncodedSkills, goal_states: torch.Tensor) -> torch.Tensor:
        """The skills' vectors (S, 2H): each skill's parts, and the goal words it attends to."""
        mask = (skills.words != 0).unsqueeze(-1).float()
        words = (self.words(skills.words) * mask).sum(1) / mask.sum(1).clamp(min=1)
        parts = torch.cat([self.verbs(skills.verbs), words, self.instances(skills.instances)], -1)
        vectors = self.skill(parts)
        weights = torch.softmax(self.attend(vectors) @ goal_states.T, -1)
        return torch.cat([vectors, weights @ goal_states], -1)

    def step(self, state: torch.Tensor, skill_vector: torch.Tensor, flag: int) -> torch.Tensor:
        """The history's state after a skill (its vector's first H entries) ran with ``flag``."""
        h = self.config.hidden
        inputs = torch.cat([skill_vector[:h], self.flags.weight[flag]]).unsqueeze(0)
        return self.history(inputs, state.unsqueeze(0))[0]

    def logits(self, state: torch.Tensor, skill_vectors: torch.Tensor) -> torch.Tensor:
        """(S,) scores of the skills for the history's ``state`` (H,)."""
        h = self.config.hidden
        query = state.expand(len(skill_vectors), -1)
        own = skill_vectors[:, :h]
        return self.score(torch.cat([query, skill_vectors, query * own], -1)).squeeze(-1)

    def forward(self, goal: torch.Tensor, skills: EncodedSkills, history: list[tuple[int, int]]) -> torch.Tensor:
        """(T+1, S) logits before each step of ``history`` ((skill index, flag) per skill run) and after the last."""
        goal_states, state = self.encode_goal(goal)
        vectors = self.encode_skills(skills, goal_states)
        logits = [self.logits(state, vectors)]
        for index, flag in history:
            state = self.step(state, vectors[index], flag)
            logits.append(self.logits(state, vectors))
        return torch.stack(logits)


# ---------------------------------------------------------------------------- the checkpoint
def load_skill_bc(checkpoint: str | Path | None = None) -> tuple[SkillBCModel, Vocabulary, dict[str, Any]]:
    """The model, vocabulary and payload of a ``skill-bc`` checkpoint (default: the shipped
    ``assets/checkpoints/skill_bc.pt``); ValueError naming the file when it is missing, not a
    checkpoint, one of another agent, or its weights do not fit its config."""
    path = Path(checkpoint) if checkpoint is not None else shipped_checkpoint_path(AGENT_NAME)
    if checkpoint is None and not path.is_file():
        raise ValueError(
            f"no shipped skill-bc checkpoint at {path}; train one with train_skill_bc and pass checkpoint="
        )
    payload = load_checkpoint(path, AGENT_NAME)
    try:
        model = SkillBCModel(SkillBCConfig(**payload["policy_config"]))
        model.load_state_dict(payload["state_dict"])
        vocab = Vocabulary(tuple(payload["vocab"]))
    except (KeyError, TypeError, RuntimeError) as err:
        raise ValueError(f"{path} is not a usable skill-bc checkpoint ({type(err).__name__}: {err})") from err
    model.eval()
    return model, vocab, payload


# ---------------------------------------------------------------------------- the agent
@register_agent(AGENT_NAME)
class SkillBCAgent:
    """The behaviour-cloned skill planner; not privileged (goal, skills and feedback only).

    Args:
        checkpoint: a ``skill-bc`` checkpoint (default: the shipped one).
    """

    requirements = AgentRequirements(frozenset({"goal", "skills", "feedback"}), level=ActionLevel.SKILL)

    def __init__(self, checkpoint: str | Path | None = None):
        self.model, self.vocab, _ = load_skill_bc(checkpoint)
        self.last: int | None = None

    @torch.no_grad()
    def reset(self, task: AgentTask) -> None:
        self.goal_states, self.state = self.model.encode_goal(self.vocab.goal(task.goal))
        self.skills: tuple[str, ...] | None = None
        self.last = None
        self.failed: set[int] = set()
        """The skills that failed since the last success, masked out."""
        self.scores: torch.Tensor | None = None

    @torch.no_grad()
    def act(self, obs: dict[str, Any]) -> int:
        skills = tuple(obs["skills"])
        if skills != self.skills:  # the list is fixed for an episode: encode it once
            self.skills = skills
            encoded = encode_skills(skills, self.vocab, self.model.config.max_instance)
            self.vectors = self.model.encode_skills(encoded, self.goal_states)
        if self.last is not None:
            failed = obs["feedback"] != SUCCESS_FEEDBACK
            self.state = self.model.step(self.state, self.vectors[self.last], FAILED if failed else SUCCEEDED)
            self.failed = self.failed | {self.last} if failed else set()
        scores = self.model.logits(self.state, self.vectors)
        if len(self.failed) < len(skills):
            scores[sorted(self.failed)] = -torch.inf
        self.scores = scores
        self.last = int(scores.argmax())
        return self.last

    def debug_state(self) -> AgentDebug:
        return AgentDebug()


# ---------------------------------------------------------------------------- training
@dataclass(frozen=True)
class _Example:
    """One demo as training tensors."""

    goal: torch.Tensor
    skills: EncodedSkills
    steps: tuple[int, ...]
    """The expert's skill indices into the list."""
    flags: tuple[int, ...]
    """Each step's flag (SUCCEEDED or FAILED)."""


def _examples(demos, vocab: Vocabulary, max_instance: int) -> list[_Example]:
    examples = []
    for demo in demos:
        index = {text: i for i, text in enumerate(demo.skills)}
        examples.append(
            _Example(
                vocab.goal(demo.goal),
                encode_skills(demo.skills, vocab, max_instance),
                tuple(index[step.skill] for step in demo.steps),
                tuple(SUCCEEDED if step.success else FAILED for step in demo.steps),
            )
        )
    return examples


def _history(example: _Example, failure_rate: float, rng: random.Random | None) -> tuple[list, list[int]]:
    """The history the model reads and the target before each of its entries and after the last:
    the expert's steps, with (when ``rng`` is given) a failed random skill inserted before a share
    ``failure_rate`` of them, whose target is the expert's step it precedes."""
    history, targets = [], []
    for index, flag in zip(example.steps, example.flags):
        if rng is not None and rng.random() < failure_rate:
            targets.append(index)
            history.append((rng.randrange(len(example.skills.verbs)), FAILED))
        targets.append(index)
        history.append((index, flag))
    return history[:-1], targets


@dataclass(frozen=True)
class _Drawn:
    """An example with the history drawn for it (``_history``)."""

    example: _Example
    history: list[tuple[int, int]]
    targets: list[int]


def _drawn(example: _Example, failure_rate: float, rng: random.Random | None) -> _Drawn:
    return _Drawn(example, *_history(example, failure_rate, rng))


def _loss(model: SkillBCModel, drawn: _Drawn) -> torch.Tensor:
    """The summed cross-entropy of an example's steps."""
    logits = model(drawn.example.goal, drawn.example.skills, drawn.history)
    return nn.functional.cross_entropy(logits, torch.tensor(drawn.targets), reduction="sum")


def _split(demos: list, fraction: float, seed: int) -> tuple[list, list]:
    """Train and held-out demos: a seeded shuffle of the episodes, its first ``fraction`` held out
    (at least one when ``fraction`` > 0 and there are two or more; never all)."""
    order = list(range(len(demos)))
    random.Random(seed).shuffle(order)
    at_least = 1 if fraction > 0 and len(demos) > 1 else 0
    held = min(max(round(fraction * len(demos)), at_least), len(demos) - 1)
    valid = sorted(order[:held])
    return [demos[i] for i in sorted(order[held:])], [demos[i] for i in valid]


class _SkillTraining:
    """``skill-bc``'s behaviour cloning as ``trainer.fit``'s ``Training``: batches of ``batch_size``
    episodes (shuffled each epoch, their failures drawn with the epoch's ``random.Random``), the
    cross-entropy per expert step, a constant learning rate."""

    def __init__(self, config: SkillBCTrainConfig, train_demos: list, valid_demos: list, saved: dict[str, Any] | None):
        self.config = config
        self.vocab = vocab = (
            Vocabulary(tuple(saved["vocab"]))
            if saved is not None
            else Vocabulary.build(
                [demo.goal for demo in train_demos]
                + [
                    " ".join(type_words(split_target(parse_skill(s).target)[0]))
                    for demo in train_demos
                    for s in demo.skills
                ]
            )
        )
        self.model_config = SkillBCConfig(len(vocab), config.word_dim, config.hidden)
        self.model = SkillBCModel(self.model_config)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=config.lr)
        self.train_set = _examples(train_demos, vocab, self.model_config.max_instance)
        self.valid_set = _examples(valid_demos, vocab, self.model_config.max_instance)
        self.steps_per_epoch = math.ceil(len(self.train_set) / config.batch_size)

    def batches(self, epoch: int, rng: random.Random | None) -> Iterator[list[_Drawn]]:
        order = list(range(len(self.train_set)))
        rng.shuffle(order)
        for start in range(0, len(order), self.config.batch_size):
            yield [
                _drawn(self.train_set[i], self.config.failure_rate, rng)
                for i in order[start : start + self.config.batch_size]
            ]

    def loss(self, batch: list[_Drawn]) -> StepLoss:
        count = sum(len(drawn.example.steps) for drawn in batch)
        loss = torch.stack([_loss(self.model, drawn) for drawn in batch]).sum() / count
        return StepLoss(loss, {"loss": loss.item()}, count)

    def learning_rate(self, epoch: int) -> float:
        return self.config.lr

    @torch.no_grad()
    def validate(self) -> dict[str, float]:
        """The mean cross-entropy per expert step on the held-out episodes (no inserted failures,
        dropout off)."""
        if not self.valid_set:
            return {}
        self.model.eval()
        total = sum(_loss(self.model, _drawn(example, 0.0, None)).item() for example in self.valid_set)
        self.model.train()
        return {"loss": total / sum(len(example.steps) for example in self.valid_set)}

    def record(self, result: EpochResult) -> dict[str, Any]:
        return {
            "epoch": result.epoch,
            "train_loss": result.train_loss,
            "valid_loss": result.valid.get("loss"),
            "seconds": result.seconds,
        }

    def restore(self, saved: dict[str, Any]) -> TrainerState:
        state = saved["state"]
        return TrainerState(state["epoch"], state["history"], state["best_loss"], state["best_epoch"])

    def payload(self, state: TrainerState) -> dict[str, Any]:
        return {
            "agent": AGENT_NAME,
            "policy_config": asdict(self.model_config),
            "train_config": asdict(self.config),
            "vocab": list(self.vocab.words),
            "state": {
                "epoch": state.epoch,
                "history": state.history,
                "best_epoch": state.best_epoch,
                "best_loss": state.best_loss,
            },
        }


def train_skill_bc(
    demo_dir: str | Path,
    out_dir: str | Path,
    epochs: int = SkillBCTrainConfig.epochs,
    seed: int = SkillBCTrainConfig.seed,
    lr: float = SkillBCTrainConfig.lr,
    batch_size: int = SkillBCTrainConfig.batch_size,
    valid_fraction: float = SkillBCTrainConfig.valid_fraction,
    failure_rate: float = SkillBCTrainConfig.failure_rate,
    success_only: bool = SkillBCTrainConfig.success_only,
    progress: bool = True,
) -> dict[str, Any]:
    """Trains ``skill-bc`` on the skill demos in ``demo_dir`` (``tasks.skills.demos``), or resumes
    the run in ``out_dir`` from its ``last.pt`` (the loop is ``trainer.fit``); writes ``out_dir/last.pt``
    and ``out_dir/history.json`` every epoch and ``out_dir/best.pt`` at each new lowest validation loss
    (without optimizer state), and at the end ``out_dir/skill_bc.pt``
    (the best epoch's, without optimizer state: what ships) and ``out_dir/training_log.json``.
    Returns the log: the config, the episode counts, and per epoch the train and validation loss
    (mean cross-entropy per expert step) and seconds.

    Raises:
        ValueError: no usable demos, bad arguments, or a ``last.pt`` that is not a checkpoint of
            this run's configuration (delete it or choose another ``out_dir``).
    """
    from vsgm_bench.agents.training import CLIP_NORM  # imports torch_geometric: only when training
    from vsgm_bench.tasks.skills.demos import load_skill_demos

    if epochs < 1 or batch_size < 1 or not 0 <= valid_fraction < 1 or not 0 <= failure_rate < 1:
        raise ValueError(
            f"need epochs >= 1, batch_size >= 1, 0 <= valid_fraction < 1 and 0 <= failure_rate < 1; got "
            f"epochs={epochs}, batch_size={batch_size}, valid_fraction={valid_fraction}, failure_rate={failure_rate}"
        )
    config = SkillBCTrainConfig(
        epochs=epochs,
        seed=seed,
        lr=lr,
        batch_size=batch_size,
        valid_fraction=valid_fraction,
        failure_rate=failure_rate,
        success_only=success_only,
    )
    demos = load_skill_demos(demo_dir)
    used = [demo for demo in demos if demo.success or not config.success_only]
    if not used:
        raise ValueError(f"{demo_dir} holds no demo the expert solved ({len(demos)} demos)")
    train_demos, valid_demos = _split(used, config.valid_fraction, config.seed)
    out = Path(out_dir)
    files = RunFiles.folder(out)
    saved = resume_point(
        files.last,
        lambda path: load_checkpoint(path, AGENT_NAME),
        {k: v for k, v in asdict(config).items() if k != "epochs"},
        lambda saved: {k: v for k, v in saved["train_config"].items() if k != "epochs"},
    )
    settings = LoopSettings(
        name=AGENT_NAME,
        seed=config.seed,
        epochs=config.epochs,
        clip_norm=CLIP_NORM,
        train_mean=TrainMean.ITEM,
        best_keeps_optimizer=False,
        threads=config.threads,
    )
    result = fit(
        lambda saved: _SkillTraining(config, train_demos, valid_demos, saved), settings, files, saved, progress=progress
    )
    training, state = result.training, result.state
    write_bytes(out / FINAL_CHECKPOINT, (out / BEST_CHECKPOINT).read_bytes())
    log = {
        "config": asdict(config),
        "demos": len(demos),
        "train_episodes": len(training.train_set),
        "valid_episodes": len(training.valid_set),
        "vocab_size": len(training.vocab),
        "parameters": sum(p.numel() for p in training.model.parameters()),
        "best_epoch": state.best_epoch,
        "history": state.history,
    }
    write_json(out / TRAINING_LOG, log)
    return log
