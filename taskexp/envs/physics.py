"""The physics engines of the TIAGo tasks (``--physics``; :attr:`taskexp.envs.EnvSpec.physics`).

PyBullet (:class:`~taskexp.envs.tiago.sim.TiagoSim`, the default, every stored run) and MuJoCo
(:class:`~taskexp.envs.tiago.mujoco_sim.MujocoTiagoSim`, docs/tiago.md). A module of its own, below
:mod:`taskexp.envs` (which re-exports both names), so that the simulators read it without importing
the environment registry.
"""

from __future__ import annotations

PHYSICS_ENGINES = ("pybullet", "mujoco")
DEFAULT_PHYSICS = "pybullet"
