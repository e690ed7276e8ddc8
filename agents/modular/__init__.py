"""The modular map-and-program agent (issue 30): FILM's design (Min et al., ICLR 2022,
arXiv:2110.07342) with Prompter's and CAPEAM's deterministic-policy fixes, on the benchmark's own
senses (reference note ``modular-agents.md``).

The parts, each in its own module:

* ``program``: instruction -> subgoal program (a learned type/argument classifier over sentence
  embeddings, FILM's templates per predicted type);
* ``semantic_map``: the world-frame top-down grid from depth, camera and perceived classes;
* ``search``: A* over the agent's 0.25 m / 90° pose grid, interaction poses, prior-ranked frontiers;
* ``agent``: the registered agent ``modular``, its recovery and its failure taxonomy.
"""
