"""EB-ALFRED's skill level on the household world (issue 17, items 1 and 2).

An LLM or VLM planner chooses one of an episode's text skills (``find a Cabinet_2``, ``pick up the
Apple``, ``put down the object in hand`` ...) by its index; the skill runs as the low-level ALFRED
actions it stands for, through the task env (navigation by A* to a pose that sees the target,
interactions with the target's instance segment as mask), so its effect is the physical one and
the goal conditions are the task env's.

* ``skills.names``: EmbodiedBench's skill vocabulary, the episode's skill list and instance names;
* ``skills.executor``: ``SkillExecutor``, one skill as low-level actions, with EB-ALFRED's feedback;
* ``skills.env``: ``SkillEnv``, the gymnasium env of the skill level (a wrapper of a task env);
* ``skills.evaluation``: an agent on skill-level episodes, its results and their aggregate.

docs/SKILLS.md describes the interface, its strings and limits and how it differs from EB-ALFRED.
"""
