"""sdax: Skill Discovery As eXploration for agile quadruped parkour on MuJoCo Warp."""

__version__ = "0.1.0"
