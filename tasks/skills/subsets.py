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
``Describer.refer`` relations and held-out paraphrases) and from the catalog (``USES``, the parts'
colours). The lists ship as ``assets/episodes/skill_subsets/<split>.json``; ``generate_subsets``
writes them and ``load_subset`` reads one, checked against the current episode list.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from vsgm_bench.core.files import write_text
from vsgm_bench.envs.catalog import assets_dir, load_catalog
from vsgm_bench.envs.floor_plans import room_type_of
from vsgm_bench.envs.geometry import class_geometry
from vsgm_bench.envs.world import HouseholdWorld
from vsgm_bench.tasks.episodes import EPISODES_DIR, MIXED_ENV_ID, Episode, load_episodes
from vsgm_bench.tasks.language import UNSEEN_SPLITS, Describer, Noun, Phrasing, _plural, goal_text

SUBSET_LIST_VERSION = 1
"""Version of the subset lists' format and generation rules; a change to either bumps it."""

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
    "pick_clean_then_place_in_recep",
    "pick_heat_then_place_in_recep",
    "pick_cool_then_place_in_recep",
)
"""The task types of the long-horizon subset: EB's long_horizon holds heat, cool and pick-two trials
(all of sliced objects); clean, ALFRED's third state change, joins them. The skill expert needs 8.7
(pick two) to 16.8 (heat) skills per episode for these, 4.0 to 8.9 for the other three types
(docs/SKILLS.md, valid_seen)."""

COMMON_SENSE_RECEPTACLE_SHARE = 0.5
"""Probability that a common-sense instruction also names a receptacle or lamp by its use."""

DOMINANT_SHARE = 0.5
"""A class's dominant colour covers more than this fraction of its visible surface."""

