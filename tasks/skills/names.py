"""EmbodiedBench's skill vocabulary and an episode's skill list with numbered instances.

The list is EB-ALFRED's: first its global skills, the same 162 in the same order for every
episode (``EB_SKILLS``: ``find a X`` for 80 object types, ``pick up the X`` for 53, the two
hand skills, open/close for 7, turn on/off for 4, slice for 5; EmbodiedBench
``embodiedbench/envs/eb_alfred/EBAlfEnv.py`` ``get_global_action_space``, its type lists in
``embodiedbench/envs/eb_alfred/utils.py``), so the ids of EB's few-shot examples stay valid; then
the episode's instance skills by EB's rule (``generate_additional_action_space``): a type with two
or more instances names its first one with the bare type (``Cabinet``) and the k-th ``Cabinet_k``,
in the world's object order, and gets ``find a Cabinet_k`` (receptacles and pickupables) and
``open/close the Cabinet_k`` (openable receptacle types), sorted as strings. Last come the skills
this benchmark adds (``coverage_skills``): a skill for every affordance of an episode's object that
EB's lists lack (``find a Toaster``, ``turn on the Toaster``, ``slice the Egg``, ``find a Towel_2``),
so that every listed episode can be solved at the skill level.

Types are named as in EB, by the object id's prefix (``Apple|1|AppleSliced_2`` is an ``Apple``),
except that the basins the benchmark models as one object answer to EB's ``Sink`` and ``Bathtub``
(``EB_NAMES``): EB finds the sink and puts into its basin.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from enum import StrEnum

from vsgm_bench.envs.world import HouseholdWorld, WorldObject

EB_FIND_TYPES = (
    "Cart", "Potato", "Faucet", "Ottoman", "CoffeeMachine", "Candle", "CD", "Pan", "Watch", "HandTowel",
    "SprayBottle", "BaseballBat", "CellPhone", "Kettle", "Mug", "StoveBurner", "Bowl", "Toilet", "DiningTable",
    "Spoon", "TissueBox", "Shelf", "Apple", "TennisRacket", "SoapBar", "Cloth", "Plunger", "FloorLamp",
    "ToiletPaperHanger", "CoffeeTable", "Spatula", "Plate", "Bed", "Glassbottle", "Knife", "Tomato", "ButterKnife",
    "Dresser", "Microwave", "CounterTop", "GarbageCan", "WateringCan", "Vase", "ArmChair", "Safe", "KeyChain", "Pot",
    "Pen", "Cabinet", "Desk", "Newspaper", "Drawer", "Sofa", "Bread", "Book", "Lettuce", "CreditCard", "AlarmClock",
    "ToiletPaper", "SideTable", "Fork", "Box", "Egg", "DeskLamp", "Ladle", "WineBottle", "Pencil", "Laptop",
    "RemoteControl", "BasketBall", "DishSponge", "Cup", "SaltShaker", "PepperShaker", "Pillow", "Bathtub",
    "SoapBottle", "Statue", "Fridge", "Sink",
)  # fmt: skip
"""EB-ALFRED's findable types (``alfred_objs``), in its order: skill ids 0-79."""
EB_PICK_TYPES = (
    "KeyChain", "Potato", "Pot", "Pen", "Candle", "CD", "Pan", "Watch", "Newspaper", "HandTowel", "SprayBottle",
    "BaseballBat", "Bread", "CellPhone", "Book", "Lettuce", "CreditCard", "Mug", "AlarmClock", "Kettle",
    "ToiletPaper", "Bowl", "Fork", "Box", "Egg", "Spoon", "TissueBox", "Apple", "TennisRacket", "Ladle",
    "WineBottle", "Cloth", "Plunger", "SoapBar", "Pencil", "Laptop", "RemoteControl", "BasketBall", "DishSponge",
    "Cup", "Spatula", "SaltShaker", "Plate", "PepperShaker", "Pillow", "Glassbottle", "SoapBottle", "Knife",
    "Statue", "Tomato", "ButterKnife", "WateringCan", "Vase",
)  # fmt: skip
"""EB-ALFRED's pickable types (``alfred_pick_obj``), in its order."""
EB_OPEN_TYPES = ("Safe", "Laptop", "Fridge", "Box", "Microwave", "Cabinet", "Drawer")
"""EB-ALFRED's openable types (``alfred_open_obj``)."""
EB_TOGGLE_TYPES = ("Microwave", "DeskLamp", "FloorLamp", "Faucet")
"""EB-ALFRED's switchable types (``alfred_toggle_obj``)."""
EB_SLICE_TYPES = ("Potato", "Lettuce", "Tomato", "Apple", "Bread")
"""EB-ALFRED's sliceable types (``alfred_slice_obj``)."""

