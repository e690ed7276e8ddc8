"""EB-ALFRED's six capability subsets, rebuilt on the benchmark's listed episodes.

EmbodiedBench evaluates EB-ALFRED on six subsets of 50 ALFRED valid_seen trials each
(``embodiedbench/envs/eb_alfred/EBAlfEnv.py`` ``ValidEvalSets``; the lists are
``embodiedbench/envs/eb_alfred/data/splits/splits.json``, read by ``EBAlfEnv._load_dataset``). An entry
there is a trial plus a rewritten instruction, and ``EBAlfEnv._reset_controller`` replaces the
trial's ``task_desc`` with it: the task and its goal conditions stay the trial's. This module does
the same on the benchmark's own episodes (EmbodiedBench commit
``b24793607b7c5f1f236dad6d9c3f3c94d0bd4b04``): per evaluation split and subset, a fixed, versioned
list of ``SubsetEntry`` (an index into the split's episode list, the episode's name, the
instruction), up to ``ENTRIES_PER_SUBSET`` entries drawn with a numpy Generator seeded by split and
subset. Instructions come from ``tasks.language``'s grammar (its task-type goal templates, names,
``Describer.refer`` relations and held-out paraphrases), from the catalog (``USES``) and from the
episodes' start states (the robot's pose and the objects'). The lists ship as
``assets/episodes/skill_subsets/v<version>/<split>.json``; ``generate_subsets`` writes the current
version's and ``load_subset`` reads one, checked against the current episode list.

Subset lists are versioned (``SUBSET_VERSIONS``): ``load_subset(split, "long_horizon@1")`` reads
version 1's list, a bare name the current version's (``SUBSET_LIST_VERSION``). Version 2 (issue 32,
item 5) made three subsets as hard as their names: ``long_horizon`` holds EB's kind of trial (sliced
heat, cool and pick two) whose skill-expert plan has at least ``LONG_HORIZON_MIN_SKILLS`` skills,
``complex_instruction`` is ``base``'s entries with the instruction rewritten (EB's
``complex_instruction`` uses exactly ``base``'s trials), and ``visual_appearance`` singles out one of
two or more instances of the target's class by where it is seen from the robot's start pose, the
episode's goal conditions then counting that instance only (``SubsetEntry.target``).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vsgm_bench.core.files import write_text
from vsgm_bench.envs.camera import HEAD_FOV
from vsgm_bench.envs.catalog import assets_dir, load_catalog
from vsgm_bench.envs.floor_plans import room_type_of
from vsgm_bench.envs.world import HouseholdWorld, WorldObject
from vsgm_bench.tasks.definitions import TASK_TYPES
from vsgm_bench.tasks.episodes import EPISODES_DIR, MIXED_ENV_ID, Episode, load_episodes
from vsgm_bench.tasks.language import UNSEEN_SPLITS, Describer, Noun, Phrasing, _plural, goal_text
from vsgm_bench.tasks.skills.demos import SkillDemo

if TYPE_CHECKING:
    from vsgm_bench.tasks.env import AlfredTaskEnv

SUBSET_VERSIONS = (1, 2)
"""The subset lists' versions, each a frozen file per split (``subsets_path``). 1: as shipped up to
vsgm-bench 0.3.0 (``long_horizon`` every pick two, clean, heat and cool episode; ``complex_instruction``
drawn apart from ``base``; ``visual_appearance`` a class's colour). 2: issue 32, item 5 (module
docstring); ``base``, ``common_sense`` and ``spatial`` are version 1's."""

SUBSET_LIST_VERSION = SUBSET_VERSIONS[-1]
"""The version ``generate_subsets`` writes and a bare subset name reads; a change to the lists' format
or generation rules adds a version."""

SUBSET_SPLITS = ("valid_seen", "valid_unseen", "tests_seen", "tests_unseen")
"""The evaluation splits that have subset lists."""

ENTRIES_PER_SUBSET = 50
"""Entries per subset and split, as EB-ALFRED's 50; a subset with fewer eligible episodes takes all."""

SUBSET_SEED = 17
"""Seed of the subsets' random streams (issue 17), with the split's and the subset's index."""

SUBSETS_DIR = f"{EPISODES_DIR}/skill_subsets"
"""Folder of the subset lists under ``assets/``."""

LONG_HORIZON_TYPES = (
    "pick_two_obj_and_place",
    "pick_heat_then_place_in_recep",
    "pick_cool_then_place_in_recep",
)
"""The task types of the long-horizon subset, of sliced targets only: EB's long_horizon holds sliced
heat, cool and pick-two trials (``data/splits/splits.json``), whose plans take 17-22 reference steps."""

