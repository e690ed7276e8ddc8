"""Agents that act in the benchmark: the protocol, the registry, the random and expert agents and
the behaviour-cloned ``seq2seq``, ``moca`` and ``vsgm`` agents (``agents/learned.py``).

The VSGM paper: Cheng Yu Tsai, Mu-Chun Su, "VSGM - Enhance robot task understanding ability
through visual semantic graph" (National Central University; no arXiv id published; code
https://github.com/roy402/VSGM).
Baselines: MOCA (Singh et al., ICCV 2021, arXiv:2012.03208) and ALFRED's Seq2Seq+PM (Shridhar et
al., CVPR 2020, arXiv:1912.01734).
"""

from vsgm_bench.agents import remote as _remote  # noqa: F401  (registers remote: an agent served over the network)
from vsgm_bench.agents import skills  # noqa: F401  (registers the skill and text levels' agents)
from vsgm_bench.agents.base import AGENTS, LEARNED_AGENTS, Agent, make_agent, register_agent  # noqa: F401
from vsgm_bench.agents.modular import agent as _modular  # noqa: F401  (registers modular)

for _name, _entry_point in LEARNED_AGENTS.items():
    AGENTS.register_entry_point(_name, _entry_point)
