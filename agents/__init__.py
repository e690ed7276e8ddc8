"""Agents that act in the benchmark: the VSGM agent and its baselines."""
