"""The agents of the skill and text levels (docs/SKILLS.md): ``skill-random`` and ``skill-expert``
(``scripted``), ``text-random`` and ``text-expert`` (``text``), the language-model planner ``llm``
(``llm``: any OpenAI-compatible server; ``chat`` its client), its text-level counterpart ``text-llm``
(``text_llm``, ReAct-style) and the behaviour-cloned ``skill-bc`` (``bc``). Importing the package
registers them."""

from vsgm_bench.agents.skills import bc, llm, scripted, text, text_llm  # noqa: F401  (registration by import)