VISIBLE_ROLES = ("body", "glass")
"""Catalog part roles always seen; ``stain`` shows only while dirty, ``bulb`` and ``water`` only while on."""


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
            "the listed goal with an opening and/or a closing clause from a phrase bank "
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
            "visual perception: the target named by its colour or material",
            "the goal with the target named by its dominant colour (`dominant_colour`) and its name; only "
            "classes with a describable dominant colour",
            "Put the green spray bottles on the toilet",
        ),
        Subset(
            "long_horizon",
            "long-term planning: the longest plans",
            "the listed goal of every pick two, clean, heat and cool episode",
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

COLOUR_WORDS: dict[str, str] = {
    "white": "white",
    "offwhite": "white",
    "black": "black",
    "charcoal": "dark grey",
    "grey": "grey",
    "steel": "steel",
    "chrome": "silver",
    "red": "red",
    "tomato": "red",
    "green": "green",
    "leaf": "light green",
    "darkgreen": "dark green",
    "bottle": "dark green",
    "brown": "brown",
    "potato": "brown",
    "crust": "golden brown",
    "egg": "white",
    "wood": "wooden",
    "darkwood": "dark wooden",
    "lightwood": "light wooden",
    "granite": "granite",
    "marble": "marble",
    "cream": "cream",
    "yellow": "yellow",
    "orange": "orange",
    "blue": "blue",
    "navy": "navy blue",
    "teal": "teal",
    "purple": "purple",
    "pink": "pink",
    "fabric": "blue",
    "beige": "beige",
    "linen": "white",
    "cardboard": "cardboard",
    "paper": "white",
    "newsprint": "grey",
    "glass": "glass",
    "gold": "gold",
    "wax": "white",
}
"""The colour or material word of a catalog palette entry. Entries without one (``flesh``, ``crumb``,
``screen``, ``stem``, the emissive and state colours) are not describable."""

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

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SubsetEntry:
        return cls(int(data["index"]), str(data["name"]), str(data["instruction"]))


def subsets_path(split: str, folder: Path | None = None) -> Path:
    """The subset list file of ``split``."""
    return (folder or assets_dir() / SUBSETS_DIR) / f"{split}.json"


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


@lru_cache(maxsize=256)
def dominant_colour(cls: str) -> str | None:
    """The colour word of a class's dominant colour: the palette colour of the largest share of
    its visible surface (the area of its parts' meshes, ``envs.geometry.class_geometry``, of the
    ``VISIBLE_ROLES``), when that share exceeds ``DOMINANT_SHARE`` and the colour has a word
    (``COLOUR_WORDS``); None otherwise."""
    areas: dict[str, float] = {}
    for link in class_geometry(load_catalog()[cls]).values():
        for (colour, role), mesh in link.visuals.items():
            if role in VISIBLE_ROLES:
                areas[colour] = areas.get(colour, 0.0) + float(mesh.area)
    if not areas:
        return None
    colour = max(sorted(areas), key=areas.__getitem__)
    if areas[colour] <= DOMINANT_SHARE * sum(areas.values()):
        return None
    return COLOUR_WORDS.get(colour)


# ---------------------------------------------------------------------------------------------- subsets

StartWorld = Callable[[int], HouseholdWorld]
"""The world of a listed episode (by its index) at its start state."""


def _base(split: str, index: int, episode: Episode, world: StartWorld) -> str | None:
    return episode.goal


def _long_horizon(split: str, index: int, episode: Episode, world: StartWorld) -> str | None:
    return episode.goal if episode.params.task_type in LONG_HORIZON_TYPES else None


def _common_sense(split: str, index: int, episode: Episode, world: StartWorld) -> str | None:
    p = _entry_phrasing(split, "common_sense", index)
    params = episode.params
    obj = _use(p, params.object_class)
    recep, lamp, mrecep = (_uses_of(p, c) for c in (params.parent_target, params.toggle_target, params.mrecep_target))
    return goal_text(params, p, load_catalog(), obj, recep, lamp, mrecep)


def _complex(split: str, index: int, episode: Episode, world: StartWorld) -> str | None:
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
    return goal


def _visual(split: str, index: int, episode: Episode, world: StartWorld) -> str | None:
    params = episode.params
    colour = dominant_colour(params.object_class)
    if colour is None:
        return None
    p = _entry_phrasing(split, "visual_appearance", index)
    return goal_text(params, p, load_catalog(), Noun.of(f"{colour} {p.name(params.object_class)}"))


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


def _spatial(split: str, index: int, episode: Episode, world: StartWorld) -> str | None:
    params = episode.params
    if params.object_sliced:
        return None
    target, yaw = _target_pickup(episode)
    seed = int(_stream(split, "spatial", index).integers(2**31))
    describer = Describer(world(index), seed, split)
    p = describer.phrasing
    phrase = describer.refer(target, yaw)
    if " the " not in phrase:  # Describer.refer found no relation: the bare name
        return None
    return goal_text(params, p, describer.world.catalog, _related(phrase))


def _related(phrase: str) -> Noun:
    """A relational phrase as the goal's target, with the definite article. Its plural (the
    pick-two templates) names the class and then the first object by the phrase."""
    noun = RELATION.split(phrase, maxsplit=1)[0]
    return Noun(phrase, f"{_plural(noun)}, starting with the {phrase},", "the")


MAKERS: dict[str, Callable[[str, int, Episode, StartWorld], str | None]] = {
    "base": _base,
    "common_sense": _common_sense,
    "complex_instruction": _complex,
    "spatial": _spatial,
    "visual_appearance": _visual,
    "long_horizon": _long_horizon,
}
"""Each subset's instruction for an episode, or None when the episode is not eligible."""

WORLD_SUBSETS = ("spatial",)
"""The subsets whose instructions read the episode's world at its start state."""


def subset_instruction(split: str, subset: str, index: int, world: StartWorld) -> str | None:
    """The instruction of ``subset`` for the listed episode ``index`` of ``split``, or None when the
    episode is not eligible; ``world`` gives its start-state world (read by ``WORLD_SUBSETS`` only)."""
    _check_split(split)
    _check_subset(subset)
    return MAKERS[subset](split, index, load_episodes(split)[index], world)


def subset_entries(split: str, subset: str, world: StartWorld) -> tuple[SubsetEntry, ...]:
    """A subset's entries for ``split``: every eligible listed episode's instruction, then up to
    ``ENTRIES_PER_SUBSET`` of them drawn without replacement by the split's and subset's stream,
    in list order."""
    episodes = load_episodes(split)
    made = [(i, subset_instruction(split, subset, i, world)) for i in range(len(episodes))]
    eligible = [(i, text) for i, text in made if text is not None]
    count = min(ENTRIES_PER_SUBSET, len(eligible))
    chosen = sorted(_stream(split, subset).choice(len(eligible), size=count, replace=False).tolist())
    return tuple(SubsetEntry(eligible[k][0], episodes[eligible[k][0]].id, eligible[k][1]) for k in chosen)


def start_worlds(split: str) -> tuple[StartWorld, Callable[[], None]]:
    """The start-state world of the split's listed episodes, built as the task env builds it
    (``VSGM-Mixed-v0`` reset to the episode), and a function that closes the env."""
    import gymnasium as gym

    env = gym.make(MIXED_ENV_ID, split=split, obs_mode="rgb").unwrapped

    def world(index: int) -> HouseholdWorld:
        env.reset(options={"episode": index})
        return env.world

    return world, env.close


def _payload(split: str, entries: Mapping[str, Sequence[SubsetEntry]]) -> str:
    data = {
        "version": SUBSET_LIST_VERSION,
        "split": split,
        "subsets": {name: [e.to_dict() for e in entries[name]] for name in SUBSETS},
    }
    return json.dumps(data, indent=1) + "\n"


def generate_subsets(split: str, out: Path | None = None) -> Path:
    """Builds the six subset lists of ``split`` and writes them to ``out`` (the shipped
    ``assets/episodes/skill_subsets/<split>.json`` by default); returns the path. Deterministic:
    the same episode list gives a byte-identical file."""
    _check_split(split)
    world, close = start_worlds(split)
    try:
        entries = {name: subset_entries(split, name, world) for name in SUBSETS}
    finally:
        close()
    path = out or subsets_path(split)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_text(path, _payload(split, entries))


def read_subsets(path: Path) -> dict[str, tuple[SubsetEntry, ...]]:
    """The subset lists in the file at ``path``, by subset name (not checked against the episodes)."""
    data = json.loads(path.read_text())
    if data.get("version") != SUBSET_LIST_VERSION:
        raise ValueError(f"{path} is subset-list version {data.get('version')}, expected {SUBSET_LIST_VERSION}")
    return {name: tuple(SubsetEntry.from_dict(e) for e in entries) for name, entries in data["subsets"].items()}


def load_subset(split: str, subset: str) -> tuple[SubsetEntry, ...]:
    """The shipped list of ``subset`` on ``split``, each entry's episode name checked against the
    split's current episode list.

    Raises:
        ValueError: an unknown split or subset, or a stale list (an entry's index outside the
            episode list, or its name not the listed episode's).
    """
    _check_split(split)
    _check_subset(subset)
    path = subsets_path(split)
    if not path.exists():
        raise ValueError(f"no subset list for {split} at {path}; regenerate it with generate_subsets({split!r})")
    entries = read_subsets(path)[subset]
    episodes = load_episodes(split)
    for entry in entries:
        listed = episodes[entry.index].id if 0 <= entry.index < len(episodes) else None
        if listed != entry.name:
            raise ValueError(
                f"stale subset list {path}: {subset} entry {entry.index} names {entry.name!r}, but the {split} "
                f"list has {listed!r} there; regenerate it with generate_subsets({split!r})"
            )
    return entries
