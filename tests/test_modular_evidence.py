"""The modular agent against a learned source's errors (issue 30, item 2): detections of a size their
class cannot have are not remembered, an object is a target only after enough frames, the instance
acted on is re-verified where it is approached (the mask of the last success on its class from the
same pose), and the pickup out of a heating / cooling / cleaning receptacle takes the object where the
put made it appear."""

import numpy as np
from test_modular_agent import detection

from vsgm_bench.agents.base import AgentTask
from vsgm_bench.agents.modular.agent import (
    MIN_SIGHTINGS,
    SIZE_MARGIN,
    SIZE_SLACK,
    Evidence,
    ModularAgent,
    ObjectMemory,
    PutView,
    class_sizes,
)
from vsgm_bench.agents.perception import PerceivedObject
from vsgm_bench.agents.perception.classes import class_vocabulary
from vsgm_bench.envs.objects import load_manifest
from vsgm_bench.tasks.definitions import TaskParams

CLASSES = class_vocabulary()
SIZE = 40
POSE = (0.0, 0.0, 0.0, 30.0)


def _seen(name: str, half: float, columns: slice = slice(10, 20), x: float = 0.9) -> PerceivedObject:
    """A detection of ``name``: a square patch of points ``2 * half`` wide at 0.8-0.85 m height."""
    mask = np.zeros((SIZE, SIZE), dtype=bool)
    mask[10:20, columns] = True
    grid = np.linspace(-half, half, 9)
    points = np.array([[x + dx, dy, 0.8 + dz] for dx in grid for dy in grid for dz in (0.0, 0.05)])
    return detection(name, mask, points)


def test_class_sizes_come_from_the_built_meshes():
    sizes = class_sizes(CLASSES)
    low, high = np.asarray(load_manifest()["Cup"]["bounds"])
    assert np.allclose(sizes[CLASSES.index("Cup")], [np.hypot(*(high - low)[:2]), (high - low)[2]])
    assert np.isinf(sizes[CLASSES.index("Fridge")]).all()  # articulated: an open door widens it


def test_a_detection_larger_than_its_class_can_be_is_not_remembered():
    evidence = Evidence(class_sizes(CLASSES))
    cup = CLASSES.index("Cup")
    diagonal = evidence.sizes[cup][0]
    assert evidence.plausible(cup, _seen("Cup", 0.03).points)
    too_wide = SIZE_SLACK * diagonal + SIZE_MARGIN  # a patch twice as wide as the bound (a "Cup" over a spatula)
    assert not evidence.plausible(cup, _seen("Cup", too_wide).points)
    memory = ObjectMemory(by_id=False, evidence=evidence)
    memory.update([_seen("Cup", too_wide)], 0, np.zeros(3), holding=False)
    assert memory.objects == []


def test_an_object_is_a_target_only_after_enough_frames():
    memory = ObjectMemory(by_id=False, evidence=Evidence(class_sizes(CLASSES)))
    cup = CLASSES.index("Cup")
    for frame in range(MIN_SIGHTINGS):
        assert memory.of_class(cup) == []
        memory.update([_seen("Cup", 0.03)], frame, np.zeros(3), holding=False)
    assert len(memory.of_class(cup)) == 1
    exact = ObjectMemory(by_id=True)
    exact.update([_seen("Cup", 0.03)], 0, np.zeros(3), holding=False)
    assert len(exact.of_class(cup)) == 1  # the oracle's ids name objects: one frame is enough


class _Program:
    def __init__(self, params: TaskParams):
        self.params = params

    def predict(self, goal, instructions=()):
        return self.params


def _agent(params: TaskParams) -> ModularAgent:
    agent = ModularAgent(perception="sgg", program_model=_Program(params))
    agent.reset(AgentTask("", ()))
    return agent


def test_after_a_success_on_its_class_the_agent_acts_again_where_it_did():
    agent = _agent(TaskParams("pick_cool_then_place_in_recep", "Cup", parent_target="CounterTop"))
    fridge = CLASSES.index("Fridge")
    opened = _seen("Fridge", 0.3, slice(10, 20))
    elsewhere = _seen("Fridge", 0.3, slice(25, 35), x=1.2)  # a "Fridge" mask on the counter
    agent.last_done[fridge] = (opened, POSE)
    same_door = _seen("Fridge", 0.3, slice(15, 25))
    assert agent._verified_instance([elsewhere, same_door], fridge, POSE) is same_door
    assert agent._verified_instance([elsewhere], fridge, POSE) is opened  # no overlap: that mask itself
    moved = (0.25, 0.0, 0.0, 30.0)
    assert agent._verified_instance([elsewhere], fridge, moved) is elsewhere


def test_the_pickup_out_of_the_receptacle_takes_the_object_where_the_put_made_it_appear():
    agent = _agent(TaskParams("pick_cool_then_place_in_recep", "Cup", parent_target="CounterTop"))
    agent.progress.step = next(k for k, s in enumerate(agent.program) if s.kind == "CoolObject")
    agent.progress.placed.append(np.array([0.9, 0.0, 0.8]))
    cup = CLASSES.index("Cup")
    appeared = np.zeros((SIZE, SIZE), dtype=bool)
    appeared[30:35, 30:35] = True
    agent.put_view = PutView(appeared, POSE, _seen("Fridge", 0.3))
    taken = agent._verified_instance([_seen("Cup", 0.03)], cup, POSE)  # a "Cup" elsewhere in the frame
    assert taken.class_index == cup and (taken.mask == appeared).all()
    inside = _seen("Cup", 0.03, slice(28, 34))
    inside.mask[30:35, 30:35] = True
    assert agent._verified_instance([_seen("Cup", 0.03), inside], cup, POSE) is inside