EB_NAMES = {"SinkBasin": "Sink", "BathtubBasin": "Bathtub"}
"""The benchmark's types that answer to another name of EB's lists."""
INSTANCE_SEPARATOR = "_"
"""Between a type and its instance number: ``Cabinet_2``."""


class Verb(StrEnum):
    """EB-ALFRED's skill verbs: each skill's text is the verb's phrase, then the target's name."""

    FIND = "find a"
    PICK_UP = "pick up the"
    PUT_DOWN = "put down the object in hand"
    DROP = "drop the object in hand"
    OPEN = "open the"
    CLOSE = "close the"
    TURN_ON = "turn on the"
    TURN_OFF = "turn off the"
    SLICE = "slice the"

    @property
    def takes_target(self) -> bool:
        return self not in (Verb.PUT_DOWN, Verb.DROP)


@dataclass(frozen=True)
class Skill:
    """One text skill: a verb and, unless it acts on the hand, the name of its target."""

    verb: Verb
    target: str | None = None
    """A type (``Cabinet``) or an instance name (``Cabinet_2``)."""

    def __post_init__(self):
        if self.verb.takes_target != (self.target is not None):
            raise ValueError(
                f"{self.verb.name} takes {'a' if self.verb.takes_target else 'no'} target, got {self.target!r}"
            )

    @property
    def text(self) -> str:
        return self.verb.value if self.target is None else f"{self.verb.value} {self.target}"


def _pairs(types: tuple[str, ...], verbs: tuple[Verb, ...]) -> list[Skill]:
    return [Skill(verb, name) for name in types for verb in verbs]


EB_SKILLS: tuple[Skill, ...] = (
    *_pairs(EB_FIND_TYPES, (Verb.FIND,)),
    *_pairs(EB_PICK_TYPES, (Verb.PICK_UP,)),
    Skill(Verb.PUT_DOWN),
    Skill(Verb.DROP),
    *_pairs(EB_OPEN_TYPES, (Verb.OPEN, Verb.CLOSE)),
    *_pairs(EB_TOGGLE_TYPES, (Verb.TURN_ON, Verb.TURN_OFF)),
    *_pairs(EB_SLICE_TYPES, (Verb.SLICE,)),
)
"""EB-ALFRED's global skills, ids 0-161 of every episode's list."""


def type_name(object_id: str) -> str:
    """The name a skill gives an object's type: its id's prefix (a slice's is its whole's type), or
    EB's name for it (``EB_NAMES``)."""
    prefix = object_id.split("|")[0]
    return EB_NAMES.get(prefix, prefix)


