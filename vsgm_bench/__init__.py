"""vsgm-bench: ALFRED's household tasks on ManiSkill 3 / SAPIEN, and the VSGM agent.

Importing the package registers its environments with gymnasium (ManiSkill's convention of
registration by import).
"""

__version__ = "0.1.0"