LONG_HORIZON_MIN_SKILLS = 15
"""The fewest skills the skill expert's plan of a long-horizon entry has (issue 32: EB's use most of
the 30-skill budget; the expert needs 8.7 for an unsliced pick two, 16.8 for an unsliced heat)."""

COMMON_SENSE_RECEPTACLE_SHARE = 0.5
"""Probability that a common-sense instruction also names a receptacle or lamp by its use."""

NEAR_RATIO = 1.5
"""``visual_appearance``: the target is "nearest" (or "farthest") when every other instance of its
class is at least this many times farther from (nearer to) the robot's start position."""

SIDE_MARGIN = math.radians(15)
"""``visual_appearance``: the target is "furthest to the left" (right) when its bearing from the
robot's start pose is at least this much further left (right) than every other instance's, all of
them inside the head camera's field of view (``HEAD_FOV``): side by side in the first image."""


@dataclass(frozen=True)
class Subset:
    """One capability subset: what it tests and how its instruction is made."""

    name: str
    tests: str
    instruction: str
    eb_example: str
    """An instruction of EB-ALFRED's subset (``data/splits/splits.json``), for comparison."""


SUBSETS: dict[str, Subset] = {
    s.name: s
    for s in (
        Subset(
            "base",
            "the task as listed",
            "the episode's listed goal text (`Episode.goal`)",
            "Rinse off a ladle and move it to the table.",
        ),
        Subset(
            "common_sense",
            "commonsense reasoning: an object named by what it is for",
            "the goal from the task type's templates, the target named by its use (`USES`), and each "
            "receptacle or lamp by its use with probability 1/2",
            "Rinse off something for serving soup and move it to the table.",
        ),
        Subset(
            "complex_instruction",
            "complex instruction understanding: the task among irrelevant clauses",
            "base's entries, each listed goal with an opening and/or a closing clause from a phrase bank "
            "(`COMPLEX_OPENINGS`, `COMPLEX_CLOSINGS`); an opening names another object of the room type",
            "Although there's a bowl in the cupboard, rinse off a ladle and move it to the table.",
        ),
        Subset(
            "spatial",
            "spatial awareness: the target named by where it is",
            "the goal with the target named by `tasks.language.Describer.refer` at the episode's start "
            "state (its receptacle, the object next to it, left or right of that object); only unsliced "
            "episodes whose target has another instance and a landmark",
            "Place soap inside the drawer to the right of the sink.",
        ),
        Subset(
            "visual_appearance",
            "visual perception: the one target instance told from its twins by where it is seen",
            "the goal with the planned target instance named by its place as the robot's start pose sees it "
            "(`POSITIONS`: nearest, farthest, furthest left or right among its class's instances); only "
            "unsliced one-object episodes with another instance of the class; only that instance counts",
            "Put the green spray bottles on the toilet",
        ),
        Subset(
            "long_horizon",
            "long-term planning: the longest plans",
            "the listed goal of sliced heat, cool and pick-two episodes whose skill-expert plan has at least "
            "`LONG_HORIZON_MIN_SKILLS` skills",
            "Warming up an apple slice and put it in a garbagecan.",
        ),
    )
}
"""EB-ALFRED's six subsets (``EBAlfEnv.py`` ``ValidEvalSets``), in EB's order."""

