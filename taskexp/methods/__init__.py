"""Method registry: ``--method`` names and what they mean (see :class:`~taskexp.methods.base.Method`).

Adding a method is one module with a :class:`Method` subclass and one line in :data:`METHODS`.
Importing this package is light (no torch, no SB3): methods import those when they build.
"""

from __future__ import annotations

from taskexp.errors import TaskexpError
from taskexp.methods.base import OPTION_FIELDS, Method
from taskexp.methods.colored import ColoredNoiseMethod
from taskexp.methods.gsde import GSDEMethod
from taskexp.methods.ppo import PPOMethod
from taskexp.methods.rrl import RRLMethod
from taskexp.methods.taas import TAASMethod
from taskexp.methods.tsb import TSBMethod

METHODS: dict[str, Method] = {method.name: method for method in (PPOMethod(), TAASMethod(), RRLMethod(), TSBMethod(),
                                                                  ColoredNoiseMethod(), GSDEMethod())}


def get_method(name: str) -> Method:
    """The registered method ``name``; one-line error for unknown names."""
    try:
        return METHODS[name]
    except KeyError:
        raise TaskexpError(f"unknown method {name!r}; choose one of: {', '.join(METHODS)}") from None


def parse_methods(text: str) -> list[Method]:
    """Methods of a comma list (``ppo,taas``), in the order given, without repeats."""
    names = [part.strip() for part in text.split(",")]
    if not text.strip() or any(not name for name in names):
        raise TaskexpError(f"--method needs one or more method names separated by commas, got {text!r}")
    return [get_method(name) for name in dict.fromkeys(names)]


def method_names() -> list[str]:
    return list(METHODS)


def method_help() -> str:
    """``name (help); ...`` of every method, for CLI help texts."""
    return "; ".join(f"{method.name} ({method.help})" for method in METHODS.values())


__all__ = ["METHODS", "OPTION_FIELDS", "Method", "get_method", "method_help", "method_names", "parse_methods"]
