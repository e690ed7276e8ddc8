"""ALFRED's seven task types (goal conditions, sampler, expert, language)."""