USES: dict[str, tuple[tuple[str, str], ...]] = {
    # targets
    "AlarmClock": (("device", "that wakes you up in the morning"), ("thing", "that rings at dawn")),
    "Apple": (("fruit", "that keeps the doctor away"), ("snack", "that grows on trees")),
    "AppleSliced": (("piece", "of the fruit that keeps the doctor away"), ("wedge", "of orchard fruit")),
    "Book": (("thing", "to read before bed"), ("volume", "full of stories")),
    "Bowl": (("dish", "for serving soup"), ("vessel", "for a bowl of cereal")),
    "Box": (("container", "for packing things away"), ("carton", "for storing odds and ends")),
    "Bread": (("loaf", "for making sandwiches"), ("staple", "baked from flour")),
    "BreadSliced": (("piece", "of what you make a sandwich with"), ("slice", "for the toaster")),
    "ButterKnife": (("knife", "for spreading butter"), ("blade", "too dull to cut meat")),
    "CD": (("disc", "that holds music"), ("thing", "to put in a stereo")),
    "Candle": (("source", "of light during a power cut"), ("thing", "you light on a birthday cake")),
    "CellPhone": (("device", "for calling a friend"), ("gadget", "that takes calls and texts")),
    "Cloth": (("rag", "for wiping surfaces"), ("piece", "of fabric for dusting")),
    "CreditCard": (("card", "for paying at a shop"), ("thing", "you pay with instead of cash")),
    "Cup": (("vessel", "for a drink of water"), ("thing", "you drink juice from")),
    "DishSponge": (("scrubber", "for washing dishes"), ("thing", "that soaks up water at the sink")),
    "Egg": (("thing", "a hen lays"), ("ingredient", "for an omelette")),
    "Fork": (("piece", "of cutlery for eating spaghetti"), ("tool", "with prongs for eating")),
    "Kettle": (("pot", "for boiling water for tea"), ("thing", "that whistles on the stove")),
    "KeyChain": (("ring", "of things that unlock the door"), ("thing", "you need to open the front door")),
    "Knife": (("tool", "to cut bread with"), ("blade", "for chopping vegetables")),
    "Laptop": (("computer", "you can carry around"), ("machine", "for writing emails")),
    "Lettuce": (("vegetable", "for making a salad"), ("head", "of salad greens")),
    "LettuceSliced": (("piece", "of the salad vegetable"), ("leaf", "for a sandwich")),
    "Mug": (("cup", "for hot coffee"), ("thing", "you drink tea from")),
    "Newspaper": (("paper", "with the day's news"), ("thing", "with today's headlines")),
    "Pan": (("thing", "to fry eggs in"), ("vessel", "for frying")),
    "Pen": (("tool", "for writing in ink"), ("thing", "to sign a letter with")),
    "Pencil": (("tool", "for writing that can be erased"), ("thing", "to sketch with")),
    "PepperShaker": (("shaker", "for seasoning with pepper"), ("container", "of black spice")),
    "Pillow": (("cushion", "to rest your head on"), ("thing", "that makes a bed comfortable")),
    "Plate": (("dish", "to serve dinner on"), ("flat dish", "for food")),
    "Pot": (("vessel", "for cooking soup"), ("thing", "to boil pasta in")),
    "Potato": (("vegetable", "for making fries"), ("tuber", "for mashing")),
    "PotatoSliced": (("piece", "of the vegetable fries are made of"), ("slice", "of a tuber")),
    "RemoteControl": (("device", "for changing channels"), ("thing", "that switches the TV on")),
    "SaltShaker": (("shaker", "for seasoning with salt"), ("container", "of white seasoning")),
    "SoapBar": (("bar", "for washing your hands"), ("thing", "that lathers in water")),
    "Spatula": (("kitchen tool", "for flipping pancakes"), ("tool", "for turning food in a pan")),
    "Spoon": (("piece", "of cutlery for eating soup"), ("thing", "to stir your tea with")),
    "SprayBottle": (("bottle", "for spraying cleaner"), ("sprayer", "for misting plants")),
    "Statue": (("ornament", "to decorate a shelf"), ("figure", "for decoration")),
    "TissueBox": (("box", "to reach for when you sneeze"), ("thing", "for blowing your nose")),
    "ToiletPaper": (("roll", "for the bathroom"), ("thing", "you need after using the toilet")),
    "Tomato": (("fruit", "for making ketchup"), ("thing", "for a salad that is red and juicy")),
    "TomatoSliced": (("piece", "of the fruit ketchup is made of"), ("slice", "for a burger")),
    "Towel": (("cloth", "to dry yourself after a shower"), ("thing", "for drying your hands")),
    "Vase": (("vessel", "for holding flowers"), ("container", "for a bouquet")),
    "Watch": (("thing", "you wear to tell the time"), ("timepiece", "for your wrist")),
    "WineBottle": (("bottle", "for serving wine at dinner"), ("container", "of red wine")),
    # receptacles and lamps
    "ArmChair": (("seat", "with arm rests"), ("chair", "to relax in")),
    "BathtubBasin": (("place", "to take a bath"), ("tub", "you fill to bathe")),
    "Bed": (("place", "where you sleep"), ("furniture", "you sleep on")),
    "Cabinet": (("cupboard", "for storing dishes"), ("storage", "with a door")),
    "CoffeeTable": (("table", "in front of the sofa"), ("surface", "for a cup of coffee")),
    "CounterTop": (("surface", "for preparing food"), ("worktop", "in the kitchen")),
    "Desk": (("table", "for working at"), ("surface", "to write at")),
    "DeskLamp": (("light", "for reading at a desk"), ("lamp", "for working late")),
    "DiningTable": (("table", "for family meals"), ("surface", "you eat dinner at")),
    "Drawer": (("compartment", "that slides out"), ("storage", "that pulls open")),
    "Dresser": (("chest", "for storing clothes"), ("furniture", "for folded clothes")),
    "FloorLamp": (("tall light", "standing on the floor"), ("lamp", "that lights a corner")),
    "Fridge": (("appliance", "that keeps food cold"), ("place", "to keep milk fresh")),
    "GarbageCan": (("container", "for rubbish"), ("place", "to throw things away")),
    "Microwave": (("appliance", "that heats food quickly"), ("oven", "for reheating leftovers")),
    "Ottoman": (("seat", "to rest your feet on"), ("footstool", "by the sofa")),
    "Shelf": (("place", "to display things"), ("ledge", "for storing things")),
    "SideTable": (("small table", "beside the bed"), ("stand", "for a lamp")),
    "SinkBasin": (("basin", "for washing dishes"), ("place", "with running water")),
    "Sofa": (("seat", "for the whole family"), ("couch", "for watching TV")),
    "TVStand": (("stand", "for the television"), ("furniture", "under the TV")),
    "Toilet": (("seat", "in the bathroom you flush"), ("fixture", "you flush")),
}
"""What each class is for, as (head noun, rest): "a tool to cut bread with" for a Knife, plural "tools to
cut bread with". Every target, movable receptacle, receptacle and lamp of a listed episode has an
entry (``tests/test_skill_subsets.py`` checks). The last phrasing of each class is held out of the
seen splits (``tasks.language.Phrasing``)."""

