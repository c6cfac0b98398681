"""Robot registry: ``taskexp.robots.load("planar4")``.

Robots register a factory under a name; later modules (URDF robots) add their own entries.
"""

from __future__ import annotations

from typing import Callable

from taskexp.errors import TaskexpError
from taskexp.robots.base import Limits, Robot

_FACTORIES: dict[str, Callable[..., Robot]] = {}


def register(name: str, factory: Callable[..., Robot]) -> None:
    """Make ``load(name)`` build a robot with ``factory(**kwargs)``."""
    _FACTORIES[name] = factory


def names() -> list[str]:
    return sorted(_FACTORIES)


def load(name: str, **kwargs) -> Robot:
    """Build the robot registered as ``name``.

    A path ending in ``.urdf`` loads a user's URDF (``ee_link=...`` names the end-effector link).
    """
    if name.endswith(".urdf") and "urdf" in _FACTORIES:
        return _FACTORIES["urdf"](name, **kwargs)
    if name not in _FACTORIES:
        raise TaskexpError(f"unknown robot {name!r}; known: {', '.join(names())}")
    return _FACTORIES[name](**kwargs)


def _planar4(**kwargs) -> Robot:
    from taskexp.robots.planar import PlanarArm

    return PlanarArm(**kwargs)


register("planar4", _planar4)

try:  # URDF robots (TIAGo, KUKA iiwa, Franka Panda); optional until that module exists.
    from taskexp.robots import urdf_registry as _urdf_registry  # noqa: F401
except ImportError:  # pragma: no cover
    pass

__all__ = ["Limits", "Robot", "load", "names", "register"]
