"""ALFRED's seven task types: goal conditions, sampler, planning expert, language, task envs.

The package ``vsgm_bench`` registers their envs ``VSGM-PickPlace-v0``, ``VSGM-StackPlace-v0``,
``VSGM-PlaceTwo-v0``, ``VSGM-Examine-v0``, ``VSGM-HeatPlace-v0``, ``VSGM-CoolPlace-v0``,
``VSGM-CleanPlace-v0`` and ``VSGM-Mixed-v0`` by entry point, so importing one module of this
package loads no other. Each type is one ``TaskType`` of ``tasks.definitions.TASK_TYPES``; each env
id's class (``tasks.env.TASK_ENVS``) documents its task.
"""