COMPLEX_OPENINGS = (
    "Never mind the {other} for now; ",
    "Before you think about the {other}, ",
    "I'll deal with the {other} later, but first ",
    "After a long day, and while the {other} can wait, ",
    "Whatever you do with the {other} afterwards, ",
)
"""Openings of a complex instruction; ``{other}`` is a class of the room type that is not in the task."""

COMPLEX_CLOSINGS = (
    " That way everything is where it belongs.",
    " It will be handy to have it there later.",
    " Thanks, that helps me get ready for the guests.",
    " Take your time, there is no rush today.",
    " I have been meaning to do it all week.",
)
"""Closings of a complex instruction."""

COMPLEX_FORMS = ("opening", "closing", "both")
"""Where the distracting clauses go around the goal (uniformly on every split: no phrasing)."""


@dataclass(frozen=True)
class SubsetEntry:
    """One entry of a subset list."""

    index: int
    """Index into the split's episode list (``VSGM-Mixed-v0``'s ``options={"episode": index}``)."""
    name: str
    """The episode's name (``Episode.id``), to detect a changed episode list."""
    instruction: str
    """The text that replaces the episode's goal (``SkillEnv.reset``'s ``instruction`` option)."""
    target: str | None = None
    """The object id of the one instance the instruction names (``visual_appearance``, version 2):
    the goal conditions count only it (the task env's ``target`` reset option); None: any object of
    the target class, as ALFRED's conditions."""

    def to_dict(self) -> dict[str, Any]:
        """The entry as the list file holds it (``target`` only when there is one)."""
        data: dict[str, Any] = {"index": self.index, "name": self.name, "instruction": self.instruction}
        return data if self.target is None else data | {"target": self.target}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SubsetEntry:
        target = data.get("target")
        return cls(
            int(data["index"]), str(data["name"]), str(data["instruction"]), None if target is None else str(target)
        )


@dataclass(frozen=True)
class SubsetRef:
    """A subset named on the command line or in a run: ``long_horizon`` (the current version) or
    ``long_horizon@1`` (version 1's list)."""

    name: str
    version: int = SUBSET_LIST_VERSION

    @classmethod
    def parse(cls, text: str) -> SubsetRef:
        """``name`` or ``name@version``; ValueError naming the subsets or versions there are."""
        name, at, version = text.partition("@")
        if name not in SUBSETS:
            raise ValueError(f"unknown subset {name!r}; choose from {', '.join(SUBSETS)}")
        if not at:
            return cls(name)
        if not version.isdigit() or int(version) not in SUBSET_VERSIONS:
            raise ValueError(
                f"no version {version!r} of subset {name}; versions: {', '.join(map(str, SUBSET_VERSIONS))}"
            )
        return cls(name, int(version))

    def __str__(self) -> str:
        return f"{self.name}@{self.version}"


@dataclass(frozen=True)
class ExpertRun:
    """The skill expert's run of a listed episode: how long its plan is, and whether it solved it."""

    skills: int
    """Skills it ran (EB's ``num_steps``)."""
    success: bool

    def to_dict(self) -> dict[str, Any]:
        return {"skills": self.skills, "success": self.success}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ExpertRun:
        return cls(int(data["skills"]), bool(data["success"]))

    @classmethod
    def of(cls, demo: SkillDemo) -> ExpertRun:
        """The run a recorded skill demo holds (``tasks.skills.demos``)."""
        return cls(len(demo.steps), demo.success)


