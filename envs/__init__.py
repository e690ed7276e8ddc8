"""The ManiSkill household world: object catalog, geometry, floor plans, robot, actions.

Importing this package registers ``VSGM-Household-v0`` (gymnasium, numpy) and
``VSGM-HouseholdSim-v0`` (ManiSkill, batched torch).
"""

from vsgm_bench.envs import household  # noqa: F401  (registration by import)
