"""``TextEnv``: ALFWorld's text view of the benchmark's episodes (issue 17, item 3).

ALFWorld (Shridhar et al., ICLR 2021, arXiv:2010.03768) plays ALFRED's tasks as a TextWorld game.
Its code was read at github.com/alfworld/alfworld commit ``ca98194122f6759fdc11960e56f520d6175fd960``
(2025-07-22). The released package ``alfworld==0.4.2`` has the same grammar and domain files. The
text view follows these parts of it:

* the command grammar and feedback strings of ``alfworld/data/alfred.twl2`` (its ``action`` blocks
  and ``grammar`` rules). The released grammar puts an object with ``move O to R`` ("You move the O
  to the R."). ``put O in/on R`` of the older releases and of ``BaseAgent.parse_command`` in
  ``alfworld/agents/controller/base.py`` is accepted as the same command;
* the preconditions of ``alfworld/data/alfred.pddl`` (``GotoLocation``, ``PickupObject``,
  ``PutObject``, ``HeatObject`` ...), which decide the admissible commands;
* the names of ``OracleAgent.explore_scene`` / ``print_frame`` in
  ``alfworld/agents/controller/oracle.py``: lower-case type and a number per type (``countertop 1``,
  ``sinkbasin 1``, ``sliced-apple 2``), with ALFWorld's static receptacles as the locations;
* the physical heat, cool and clean of ``OracleAgent.step`` (its ``Action.HEAT`` / ``COOL`` /
  ``CLEAN`` branches). Here they run as low-level actions through the skill executor, so the goal
  conditions are ``tasks/definitions.py``'s, read through the task env;
* the step limit of ``configs/eval_config.yaml`` (``max_nb_steps_per_episode: 50``) and the episode
  end of ``AlfredThorEnv.Thor.get_info`` in ``alfworld/agents/environment/alfred_thor_env.py``
  (done when won, or once the step limit is passed).

Every command that is not admissible, and every admissible one whose physical actions fail, gives
"Nothing happens." (``OracleAgent.step``) and counts as invalid. docs/SKILLS.md ("ALFWorld's text
view") has the grammar table and the differences from ALFWorld.
"""

from __future__ import annotations

import re
import string
from collections.abc import Callable, Sequence
from dataclasses import replace
from enum import StrEnum
from functools import partial
from typing import Any

import gymnasium as gym
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from vsgm_bench.envs.actions import Action
from vsgm_bench.envs.household import reset_options
from vsgm_bench.envs.world import HouseholdWorld, WorldObject
from vsgm_bench.tasks.env import TEXT
from vsgm_bench.tasks.episodes import MIXED_ENV_ID
from vsgm_bench.tasks.expert import put_lands_in_view, put_view, view_for
from vsgm_bench.tasks.skills.env import SkillStepInfo, TaskEnvDriver
from vsgm_bench.tasks.skills.executor import SkillExecutor, in_closed_receptacle
from vsgm_bench.tasks.skills.names import InstanceNames, Skill, Verb

MAX_TEXT_STEPS = 50
"""ALFWorld's step limit: commands per episode (``configs/eval_config.yaml``, ``rl.training`` and
``dagger.training`` ``max_nb_steps_per_episode``)."""
MAX_COMMAND_LENGTH = 256
"""The longest command the action space holds (ALFWorld's longest are below 60 characters)."""
MAX_TEXT_LENGTH = 8192
"""The longest observation text (the welcome text of a room with many receptacles fits)."""
COMMAND = spaces.Text(max_length=MAX_COMMAND_LENGTH, min_length=0, charset=string.printable)
"""The action space: one text command."""
OBSERVATION_TEXT = spaces.Text(max_length=MAX_TEXT_LENGTH, min_length=0, charset=string.printable)
"""The space of the observation text (the welcome text, then each command's feedback)."""