ExpertRuns = Callable[[Sequence[int]], Mapping[int, ExpertRun]]
"""The skill expert's runs of listed episodes of a split, by index (``vsgm-bench skills subsets``
records them with ``vsgm_bench.data.skill_demos``, at EB's 500 pixels)."""


@dataclass(frozen=True)
class SubsetLists:
    """A split's subset-list file: its version, the lists by subset name, and the skill expert's runs of
    the long-horizon candidates that ``long_horizon`` was drawn by (version 2; empty in version 1)."""

    version: int
    split: str
    subsets: dict[str, tuple[SubsetEntry, ...]]
    expert_runs: dict[int, ExpertRun]


def subsets_path(split: str, version: int = SUBSET_LIST_VERSION, folder: Path | None = None) -> Path:
    """The subset list file of ``split`` at ``version``: ``assets/episodes/skill_subsets/v<version>/<split>.json``."""
    return (folder or assets_dir() / SUBSETS_DIR) / f"v{version}" / f"{split}.json"


def _check_split(split: str) -> None:
    if split not in SUBSET_SPLITS:
        raise ValueError(f"no subset lists for split {split!r}; choose from {', '.join(SUBSET_SPLITS)}")


def _check_subset(subset: str) -> None:
    if subset not in SUBSETS:
        raise ValueError(f"unknown subset {subset!r}; choose from {', '.join(SUBSETS)}")


# ---------------------------------------------------------------------------------------------- wording


def _entry_phrasing(split: str, subset: str, index: int) -> Phrasing:
    """The phrasing of one entry: its own stream, so an entry does not depend on the others."""
    rng = _stream(split, subset, index)
    return Phrasing(rng, split in UNSEEN_SPLITS)


def _stream(split: str, subset: str, *key: int) -> np.random.Generator:
    return np.random.default_rng([SUBSET_SEED, SUBSET_SPLITS.index(split), list(SUBSETS).index(subset), *key])


def _use(phrasing: Phrasing, cls: str) -> Noun:
    head, rest = phrasing.pick(USES[cls])
    return Noun.headed(head, rest)


def _uses_of(phrasing: Phrasing, cls: str | None) -> str | None:
    """A receptacle's or lamp's use phrase, drawn with ``COMMON_SENSE_RECEPTACLE_SHARE``; else None."""
    if cls is None or phrasing.rng.random() >= COMMON_SENSE_RECEPTACLE_SHARE:
        return None
    return _use(phrasing, cls).singular


# ---------------------------------------------------------------------------------------------- subsets


@dataclass(frozen=True)
class StartState:
    """A listed episode at its start state: the world, and the robot's pose there (the viewpoint of
    the first image the agent gets)."""

    world: HouseholdWorld
    position: np.ndarray
    """(2,) the robot's x, y in metres."""
    yaw: float
    """The robot's heading in radians, counter-clockwise from +x (``NavState.yaw``)."""


StartStates = Callable[[int], StartState]
"""The start state of a listed episode, by its index."""


@dataclass(frozen=True)
class Sources:
    """What the subsets' instructions read besides the episode list: the episodes' start states (read
    by ``WORLD_SUBSETS`` only) and the skill expert's runs of the long-horizon candidates."""

    start: StartStates
    expert: Mapping[int, ExpertRun]


@dataclass(frozen=True)
class Wording:
    """A subset's instruction for an episode, and the one instance it names (``SubsetEntry.target``)."""

    instruction: str
    target: str | None = None


def _distance(start: StartState, point: np.ndarray) -> float:
    return float(np.linalg.norm(point - start.position))


def _bearing(start: StartState, point: np.ndarray) -> float:
    """The direction of ``point`` seen from the start pose, in radians in [-pi, pi], positive to the left."""
    dx, dy = point - start.position
    return math.remainder(math.atan2(dy, dx) - start.yaw, math.tau)


def _in_view(start: StartState, point: np.ndarray) -> bool:
    return abs(_bearing(start, point)) <= HEAD_FOV / 2


def _nearest(start: StartState, point: np.ndarray, others: Sequence[np.ndarray]) -> bool:
    return all(NEAR_RATIO * _distance(start, point) <= _distance(start, other) for other in others)


def _farthest(start: StartState, point: np.ndarray, others: Sequence[np.ndarray]) -> bool:
    return all(_distance(start, point) >= NEAR_RATIO * _distance(start, other) for other in others)


def _leftmost(start: StartState, point: np.ndarray, others: Sequence[np.ndarray]) -> bool:
    return _in_view(start, point) and all(
        _in_view(start, other) and _bearing(start, point) - _bearing(start, other) >= SIDE_MARGIN for other in others
    )


