"""TIAGo reaching and TIAGo shelf in PyBullet (thesis §4.6, §5.3; Tables A.9, A.11).

Modules:

* :mod:`~taskexp.envs.tiago.geometry`: goal regions and the shelf (NumPy only);
* :mod:`~taskexp.envs.tiago.sim`: the simulator, :class:`TiagoSim` (one PyBullet world:
  scene, velocity servo with joint-limit clamping, collision queries, pictures);
* :mod:`~taskexp.envs.tiago.base`: :class:`TiagoEnv`, the Gymnasium task layer holding a
  simulator; :mod:`~taskexp.envs.tiago.reach` and :mod:`~taskexp.envs.tiago.shelf`: the tasks;
* :mod:`~taskexp.envs.tiago.vec`: :class:`TiagoVecEnv`, lock-step copies for SB3;
* :mod:`~taskexp.envs.tiago.pictures`: scene images (``taskexp show``).

The names below are imported lazily, so ``import taskexp.envs.tiago.geometry`` (or a
geometry name from here) does not load PyBullet.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Ball": "geometry", "Box": "geometry", "BoxUnion": "geometry", "ShelfGeometry": "geometry",
    "StaticBox": "geometry", "REACH_GOAL_REGION": "geometry",
    "Contact": "sim", "PhysicsSettings": "sim", "TiagoSim": "sim", "drive": "sim",
    "GOAL_RADIUS": "base", "START_RANGE_FRACTION": "base", "TiagoEnv": "base",
    "TiagoReachEnv": "reach", "TiagoShelfEnv": "shelf", "TiagoVecEnv": "vec", "tiago_vec_env": "vec",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
