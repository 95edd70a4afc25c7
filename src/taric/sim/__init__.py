"""The CPU-fast outdoor simulator: 2.5D worlds, scenes, a numba renderer, robot, sim perception.

Importing ``taric.sim`` registers the Gymnasium environment ``taric/OutdoorVLN-v0``.
"""

import gymnasium

ENV_ID = "taric/OutdoorVLN-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="taric.sim.env:OutdoorVLNEnv")

__all__ = ["ENV_ID"]