def _rightmost(start: StartState, point: np.ndarray, others: Sequence[np.ndarray]) -> bool:
    return _in_view(start, point) and all(
        _in_view(start, other) and _bearing(start, other) - _bearing(start, point) >= SIDE_MARGIN for other in others
    )


@dataclass(frozen=True)
class Position:
    """A place among a class's instances as the robot's start pose sees it: how ``visual_appearance``
    names one instance, and the test that it is true of the instance at ``point`` and of none of the
    ``others`` (the class's other instances): each test holds for at most one of them."""

    phrase: str
    """The noun phrase, ``{name}`` the class's name."""
    holds: Callable[[StartState, np.ndarray, Sequence[np.ndarray]], bool]


POSITIONS: dict[str, Position] = {
    "nearest": Position("{name} nearest to you", _nearest),
    "farthest": Position("{name} farthest from you", _farthest),
    "leftmost": Position("{name} furthest to your left", _leftmost),
    "rightmost": Position("{name} furthest to your right", _rightmost),
}
"""The places ``visual_appearance`` names an instance by (distances and bearings of the objects' poses
on the floor, from the robot's start pose: what its first image shows, by perspective and depth).
Every instance of a class has the catalog's one look and size (``envs/objects.py`` builds each from
its class's meshes and palette), so colour, material and size cannot tell two apart; where they are
can."""


def _planar(obj: WorldObject) -> np.ndarray:
    return np.asarray(obj.pose().p[:2], dtype=np.float64)


def instance_positions(start: StartState, target: str) -> list[str]:
    """The ``POSITIONS`` true of the object ``target`` among the other active instances of its class
    at ``start`` (none when it has no twin)."""
    world = start.world
    obj = world.objects[target]
    twins = [_planar(o) for o in world.active() if o.cls.name == obj.cls.name and o.object_id != target]
    if not twins:
        return []
    return [name for name, position in POSITIONS.items() if position.holds(start, _planar(obj), twins)]


def long_horizon_candidates(split: str) -> list[int]:
    """The listed episodes of ``split`` that ``long_horizon`` may hold once the skill expert's plan of
    them is long enough: sliced targets of the ``LONG_HORIZON_TYPES``."""
    return [
        i
        for i, e in enumerate(load_episodes(split))
        if e.params.task_type in LONG_HORIZON_TYPES and e.params.object_sliced
    ]


def _base(split: str, index: int, episode: Episode, sources: Sources) -> Wording | None:
    return Wording(episode.goal)


def _long_horizon(split: str, index: int, episode: Episode, sources: Sources) -> Wording | None:
    if episode.params.task_type not in LONG_HORIZON_TYPES or not episode.params.object_sliced:
        return None
    if index not in sources.expert:
        raise ValueError(f"{episode.id} is a long-horizon candidate with no skill-expert run to measure its plan")
    run = sources.expert[index]
    return Wording(episode.goal) if run.success and run.skills >= LONG_HORIZON_MIN_SKILLS else None


def _common_sense(split: str, index: int, episode: Episode, sources: Sources) -> Wording | None:
    p = _entry_phrasing(split, "common_sense", index)
    params = episode.params
    obj = _use(p, params.object_class)
    recep, lamp, mrecep = (_uses_of(p, c) for c in (params.parent_target, params.toggle_target, params.mrecep_target))
    return Wording(goal_text(params, p, load_catalog(), obj, recep, lamp, mrecep))


def _complex(split: str, index: int, episode: Episode, sources: Sources) -> Wording | None:
    p = _entry_phrasing(split, "complex_instruction", index)
    params = episode.params
    in_task = {params.object_target, params.object_class, params.parent_target, params.mrecep_target}
    room = room_type_of(episode.floor_plan)
    others = [c.name for c in load_catalog() if c.kind == "object" and room in c.rooms and c.name not in in_task]
    form = COMPLEX_FORMS[int(p.rng.integers(len(COMPLEX_FORMS)))]
    goal = episode.goal
    if form in ("opening", "both"):
        other = p.name(others[int(p.rng.integers(len(others)))])
        opening = p.pick(COMPLEX_OPENINGS).format(other=other)
        goal = opening[0].upper() + opening[1:] + goal[0].lower() + goal[1:]
    if form in ("closing", "both"):
        goal += p.pick(COMPLEX_CLOSINGS)
    return Wording(goal)


