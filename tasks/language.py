"""Goal descriptions and step-by-step instructions, ALFRED-style, from a small grammar.

Per episode: one goal (ALFRED's ``task_desc``) and one instruction per subgoal (``high_descs``,
aligned by index). Each task type (its ``TaskType.goal_templates``) and subgoal type (``STEPS``)
has several paraphrases, each class several names, and a target that has another instance of its
class in the room is named with a relation to a landmark ("the apple on the dining table", "the
mug next to the bread", "the knife left of the sink"). Everything is drawn from
``numpy.random.default_rng(seed)``, so an episode's text is fixed by its seed. The last
``HELD_OUT`` paraphrases of every list are held out of the seen splits: only the unseen splits use
them.

An episode has ``ANNOTATIONS`` annotations, as an ALFRED trajectory has about three
(``turk_annotations.anns``, evaluated once each by ``repeat_idx``): ``Annotator`` writes them, each
from its own seed (``annotation_seed``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vsgm_bench.envs.catalog import Catalog
from vsgm_bench.envs.world import HouseholdWorld
from vsgm_bench.tasks.definitions import TASK_TYPES, TaskParams
from vsgm_bench.tasks.expert import Subgoal

ANNOTATIONS = 3
"""Language annotations per listed episode (ALFRED's trajectories have about three; ``repeat_idx`` 0-2)."""

HELD_OUT = 1
"""Paraphrases per list reserved for the unseen splits."""

UNSEEN_SPLITS = ("valid_unseen", "tests_unseen")
"""The splits that may draw the held-out paraphrases."""

NEXT_TO_DISTANCE = 0.35
"""Metres (in the floor plane) within which another object is a landmark "next to" the target."""

NAMES = {
    "AppleSliced": ["apple slice", "slice of apple", "piece of apple"],
    "TomatoSliced": ["tomato slice", "slice of tomato", "piece of tomato"],
    "PotatoSliced": ["potato slice", "slice of potato", "piece of potato"],
    "BreadSliced": ["bread slice", "slice of bread", "piece of bread"],
    "LettuceSliced": ["lettuce slice", "piece of lettuce", "lettuce leaf"],
    "EggSliced": ["egg half", "piece of egg", "cracked egg"],
    "CounterTop": ["counter", "countertop", "kitchen counter"],
    "DiningTable": ["dining table", "table", "kitchen table"],
    "CoffeeTable": ["coffee table", "low table", "living room table"],
    "SideTable": ["side table", "end table", "night stand"],
    "SinkBasin": ["sink", "sink basin", "basin"],
    "BathtubBasin": ["bathtub", "tub", "bath"],
    "GarbageCan": ["garbage can", "trash can", "bin"],
    "Fridge": ["fridge", "refrigerator", "icebox"],
    "StoveBurner": ["stove", "burner", "stove top"],
    "CoffeeMachine": ["coffee machine", "coffee maker", "espresso machine"],
    "DeskLamp": ["desk lamp", "lamp", "table lamp"],
    "FloorLamp": ["floor lamp", "lamp", "standing lamp"],
    "TVStand": ["TV stand", "television stand", "TV table"],
    "ArmChair": ["arm chair", "chair", "armchair"],
    "Sofa": ["sofa", "couch", "settee"],
    "Mug": ["mug", "coffee mug", "cup"],
    "Cup": ["cup", "glass", "drinking glass"],
    "Knife": ["knife", "kitchen knife", "sharp knife"],
    "ButterKnife": ["butter knife", "knife", "dull knife"],
    "CellPhone": ["cell phone", "phone", "mobile phone"],
    "RemoteControl": ["remote control", "remote", "TV remote"],
    "KeyChain": ["key chain", "keys", "set of keys"],
    "CreditCard": ["credit card", "card", "bank card"],
    "TissueBox": ["tissue box", "box of tissues", "tissues"],
    "ToiletPaper": ["toilet paper", "roll of toilet paper", "toilet roll"],
    "SprayBottle": ["spray bottle", "bottle of spray", "sprayer"],
    "DishSponge": ["dish sponge", "sponge", "scrubber"],
    "SoapBar": ["bar of soap", "soap bar", "cake of soap"],
    "WineBottle": ["wine bottle", "bottle of wine", "bottle"],
    "AlarmClock": ["alarm clock", "clock", "alarm"],
    "Laptop": ["laptop", "computer", "notebook computer"],
}
"""Names of the classes a person would use; other classes are named by splitting their CamelCase."""

STEPS = {
    "GotoLocation": [
        "Go to the {target}.",
        "Walk over to the {target}.",
        "Turn and head to the {target}.",
        "Make your way to the {target}.",
    ],
    "PickupObject": [
        "Pick up the {obj}.",
        "Take the {obj} {from_recep}.",
        "Grab the {obj}.",
        "Lift the {obj} {from_recep}.",
    ],
    "PutObject": [
        "Put the {obj} {prep} the {recep}.",
        "Place the {obj} {prep} the {recep}.",
        "Set the {obj} down {prep} the {recep}.",
        "Leave the {obj} {prep} the {recep}.",
    ],
    "HeatObject": [
        "Heat the {obj} in the microwave and take it out.",
        "Warm the {obj} in the microwave.",
        "Microwave the {obj}, then take it back.",
        "Cook the {obj} in the microwave.",
    ],
    "CoolObject": [
        "Cool the {obj} in the fridge and take it out.",
        "Chill the {obj} in the refrigerator.",
        "Put the {obj} in the fridge for a moment, then take it back.",
        "Refrigerate the {obj}.",
    ],
    "CleanObject": [
        "Rinse the {obj} in the sink and pick it up.",
        "Wash the {obj} under the faucet.",
        "Clean the {obj} in the sink, then take it.",
        "Run water over the {obj} in the basin.",
    ],
    "SliceObject": [
        "Slice the {obj}.",
        "Cut the {obj} into slices.",
        "Use the knife to slice the {obj}.",
        "Chop the {obj} into pieces.",
    ],
    "ToggleObject": ["Turn on the {obj}.", "Switch on the {obj}.", "Switch the {obj} on.", "Light the {obj}."],
}


def class_name(cls: str) -> str:
    """CamelCase -> words, lower case (``SaltShaker`` -> ``salt shaker``)."""
    return re.sub(r"(?<!^)(?=[A-Z])", " ", cls).lower()


@dataclass
class Phrasing:
    """Draws paraphrases and names for one episode; held-out entries only for unseen splits."""

    rng: np.random.Generator
    unseen: bool

    def pick(self, options: Sequence[str]) -> str:
        pool = options if self.unseen or len(options) <= HELD_OUT else options[:-HELD_OUT]
        return pool[int(self.rng.integers(len(pool)))]

    def name(self, cls: str) -> str:
        return self.pick(NAMES.get(cls, [class_name(cls)]))


def _article(word: str) -> str:
    return "an" if word[:1].lower() in "aeiou" else "a"


def preposition(catalog: Catalog, receptacle: str | None) -> str:
    """``in`` a container, ``on`` a surface (none: ``on``)."""
    rule = None if receptacle is None else catalog[receptacle].receptacle
    return "in" if rule is not None and rule.type == "container" else "on"


def _plural(noun: str) -> str:
    head, _, rest = noun.partition(" of ")
    if rest:
        return f"{_plural(head)} of {rest}"
    if noun.endswith(("s", "sh", "ch", "x")):
        return noun + "es"
    return noun[:-1] + "ies" if noun.endswith("y") and noun[-2:-1] not in "aeiou" else noun + "s"


@dataclass(frozen=True)
class Noun:
    """A noun phrase for the goal templates: singular, plural, and the article in front of it."""

    singular: str
    plural: str
    article: str

    @classmethod
    def of(cls, words: str) -> Noun:
        return cls(words, _plural(words), _article(words))

    @classmethod
    def headed(cls, head: str, rest: str) -> Noun:
        """A head noun with a trailing modifier ("tool" + "to cut bread with")."""
        return cls(f"{head} {rest}", f"{_plural(head)} {rest}", _article(head))


def goal_text(
    params: TaskParams,
    phrasing: Phrasing,
    catalog: Catalog,
    obj: Noun | None = None,
    recep: str | None = None,
    lamp: str | None = None,
    mrecep: str | None = None,
) -> str:
    """An episode's goal from its task type's templates (``Describer.goal``'s), with any of the
    target, receptacle, lamp and movable receptacle phrases given instead of their names (the
    others are drawn from ``phrasing``, in the order ``Describer.goal`` draws them): the capability
    subsets name a target by its use or colour this way (``tasks.skills.subsets``)."""
    obj = obj or Noun.of(phrasing.name(params.object_class))
    template = phrasing.pick(TASK_TYPES[params.task_type].goal_templates)
    words = {
        "obj": obj.singular,
        "objs": obj.plural,
        "a": obj.article,
        "recep": recep or phrasing.name(params.parent_target or "CounterTop"),
        "prep": preposition(catalog, params.parent_target),
        "lamp": lamp or phrasing.name(params.toggle_target or "DeskLamp"),
    }
    if params.mrecep_target:
        mrecep = mrecep or phrasing.name(params.mrecep_target)
        words.update(mrecep=mrecep, a2=obj.article, a3=_article(mrecep))
    text = template.format(**words)
    return text[0].upper() + text[1:]


class Describer:
    """Writes an episode's goal and instructions from its parameters, subgoals and start state."""

    def __init__(self, world: HouseholdWorld, seed: int, split: str):
        self.world = world
        self.phrasing = Phrasing(np.random.default_rng(seed), split in UNSEEN_SPLITS)
        self.start_parent = {o.object_id: o.parent for o in world.active()}
        self.start_position = {o.object_id: o.pose().p.copy() for o in world.active()}

    def goal(self, params: TaskParams) -> str:
        return goal_text(params, self.phrasing, self.world.catalog)

    def refer(self, object_id: str, view_yaw: float | None = None) -> str:
        """A noun phrase for an object; with a relation when its class has several instances."""
        obj = self.world.objects[object_id]
        noun = self.phrasing.name(obj.cls.name)
        twins = [o for o in self.world.active() if o.cls.name == obj.cls.name and o.object_id != object_id]
        if not twins or obj.fixed:
            return noun
        relations = []
        parent = self.start_parent.get(object_id)
        if parent:
            parent_cls = self.world.objects[parent].cls.name
            relations.append(f"{preposition(self.world.catalog, parent_cls)} the {self.phrasing.name(parent_cls)}")
        here = self.start_position.get(object_id)
        neighbours = (
            [
                (np.linalg.norm(self.start_position[o][:2] - here[:2]), o)
                for o in self.start_position
                if o != object_id and not self.world.objects[o].fixed and self.world.objects[o].cls.name != obj.cls.name
            ]
            if here is not None
            else []
        )
        if neighbours:
            distance, other = min(neighbours)
            if distance < NEXT_TO_DISTANCE:
                other_name = self.phrasing.name(self.world.objects[other].cls.name)
                relations.append(f"next to the {other_name}")
                if view_yaw is not None:
                    side = self._side(here, self.start_position[other], view_yaw)
                    relations.append(f"{side} of the {other_name}")
        if not relations:
            return noun
        return f"{noun} {self.phrasing.pick(relations)}"

    @staticmethod
    def _side(point: np.ndarray, landmark: np.ndarray, yaw: float) -> str:
        """'left' or 'right' of a landmark, seen by a robot facing ``yaw``."""
        forward = np.array([math.cos(yaw), math.sin(yaw)])
        offset = point[:2] - landmark[:2]
        return "left" if forward[0] * offset[1] - forward[1] * offset[0] > 0 else "right"

    def instructions(self, subgoals: Sequence[Subgoal]) -> list[str]:
        """One instruction per subgoal, aligned with the subgoal indices."""
        out = []
        for k, sg in enumerate(subgoals):
            yaw = None
            if k > 0 and subgoals[k - 1].goal_pose is not None:
                yaw = subgoals[k - 1].goal_pose.yaw
            template = self.phrasing.pick(STEPS[sg.kind])
            target = self.world.objects[sg.target]
            recep_cls = self.world.objects[sg.receptacle].cls.name if sg.receptacle in self.world.objects else None
            obj_phrase = self.refer(sg.target, yaw)
            located = " on the " in obj_phrase or " in the " in obj_phrase
            words = {
                "obj": obj_phrase,
                "target": self.phrasing.name(self._place_of(target)),
                "recep": self.phrasing.name(recep_cls) if recep_cls else "",
                "prep": preposition(self.world.catalog, recep_cls),
                "from_recep": f"from the {self.phrasing.name(recep_cls)}" if recep_cls and not located else "",
            }
            text = " ".join(template.format(**words).split())
            out.append(text[0].upper() + text[1:])
        return out

    def _place_of(self, obj) -> str:
        """Where a GotoLocation leads: the furniture an object lies on, or the furniture itself."""
        parent = self.start_parent.get(obj.object_id)
        while parent is not None and not self.world.objects[parent].fixed:
            parent = self.start_parent.get(parent)
        return self.world.objects[parent].cls.name if parent else obj.cls.name


@dataclass(frozen=True)
class Annotation:
    """One language annotation of an episode (an ALFRED ``turk_annotations.anns`` entry)."""

    goal: str
    """The goal description (ALFRED's ``task_desc``)."""
    instructions: tuple[str, ...]
    """One step-by-step instruction per subgoal (ALFRED's ``high_descs``)."""

    def to_dict(self) -> dict[str, Any]:
        return {"goal": self.goal, "instructions": list(self.instructions)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Annotation:
        return cls(data["goal"], tuple(data["instructions"]))


def annotation_seed(seed: int, repeat_idx: int) -> int:
    """The language seed of annotation ``repeat_idx`` of the episode of reset seed ``seed``: the
    first is the seed itself (the one annotation the lists had before there were several); the
    others are drawn from (seed, repeat_idx)."""
    if repeat_idx == 0:
        return seed
    return int(np.random.default_rng([seed, repeat_idx]).integers(2**31))


class Annotator:
    """Writes an episode's annotations: made on the world at the episode's start state (each
    ``Describer`` notes where objects start), asked once the expert has run (as the lists were
    written: a twin is found among the objects of the world then, slices included)."""

    def __init__(self, world: HouseholdWorld, seed: int, split: str, count: int = ANNOTATIONS):
        self.describers = [Describer(world, annotation_seed(seed, k), split) for k in range(count)]

    def annotations(self, params: TaskParams, subgoals: Sequence[Subgoal]) -> tuple[Annotation, ...]:
        return tuple(Annotation(d.goal(params), tuple(d.instructions(subgoals))) for d in self.describers)