@dataclass(frozen=True)
class InstanceNames:
    """The instance names of an episode (EB-ALFRED's ``name_to_id_dict``), fixed at its reset."""

    objects: dict[str, str]
    """Instance name -> object id, for every type with two or more instances."""
    wholes: dict[str, str]
    """Slice's object id -> its whole object's id (a slice answers to its whole's name)."""

    @classmethod
    def of(cls, world: HouseholdWorld) -> InstanceNames:
        """EB's rule on the world's active objects, in the world's order: receptacles and (other)
        pickupables are numbered apart."""
        groups: dict[tuple[bool, str], list[str]] = defaultdict(list)
        for obj in world.active():
            if obj.cls.receptacle is not None or obj.cls.pickupable:
                groups[obj.cls.receptacle is not None, type_name(obj.object_id)].append(obj.object_id)
        objects = {}
        for (_, name), ids in groups.items():
            if len(ids) > 1:
                objects.update({name if k == 0 else f"{name}{INSTANCE_SEPARATOR}{k + 1}": i for k, i in enumerate(ids)})
        wholes = {piece: obj.object_id for obj in world.objects.values() for piece in obj.pieces}
        return cls(objects, wholes)

    def name_of(self, object_id: str) -> str:
        """The name that addresses ``object_id`` in a ``find``/``open``/``close`` skill: its instance
        name, its whole's for a slice, else its type's."""
        whole = self.wholes.get(object_id, object_id)
        by_id = {i: name for name, i in self.objects.items()}
        return by_id.get(whole, type_name(whole))

    def numbered(self) -> list[str]:
        """The instance names with a number (``Cabinet_2``; the bare first instance excluded)."""
        return [name for name, i in self.objects.items() if name != type_name(i)]


def instance_skills(world: HouseholdWorld, names: InstanceNames) -> list[Skill]:
    """EB's per-episode skills: ``find`` for every numbered receptacle, then ``open``/``close`` for
    the openable ones, then ``find`` for every numbered pickupable of EB's pickable types; each
    group sorted as strings (``Cabinet_10`` before ``Cabinet_2``)."""
    receptacles, pickupables = [], []
    for name in names.numbered():
        obj = world.objects[names.objects[name]]
        if obj.cls.receptacle is not None:
            receptacles.append(name)
        elif name.rsplit(INSTANCE_SEPARATOR, 1)[0] in EB_PICK_TYPES:
            pickupables.append(name)
    receptacles.sort()
    openable = [name for name in receptacles if name.rsplit(INSTANCE_SEPARATOR, 1)[0] in EB_OPEN_TYPES]
    return [
        *(Skill(Verb.FIND, name) for name in receptacles),
        *_pairs(tuple(openable), (Verb.OPEN, Verb.CLOSE)),
        *(Skill(Verb.FIND, name) for name in sorted(pickupables)),
    ]


def _affordance_skills(obj: WorldObject, names: InstanceNames) -> list[Skill]:
    """The skills that could act on an object, in EB's verb order: under its type's name, and
    find/open/close also under its instance name."""
    name = type_name(obj.object_id)
    instance = names.name_of(obj.object_id)
    affordances = obj.cls.affordances
    skills = [Skill(Verb.FIND, name), Skill(Verb.FIND, instance)]
    if obj.cls.pickupable:
        skills.append(Skill(Verb.PICK_UP, name))
    if "openable" in affordances:
        skills += [
            Skill(Verb.OPEN, name),
            Skill(Verb.CLOSE, name),
            Skill(Verb.OPEN, instance),
            Skill(Verb.CLOSE, instance),
        ]
    if "toggleable" in affordances:
        skills += [Skill(Verb.TURN_ON, name), Skill(Verb.TURN_OFF, name)]
    if "sliceable" in affordances:
        skills.append(Skill(Verb.SLICE, name))
    return skills


def coverage_skills(world: HouseholdWorld, names: InstanceNames, listed: list[Skill]) -> list[Skill]:
    """The benchmark's additions: the skills of each interactable object's affordances that the
    list lacks (``find a Toaster``, ``find a Towel_2``), objects sorted by type, then instance name."""
    have = set(listed)
    added: list[Skill] = []
    objects = sorted(world.active(), key=lambda o: (type_name(o.object_id), names.name_of(o.object_id)))
    for obj in objects:
        if obj.interactable:
            for skill in _affordance_skills(obj, names):
                if skill not in have:
                    have.add(skill)
                    added.append(skill)
    return added


def episode_skills(world: HouseholdWorld) -> tuple[tuple[Skill, ...], InstanceNames]:
    """The episode's skill list (EB's global skills, its instance skills, the coverage skills) and
    its instance names, from the world as the episode starts."""
    names = InstanceNames.of(world)
    skills = [*EB_SKILLS, *instance_skills(world, names)]
    return (*skills, *coverage_skills(world, names, skills)), names