def _visual(split: str, index: int, episode: Episode, sources: Sources) -> Wording | None:
    params = episode.params
    if params.object_sliced or TASK_TYPES[params.task_type].object_count != 1:
        return None
    target, _ = _target_pickup(episode)
    start = sources.start(index)
    holding = instance_positions(start, target)
    if not holding:
        return None
    p = _entry_phrasing(split, "visual_appearance", index)
    phrase = POSITIONS[holding[int(p.rng.integers(len(holding)))]].phrase
    name = p.name(params.object_class)
    noun = Noun(phrase.format(name=name), phrase.format(name=_plural(name)), "the")
    return Wording(goal_text(params, p, start.world.catalog, noun), target)


RELATION = re.compile(r" (?:on|in|next to|left of|right of) the ")
"""Where ``Describer.refer``'s relation starts after the noun ("on the ...", "next to the ...")."""


def _target_pickup(episode: Episode) -> tuple[str, float | None]:
    """The target's first pickup: its object id and the yaw the expert faced it from."""
    subgoals = episode.subgoals
    for k, subgoal in enumerate(subgoals):
        if subgoal.kind == "PickupObject" and subgoal.target.split("|")[0] == episode.params.object_target:
            pose = subgoals[k - 1].goal_pose if k > 0 else None
            return subgoal.target, None if pose is None else pose.yaw
    raise ValueError(f"{episode.id}: no PickupObject subgoal takes a {episode.params.object_target}")


def _spatial(split: str, index: int, episode: Episode, sources: Sources) -> Wording | None:
    params = episode.params
    if params.object_sliced:
        return None
    target, yaw = _target_pickup(episode)
    seed = int(_stream(split, "spatial", index).integers(2**31))
    describer = Describer(sources.start(index).world, seed, split)
    p = describer.phrasing
    phrase = describer.refer(target, yaw)
    if " the " not in phrase:  # Describer.refer found no relation: the bare name
        return None
    return Wording(goal_text(params, p, describer.world.catalog, _related(phrase)))


def _related(phrase: str) -> Noun:
    """A relational phrase as the goal's target, with the definite article. Its plural (the
    pick-two templates) names the class and then the first object by the phrase."""
    noun = RELATION.split(phrase, maxsplit=1)[0]
    return Noun(phrase, f"{_plural(noun)}, starting with the {phrase},", "the")


MAKERS: dict[str, Callable[[str, int, Episode, Sources], Wording | None]] = {
    "base": _base,
    "common_sense": _common_sense,
    "complex_instruction": _complex,
    "spatial": _spatial,
    "visual_appearance": _visual,
    "long_horizon": _long_horizon,
}
"""Each subset's wording of an episode, or None when the episode is not eligible."""

DERIVED = {"complex_instruction": "base"}
"""The subsets made of another's entries, each rewritten (EB's ``complex_instruction`` rewrites
exactly ``base``'s trials, so that the two differ by the instruction alone)."""

WORLD_SUBSETS = ("spatial", "visual_appearance")
"""The subsets whose instructions read the episode's start state."""


def subset_wording(split: str, subset: str, index: int, sources: Sources) -> Wording | None:
    """The wording of ``subset`` for the listed episode ``index`` of ``split``, or None when the
    episode is not eligible (a derived subset's wording of any episode)."""
    _check_split(split)
    _check_subset(subset)
    return MAKERS[subset](split, index, load_episodes(split)[index], sources)


def subset_entries(split: str, subset: str, sources: Sources) -> tuple[SubsetEntry, ...]:
    """A subset's entries for ``split`` (``subsets_entries``)."""
    return subsets_entries(split, (subset,), sources)[subset]


def subsets_entries(split: str, names: Sequence[str], sources: Sources) -> dict[str, tuple[SubsetEntry, ...]]:
    """The entries of the subsets ``names`` for ``split``: every eligible listed episode's wording,
    then up to ``ENTRIES_PER_SUBSET`` of them drawn without replacement by the split's and subset's
    stream, in list order; a ``DERIVED`` subset's are its source's entries, each with its own wording.
    Episode after episode, so that each start state is built once for all the subsets."""
    episodes = load_episodes(split)
    own = list(dict.fromkeys(DERIVED.get(name, name) for name in names))
    made: dict[str, list[Wording | None]] = {name: [] for name in own}
    for index in range(len(episodes)):
        for name in own:
            made[name].append(subset_wording(split, name, index, sources))
    drawn = {}
    for name in own:
        eligible = [(i, wording) for i, wording in enumerate(made[name]) if wording is not None]
        count = min(ENTRIES_PER_SUBSET, len(eligible))
        chosen = sorted(_stream(split, name).choice(len(eligible), size=count, replace=False).tolist())
        drawn[name] = tuple(
            SubsetEntry(i, episodes[i].id, wording.instruction, wording.target)
            for i, wording in (eligible[k] for k in chosen)
        )
    return {
        name: tuple(
            replace(entry, instruction=subset_wording(split, name, entry.index, sources).instruction)
            for entry in drawn[DERIVED[name]]
        )
        if name in DERIVED
        else drawn[name]
        for name in names
    }


