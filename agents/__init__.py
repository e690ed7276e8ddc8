"""Agents that act in the benchmark: the protocol, the registry, and the random and expert agents
(the learned ones come with the agent issue)."""

from vsgm_bench.agents.base import AGENTS, Agent, make_agent, register_agent  # noqa: F401
