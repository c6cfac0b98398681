"""taskexp: benchmarking task-space exploration in robot reinforcement learning.

Importing the package registers the Gymnasium environments (``taskexp/PlanarReach-v0``, ...)
without importing torch, Stable-Baselines3 or PyBullet.
"""

__version__ = "0.1.0"

from taskexp.errors import TaskexpError

from taskexp.envs import register_envs as _register_envs

_register_envs()

__all__ = ["TaskexpError", "__version__"]
