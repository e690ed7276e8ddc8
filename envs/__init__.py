"""The ManiSkill household world: object catalog, procedural geometry, SAPIEN builders."""