WELCOME = "-= Welcome to TextWorld, ALFRED! =-"
"""The first line of ALFWorld's welcome text (``alfred.twl2`` ``intro``)."""
TASK_LINE = "Your task is to: {goal}"
"""The task line of the welcome text (``BaseAgent.print_intro``)."""
NOTHING_HAPPENS = "Nothing happens."
"""ALFWorld's feedback after an invalid or failed command (``OracleAgent.step``)."""
SLICED_PREFIX = "sliced-"
"""ALFWorld's name prefix of a slice (``OracleAgent.print_frame``: ``sliced-apple 1``)."""
PUT_ALIAS = re.compile(r"put (.+) in/on (.+)")
"""The put command of ALFWorld's older grammar, read as ``move O to R``."""
LAMP_TYPES = frozenset({"DeskLamp", "FloorLamp"})
"""The switchable objects of ``use`` (ALFWorld's lamps, ``extract_admissible_commands_with_heuristics``)."""
HELP_TEXT = (
    "\nAvailable commands:\n"
    "  look: look around your current location\n"
    "  inventory: check your current inventory\n"
    "  go to (receptacle): move to a receptacle\n"
    "  open (receptacle) / close (receptacle): open or close a receptacle\n"
    "  take (object) from (receptacle): take an object from a receptacle\n"
    "  move (object) to (receptacle): place an object in or on a receptacle\n"
    "  examine (something): examine a receptacle or an object\n"
    "  use (object): switch a lamp on or off\n"
    "  heat / cool / clean (object) with (receptacle): heat, cool or clean an object using a receptacle\n"
    "  slice (object) with (object): slice an object using a knife\n"
)
"""The ``help`` command's text: the grammar's commands (``alfred.twl2`` ``help``, in other words)."""


class Role(StrEnum):
    """The objects a heat, cool or clean command's low-level actions act on."""

    APPLIANCE = "appliance"
    """The microwave, fridge or basin the command names."""
    OBJECT = "object"
    """The object in hand."""
    FAUCET = "faucet"
    """The faucet over the basin."""


HEAT_ACTIONS = (
    (Action.OpenObject, Role.APPLIANCE),
    (Action.PutObject, Role.APPLIANCE),
    (Action.CloseObject, Role.APPLIANCE),
    (Action.ToggleObjectOn, Role.APPLIANCE),
    (Action.ToggleObjectOff, Role.APPLIANCE),
    (Action.OpenObject, Role.APPLIANCE),
    (Action.PickupObject, Role.OBJECT),
    (Action.CloseObject, Role.APPLIANCE),
)
"""``heat O with microwave``: open, put, close, switch on and off, open, take, close
(``OracleAgent.step``'s ``Action.HEAT``; its ``Pass`` between on and off has no counterpart)."""
COOL_ACTIONS = (
    (Action.OpenObject, Role.APPLIANCE),
    (Action.PutObject, Role.APPLIANCE),
    (Action.CloseObject, Role.APPLIANCE),
    (Action.OpenObject, Role.APPLIANCE),
    (Action.PickupObject, Role.OBJECT),
    (Action.CloseObject, Role.APPLIANCE),
)
"""``cool O with fridge``: open, put, close, open, take, close (``Action.COOL``)."""
CLEAN_ACTIONS = (
    (Action.PutObject, Role.APPLIANCE),
    (Action.ToggleObjectOn, Role.FAUCET),
    (Action.ToggleObjectOff, Role.FAUCET),
    (Action.PickupObject, Role.OBJECT),
)
"""``clean O with sinkbasin``: put into the basin, run the faucet, take (``Action.CLEAN``)."""

EXAMINE_STATES = (
    (frozenset({"clean", "hot", "sliced"}), "This is a hot and clean sliced {}."),
    (frozenset({"clean", "cool", "sliced"}), "This is a cool and clean sliced {}."),
    (frozenset({"clean", "sliced"}), "This is a clean sliced {}."),
    (frozenset({"hot", "sliced"}), "This is a hot sliced {}."),
    (frozenset({"cool", "sliced"}), "This is a cool sliced {}."),
    (frozenset({"clean", "hot"}), "This is a hot and clean {}."),
    (frozenset({"clean", "cool"}), "This is a cool and clean {}."),
    (frozenset({"hot"}), "This is a hot {}."),
    (frozenset({"clean"}), "This is a clean {}."),
    (frozenset({"cool"}), "This is a cold {}."),
)
"""``examine O`` of an object with states, the first rule whose states it has (``alfred.twl2``
``examineObject.feedback``, in its order)."""


def listing(names: Sequence[str]) -> str:
    """TextWorld's list of things: ``a x``, ``a x, and a y``, ``a x, a y, and a z``; ``nothing``.
    ALFWorld's article is always ``a`` (``a egg 1``)."""
    items = [f"a {name}" for name in names]
    if not items:
        return "nothing"
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + ", and " + items[-1]


def type_of(object_id: str) -> str:
    """ALFWorld's type of an object: its id's prefix (a slice's is its whole's type)."""
    return object_id.split("|")[0]


