"""vsgm-bench: ALFRED's household tasks on ManiSkill 3 / SAPIEN, and the VSGM agent.

Importing the package registers its environments with gymnasium (ManiSkill's convention of
registration by import): ``gymnasium.make("VSGM-PickPlace-v0")``, ``"VSGM-Household-v0"``, ...
The world's envs are registered by ``vsgm_bench.envs``; the task envs by entry point (gymnasium's
``"module:attribute"``), so that importing the package loads no task, agent or evaluation code
until one of them is made.
"""

__version__ = "0.4.0"
"""The package version, bumped on every change that can move a score (CHANGELOG.md); results.json records it."""

import gymnasium as _gym  # noqa: E402

from vsgm_bench import envs as _envs  # noqa: E402  (registers VSGM-Household-v0, VSGM-HouseholdSim-v0)

TASK_ENV_ENTRY_POINTS = {
    "VSGM-PickPlace-v0": "vsgm_bench.tasks.env:PickPlaceEnv",
    "VSGM-StackPlace-v0": "vsgm_bench.tasks.env:StackPlaceEnv",
    "VSGM-PlaceTwo-v0": "vsgm_bench.tasks.env:PlaceTwoEnv",
    "VSGM-Examine-v0": "vsgm_bench.tasks.env:ExamineEnv",
    "VSGM-HeatPlace-v0": "vsgm_bench.tasks.env:HeatPlaceEnv",
    "VSGM-CoolPlace-v0": "vsgm_bench.tasks.env:CoolPlaceEnv",
    "VSGM-CleanPlace-v0": "vsgm_bench.tasks.env:CleanPlaceEnv",
    "VSGM-Mixed-v0": "vsgm_bench.tasks.env:MixedEnv",
}
"""Each task env id (``tasks.env.TASK_ENVS``, a test holds the two equal) and its class."""

for _env_id, _entry_point in TASK_ENV_ENTRY_POINTS.items():
    _gym.register(_env_id, entry_point=_entry_point, max_episode_steps=_envs.household.MAX_STEPS)
