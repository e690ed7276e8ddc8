"""The evaluators, behind one seam: a run (``runner.RunSpec``) is a list of jobs, each a listed
episode under one annotation, evaluated at its level by the same runner (workers, Ray, resumable
run folders, records) and aggregated into one results.json.

| module | what |
|---|---|
| ``runner`` | ``RunSpec``, jobs (episode selection), workers and Ray, run folders, results.json |
| ``low`` | ALFRED's level: ``evaluate_episode`` and ALFRED's subgoal evaluation (``evaluate_subgoal``) |
| ``skill`` | EB-ALFRED's skill level and ALFWorld's text level: ``evaluate_skill_episode`` |
| ``metrics`` | ALFRED's metrics (SR, GC, PLW) and their aggregation; EB-ALFRED's are in ``skill`` |
"""