def text_names(world: HouseholdWorld) -> dict[str, str]:
    """ALFWorld's names of an episode's objects (``OracleAgent``: lower-case type, then a number per
    type from 1): the active objects in the world's order, then the slices they may turn into
    (``sliced-apple 1``). Object id -> name, fixed at the episode's reset."""
    names: dict[str, str] = {}
    counts: dict[str, int] = {}

    def add(object_id: str, base: str) -> None:
        counts[base] = counts.get(base, 0) + 1
        names[object_id] = f"{base} {counts[base]}"

    active = world.active()
    for obj in active:
        add(obj.object_id, type_of(obj.object_id).lower())
    for obj in active:
        for piece in obj.pieces:
            add(piece, SLICED_PREFIX + type_of(piece).lower())
    return names


def is_location(obj: WorldObject) -> bool:
    """Whether ``go to`` goes to ``obj``: a receptacle that is not picked up (ALFWorld's static
    receptacles, ``BaseAgent.STATIC_RECEPTACLES``), or a lamp that stands on the floor."""
    if obj.cls.pickupable:
        return False
    return obj.cls.receptacle is not None or (obj.cls.name in LAMP_TYPES and obj.parent is None and obj.host is None)


def is_openable(obj: WorldObject) -> bool:
    return "openable" in obj.cls.affordances


