"""Agents that act in the benchmark: the protocol, the registry, the random and expert agents and
the behaviour-cloned ``seq2seq``, ``moca`` and ``vsgm`` agents (``agents/learned.py``)."""

from vsgm_bench.agents.base import AGENTS, Agent, make_agent, register_agent  # noqa: F401
from vsgm_bench.agents.base import register_learned_agents

register_learned_agents()
