"""vsgm-bench: ALFRED's household tasks on ManiSkill 3 / SAPIEN, and the VSGM agent.

Importing the package registers its environments with gymnasium (ManiSkill's convention of
registration by import): ``gymnasium.make("VSGM-PickPlace-v0")``, ``"VSGM-Household-v0"``, ...
"""

__version__ = "0.1.0"

from vsgm_bench import envs, tasks  # noqa: E402,F401  (registers the environments)
