"""Robot registry: ``taskexp.robots.load("planar4")``, ``load("tiago")``, ...

A robot is registered under a name with a factory: a callable, or a ``"module:function"``
string imported only when the robot is built, so the registry itself imports neither
PyBullet nor torch (it is on the CLI's start-up path). A path ending in ``.urdf`` loads a
user's URDF: ``load("my_arm.urdf", ee_link="tool0")``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from taskexp.errors import TaskexpError
from taskexp.robots.base import Limits, Robot

_FACTORIES: dict[str, Callable[..., Robot] | str] = {}


def register(name: str, factory: Callable[..., Robot] | str) -> None:
    """Make ``load(name, **kwargs)`` build a robot with ``factory(**kwargs)``."""
    _FACTORIES[name] = factory


def names() -> list[str]:
    return sorted(_FACTORIES)


def _resolve(factory: Callable[..., Robot] | str) -> Callable[..., Robot]:
    if callable(factory):
        return factory
    module, _, function = factory.partition(":")
    return getattr(importlib.import_module(module), function)


def load(name: str, **kwargs) -> Robot:
    """Build the robot registered as ``name`` (or the URDF at the path ``name``)."""
    if name.endswith(".urdf"):
        if not kwargs.get("ee_link"):
            raise TaskexpError(f"loading {name} needs ee_link=<name of the end-effector link>")
        return _resolve("taskexp.robots.urdf:from_urdf")(name, **kwargs)
    if name not in _FACTORIES:
        raise TaskexpError(f"unknown robot {name!r}; known: {', '.join(names())}")
    return _resolve(_FACTORIES[name])(**kwargs)


register("planar4", "taskexp.robots.planar:PlanarArm")
register("tiago", "taskexp.robots.urdf:tiago")
register("tiago-dual-right", "taskexp.robots.tiago_model:tiago_dual_right")
register("kuka_iiwa", "taskexp.robots.urdf:kuka_iiwa")
register("franka_panda", "taskexp.robots.urdf:franka_panda")

__all__ = ["Limits", "Robot", "load", "names", "register"]
