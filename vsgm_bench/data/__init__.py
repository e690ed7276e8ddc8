"""The data writers: expert demonstrations (``demos``: HDF5 in ManiSkill's trajectory layout, read
back by ``tasks.demos``), the SGG's labelled frames (``sgg``: read back by ``agents.perception.frames``),
the skill expert's demonstrations (``skill_demos``: read back by ``tasks.skills.demos``) and the
LeRobot export (``lerobot``). Each is resumable: an interrupted run loses at most what was in
flight."""