def start_states(split: str) -> tuple[StartStates, Callable[[], None]]:
    """The start state of the split's listed episodes, built as the task env builds it
    (``VSGM-Mixed-v0`` reset to the episode; again only when another episode was asked for since),
    and a function that closes the env."""
    import gymnasium as gym

    env = gym.make(MIXED_ENV_ID, split=split, obs_mode="rgb").unwrapped

    shown = [-1]
    """The episode the env was last reset to."""

    def start(index: int) -> StartState:
        if shown[0] != index:
            env.reset(options={"episode": index})
            shown[0] = index
        return state_of(env)

    return start, env.close


def state_of(task_env: AlfredTaskEnv) -> StartState:
    """A task env's world and robot pose now (a ``StartState`` right after its reset)."""
    sim = task_env.sim
    position = np.asarray(sim.layout.grid_point(sim.nav.i, sim.nav.j), dtype=np.float64)
    return StartState(task_env.world, position, float(sim.nav.yaw))


def _payload(split: str, entries: Mapping[str, Sequence[SubsetEntry]], runs: Mapping[int, ExpertRun]) -> str:
    data = {
        "version": SUBSET_LIST_VERSION,
        "split": split,
        "expert_runs": {str(index): runs[index].to_dict() for index in sorted(runs)},
        "subsets": {name: [e.to_dict() for e in entries[name]] for name in SUBSETS},
    }
    return json.dumps(data, indent=1) + "\n"


def generate_subsets(split: str, expert: ExpertRuns, out: Path | None = None) -> Path:
    """Builds the six subset lists of ``split`` at ``SUBSET_LIST_VERSION`` and writes them to ``out``
    (the shipped ``subsets_path(split)`` by default); returns the path. ``expert`` gives the skill
    expert's runs of the long-horizon candidates (``long_horizon_candidates``), which the file keeps.
    Deterministic: the same episode list and runs give a byte-identical file."""
    _check_split(split)
    runs = dict(expert(long_horizon_candidates(split)))
    start, close = start_states(split)
    try:
        sources = Sources(start, runs)
        entries = subsets_entries(split, tuple(SUBSETS), sources)
    finally:
        close()
    path = out or subsets_path(split)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_text(path, _payload(split, entries, runs))


def read_subsets(path: Path) -> SubsetLists:
    """The subset-list file at ``path`` (not checked against the episodes); ValueError when its
    version is none of ``SUBSET_VERSIONS``."""
    data = json.loads(path.read_text())
    version = data.get("version")
    if version not in SUBSET_VERSIONS:
        raise ValueError(f"{path} is subset-list version {version}, not one of {', '.join(map(str, SUBSET_VERSIONS))}")
    return SubsetLists(
        version,
        str(data["split"]),
        {name: tuple(SubsetEntry.from_dict(e) for e in entries) for name, entries in data["subsets"].items()},
        {int(index): ExpertRun.from_dict(run) for index, run in data.get("expert_runs", {}).items()},
    )


def load_subset(split: str, subset: str) -> tuple[SubsetEntry, ...]:
    """The shipped list of ``subset`` on ``split`` (``name`` for the current version, ``name@version``
    for another, ``SubsetRef``), each entry's episode name checked against the split's current
    episode list.

    Raises:
        ValueError: an unknown split, subset or version, a file of another version than its folder's,
            or a stale list (an entry's index outside the episode list, or its name not the listed
            episode's).
    """
    _check_split(split)
    ref = SubsetRef.parse(subset)
    path = subsets_path(split, ref.version)
    remedy = (
        f"write it with `vsgm-bench skills subsets --split {split}`"
        if ref.version == SUBSET_LIST_VERSION
        else f"version {ref.version}'s lists are frozen as shipped; run the current version ({ref.name})"
    )
    if not path.exists():
        raise ValueError(f"no subset list for {split} at {path}; {remedy}")
    lists = read_subsets(path)
    if lists.version != ref.version:
        raise ValueError(f"{path} is subset-list version {lists.version}, expected {ref.version}")
    entries = lists.subsets[ref.name]
    episodes = load_episodes(split)
    for entry in entries:
        listed = episodes[entry.index].id if 0 <= entry.index < len(episodes) else None
        if listed != entry.name:
            raise ValueError(
                f"stale subset list {path}: {ref} entry {entry.index} names {entry.name!r}, but the {split} "
                f"list has {listed!r} there; {remedy}"
            )
    return entries
