"""The agents of the skill and text levels (docs/SKILLS.md): ``skill-random`` and ``skill-expert``
(``scripted``), ``text-random`` and ``text-expert`` (``text``), the language-model planner ``llm``
(``llm``: any OpenAI-compatible server) and the behaviour-cloned ``skill-bc`` (``bc``). Importing
the package registers them."""

from vsgm_bench.agents.skills import bc, llm, scripted, text  # noqa: F401  (registration by import)