class TextEnv(TaskEnvDriver):
    """ALFWorld's text view of a task env: its commands, observation text, admissible commands and limit.

    Args:
        env: a task env (``tasks.env.AlfredTaskEnv``; a made one is unwrapped). The text env drives
            it through a ``SkillExecutor``; the task env's own step and failure limits do not apply.
        max_steps: commands per episode (ALFWorld's 50).

    Observation: ``text`` (the welcome text after reset, then the last command's feedback), ``goal``
    (the task) and ``admissible_commands`` (sorted). ``info``: the task env's step info (goal
    conditions, success, ...; its ``steps`` counts low-level actions) with ``SkillStepInfo``'s fields
    (``skill`` is the command, ``invalid_actions`` the invalid commands) and ``admissible_commands``.
    """

    def __init__(self, env: gym.Env, max_steps: int = MAX_TEXT_STEPS):
        super().__init__(env, "text view")
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
        self.max_steps = max_steps
        self.observation_space = spaces.Dict(
            {
                "text": OBSERVATION_TEXT,
                "goal": TEXT,
                "admissible_commands": spaces.Sequence(COMMAND, stack=False),
            }
        )
        self.action_space = COMMAND
        self.executor: SkillExecutor | None = None
        self.names: dict[str, str] = {}
        """ALFWorld's name of each object id (``text_names``)."""
        self.locations: tuple[WorldObject, ...] = ()
        """The places ``go to`` reaches, in name order."""
        self.location: WorldObject | None = None
        """Where the agent is (None: the middle of the room, as the episode starts)."""
        self.arrival = None
        """The pose (``NavState``) where the last ``go to`` arrived, from which it saw the location."""
        self.goal = ""
        self._text = ""
        self._commands: dict[str, Callable[[], str | None]] = {}
        self._step_info = SkillStepInfo("", "", True, 0, 0, 0.0, 0)

    # ------------------------------------------------------------------ the world in ALFWorld's words
    def name_of(self, obj: WorldObject) -> str:
        return self.names[obj.object_id]

    def held(self) -> WorldObject | None:
        return self.world.objects[self.world.held] if self.world.held else None

    def location_of(self, obj: WorldObject) -> WorldObject | None:
        """The location an object is at: itself for a location, else the first location among the
        receptacles it is in or on, outwards (a mounted lamp: its furniture). None in hand."""
        current: WorldObject | None = obj
        while current is not None and not is_location(current):
            outer = current.parent or current.host
            current = self.world.objects[outer] if outer else None
        return current

    def _listed(self, obj: WorldObject) -> bool:
        """Whether a location's description names ``obj``: a named pickupable or lamp, not in hand,
        not in a closed receptacle."""
        return (
            obj.object_id in self.names
            and (obj.cls.pickupable or obj.cls.name in LAMP_TYPES)
            and not is_location(obj)
            and obj.object_id != self.world.held
            and not in_closed_receptacle(self.world, obj)
        )

    def visible(self, location: WorldObject) -> list[WorldObject]:
        """What a location's description lists (nothing while it is closed), in the world's order."""
        if is_openable(location) and not location.flags["isOpen"]:
            return []
        return [o for o in self.world.active() if self._listed(o) and self.location_of(o) is location]

    def describe(self, location: WorldObject) -> str:
        """``examine R`` (``alfred.twl2`` ``examineReceptacle.feedback``)."""
        name = self.name_of(location)
        items = listing([self.name_of(o) for o in self.visible(location)])
        if is_openable(location) and not location.flags["isOpen"]:
            return f"The {name} is closed."
        if is_openable(location):
            return f"The {name} is open. In it, you see {items}."
        if location.cls.receptacle is None:
            return self._examine(location)
        return f"On the {name}, you see {items}."

    def _look(self) -> str:
        """``look`` (``alfred.twl2`` ``look.feedback``); nothing lies on the floor beside a location here."""
        if self.location is None:
            everything = listing([self.name_of(o) for o in self.locations])
            return f"You are in the middle of a room. Looking quickly around you, you see {everything}."
        return f"You are facing the {self.name_of(self.location)}. Next to it, you see nothing."

    def _examine(self, obj: WorldObject) -> str:
        """``examine O`` (``alfred.twl2`` ``examineObject.feedback``): hot and cold are the object's
        temperature now (the domain's ``isHot``/``isCool``, which exclude each other), clean is the
        world's cleaned log."""
        name = self.name_of(obj)
        if obj.cls.receptacle is not None:
            inside = [self.name_of(o) for o in self.world.contents(obj.object_id) if o.object_id in self.names]
            return f"This is a normal {name}. In it, you see {listing(inside)}."
        sliced = obj.object_id in self.executor.names.wholes
        states = {
            state
            for state, holds in (
                ("clean", obj.object_id in self.world.cleaned),
                ("hot", obj.temperature == "Hot"),
                ("cool", obj.temperature == "Cold"),
                ("sliced", sliced),
            )
            if holds
        }
        rule = next((text for needs, text in EXAMINE_STATES if needs <= states), None)
        if rule is not None:
            return rule.format(name)
        if "toggleable" in obj.cls.affordances:
            return f"This {name} is {'on' if obj.flags['isToggled'] else 'off'}."
        if sliced:
            return f"This is a sliced {name}."
        return f"There's nothing special about {name}."

    def _inventory(self) -> str:
        held = self.held()
        return "You are not carrying anything." if held is None else f"You are carrying: a {self.name_of(held)}."

    # ------------------------------------------------------------------ the commands' physical effect
    def _find(self, obj: WorldObject) -> bool:
        """The skill executor's ``find`` of ``obj`` (A* to a pose that sees it); whether it went there.
        A slice answers to its whole's name there, so when that find went to a sibling slice, the
        nearest pose that sees ``obj`` itself (``tasks.expert.view_for``) is walked to instead."""
        outcome = self.executor.run(Skill(Verb.FIND, self.executor.names.name_of(obj.object_id)))
        if outcome.success and (self.executor.found is obj or (not is_location(obj) and self.sim.sees(obj))):
            return True
        view = None if is_location(obj) else view_for(self.sim, obj, limit=None)
        return view is not None and self.executor.walk(view)

    def _interact(self, action: Action, target: WorldObject) -> bool:
        """One interaction with ``target``. The location itself is acted on from the pose where ``go to``
        arrived (ALFWorld acts on a receptacle from its location; a put lands where the gaze falls, so
        a put from the pose that a ``take`` walked to can hide the object from every pose); anything
        else after a ``find`` of it when it is out of sight."""
        if target is self.location and self.sim.nav != self.arrival:
            if not self.executor.walk(self.arrival):
                return False
        elif not self.sim.sees(target) and not self._find(target):
            return False
        return self.executor.act(action, target)

    def _run(self, actions: tuple[tuple[Action, Role], ...], roles: dict[Role, WorldObject]) -> bool:
        """A heat, cool or clean command's interactions; an open of what is open already is skipped
        (THOR's forced open succeeds there). The object is put into the appliance from the nearest
        pose whose put lands in view (``tasks.expert.put_view``), since the command takes it out
        again: from the arrival pose a put can hide it from every pose (ALFWorld's THOR places it)."""
        for action, role in actions:
            target = roles[role]
            if action == Action.OpenObject and target.flags["isOpen"]:
                continue
            if action == Action.PutObject:
                done = self._put_in_view(target) and self.executor.act(action, target)
            else:
                done = self._interact(action, target)
            if not done:
                return False
        return True

    def _put_in_view(self, appliance: WorldObject) -> bool:
        """Walks to where a put into ``appliance`` (the location) lands in view: the arrival pose when
        it does from there; False when no pose does."""
        if self.sim.nav != self.arrival and not self.executor.walk(self.arrival):
            return False
        if put_lands_in_view(self.sim, appliance):
            return True
        view = put_view(self.sim, appliance)
        if view is None:
            return False
        return self.executor.walk(view)

    def _go_to(self, location: WorldObject) -> str | None:
        if not self._find(location):
            return None
        self.location = location
        self.arrival = replace(self.sim.nav)  # a copy: moves change the sim's pose in place
        return f"You arrive at {self.name_of(location)}. {self.describe(location)}".rstrip()

    def _take(self, obj: WorldObject, location: WorldObject) -> str | None:
        if not self._interact(Action.PickupObject, obj):
            return None
        return f"You pick up the {self.name_of(obj)} from the {self.name_of(location)}."

    def _move(self, obj: WorldObject, receptacle: WorldObject) -> str | None:
        if not self._interact(Action.PutObject, receptacle):
            return None
        return f"You move the {self.name_of(obj)} to the {self.name_of(receptacle)}."

    def _open(self, receptacle: WorldObject) -> str | None:
        if not self._interact(Action.OpenObject, receptacle):
            return None
        return f"You open the {self.name_of(receptacle)}. {self.describe(receptacle)}"

    def _close(self, receptacle: WorldObject) -> str | None:
        if not self._interact(Action.CloseObject, receptacle):
            return None
        return f"You close the {self.name_of(receptacle)}."

    def _use(self, lamp: WorldObject) -> str | None:
        on = not lamp.flags["isToggled"]
        if not self._interact(Action.ToggleObjectOn if on else Action.ToggleObjectOff, lamp):
            return None
        return f"You turn {'on' if on else 'off'} the {self.name_of(lamp)}."

    def _treat(
        self, verb: str, actions: tuple[tuple[Action, Role], ...], obj: WorldObject, appliance: WorldObject
    ) -> str | None:
        roles = {Role.APPLIANCE: appliance, Role.OBJECT: obj}
        faucet = self._faucet(appliance)
        if faucet is not None:
            roles[Role.FAUCET] = faucet
        if not self._run(actions, roles):
            return None
        return f"You {verb} the {self.name_of(obj)} using the {self.name_of(appliance)}."

    def _slice(self, obj: WorldObject, knife: WorldObject) -> str | None:
        if not self._interact(Action.SliceObject, obj):
            return None
        return f"You sliced the {self.name_of(obj)} with the {self.name_of(knife)}."

    def _faucet(self, basin: WorldObject) -> WorldObject | None:
        """The faucet mounted over a basin (``clean`` runs it)."""
        return next((o for o in self.world.active() if o.cls.name == "Faucet" and o.host == basin.object_id), None)

    # ------------------------------------------------------------------ the admissible commands
    def _admissible(self) -> dict[str, Callable[[], str | None]]:
        """The commands whose preconditions (``alfred.pddl``) hold now, each with its effect: it
        returns the feedback, or None when its physical actions failed."""
        here, held = self.location, self.held()
        commands: dict[str, Callable[[], str | None]] = {
            "look": self._look,
            "inventory": self._inventory,
            "help": lambda: HELP_TEXT,
        }
        for location in self.locations:
            if location is not here:
                commands[f"go to {self.name_of(location)}"] = partial(self._go_to, location)
        if held is not None:
            commands[f"examine {self.name_of(held)}"] = partial(self._examine, held)
        if here is None:
            return commands
        name = self.name_of(here)
        commands[f"examine {name}"] = partial(self.describe, here)
        accessible = not is_openable(here) or here.flags["isOpen"]
        if is_openable(here):
            verb, effect = ("close", self._close) if here.flags["isOpen"] else ("open", self._open)
            commands[f"{verb} {name}"] = partial(effect, here)
        if here.cls.name in LAMP_TYPES:
            commands[f"use {name}"] = partial(self._use, here)
        for obj in self.visible(here):
            object_name = self.name_of(obj)
            commands[f"examine {object_name}"] = partial(self._examine, obj)
            if held is None and obj.cls.pickupable:
                commands[f"take {object_name} from {name}"] = partial(self._take, obj, here)
            if obj.cls.name in LAMP_TYPES:
                commands[f"use {object_name}"] = partial(self._use, obj)
            if held is not None and "Knife" in held.cls.name and "sliceable" in obj.cls.affordances:
                commands[f"slice {object_name} with {self.name_of(held)}"] = partial(self._slice, obj, held)
            if held is not None and obj.cls.can_hold(held.cls.name) and not in_closed_receptacle(self.world, obj):
                if not is_openable(obj) or obj.flags["isOpen"]:
                    commands[f"move {self.name_of(held)} to {object_name}"] = partial(self._move, held, obj)
        if held is not None:
            held_name = self.name_of(held)
            if accessible and here.cls.can_hold(held.cls.name):
                commands[f"move {held_name} to {name}"] = partial(self._move, held, here)
            if here.cls.name == "Microwave":
                commands[f"heat {held_name} with {name}"] = partial(self._treat, "heat", HEAT_ACTIONS, held, here)
            if here.cls.name == "Fridge":
                commands[f"cool {held_name} with {name}"] = partial(self._treat, "cool", COOL_ACTIONS, held, here)
            if self._faucet(here) is not None:
                commands[f"clean {held_name} with {name}"] = partial(self._treat, "clean", CLEAN_ACTIONS, held, here)
        return commands

    @property
    def admissible_commands(self) -> tuple[str, ...]:
        """ALFWorld's admissible commands now, sorted."""
        return tuple(sorted(self._commands))

    # ------------------------------------------------------------------ gymnasium
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Resets the task env (``options`` as the skill env's: ``episode``, ``sample``, and
        ``instruction``, a task line in place of the listed goal)."""
        super().reset(seed=seed)
        options = reset_options(options)
        instruction = options.pop("instruction", None)
        obs, info = self.task_env.reset(seed=seed, options=options)
        self.goal = obs["goal"] if instruction is None else instruction
        self.executor = SkillExecutor(self.task_env, InstanceNames.of(self.world))
        self.names = text_names(self.world)
        self.locations = tuple(
            sorted(
                (o for o in self.world.active() if is_location(o)),
                key=lambda o: (type_of(o.object_id).lower(), int(self.name_of(o).rsplit(" ", 1)[1])),
            )
        )
        self.location = self.arrival = None
        self._text = f"{WELCOME}\n\n{self._look()}\n\n{TASK_LINE.format(goal=self.goal)}"
        self._commands = self._admissible()
        s, ts = info["goal_conditions"]
        self._step_info = SkillStepInfo("", "", True, 0, 0, s / ts, 0)
        return self._observation(), self._info(info)

    def step(self, action):
        if self.executor is None:
            raise ResetNeeded("the text env was stepped before reset(): call reset() first")
        if not isinstance(action, str):
            raise ValueError(f"a command is a string, got {action!r} of type {type(action).__name__}")
        command = " ".join(action.lower().split())
        alias = PUT_ALIAS.fullmatch(command)
        if alias is not None:
            command = f"move {alias[1]} to {alias[2]}"
        steps_before = self.task_env.steps
        effect = self._commands.get(command)
        feedback = effect() if effect is not None else None
        valid = feedback is not None
        self._text = feedback if valid else NOTHING_HAPPENS
        self._commands = self._admissible()
        task_info = self.task_env.step_info().to_dict()
        s, ts = task_info["goal_conditions"]
        previous = self._step_info
        self._step_info = SkillStepInfo(
            skill=command,
            feedback=self._text,
            last_skill_success=valid,
            skill_steps=previous.skill_steps + 1,
            invalid_actions=previous.invalid_actions + (not valid),
            progress=s / ts,
            low_level_steps=previous.low_level_steps + self.task_env.steps - steps_before,
        )
        terminated = bool(task_info["success"])
        truncated = not terminated and self._step_info.skill_steps >= self.max_steps
        return self._observation(), float(terminated), terminated, truncated, self._info(task_info)

    def _info(self, task_info: dict[str, Any]) -> dict[str, Any]:
        return {**task_info, **self._step_info.to_dict(), "admissible_commands": self.admissible_commands}

    def _observation(self) -> dict[str, Any]:
        return {"text": self._text, "goal": self.goal, "admissible_commands": self.admissible_commands}


def make_text_env(env_id: str = MIXED_ENV_ID, max_steps: int = MAX_TEXT_STEPS, **kwargs) -> TextEnv:
    """ALFWorld's text view of the task env ``env_id`` (``split``, ``episode``, ``width`` ... in
    ``kwargs``; RGB only: the executor's sight checks and masks render their own segmentation)."""
    kwargs.setdefault("obs_mode", "rgb")
    return TextEnv(gym.make(env_id, **kwargs), max_steps=max_steps)
