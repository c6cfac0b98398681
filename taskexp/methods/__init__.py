"""Method registry: ``--method`` names and what they mean (see :class:`~taskexp.methods.base.Method`).

Adding a method is one module with a :class:`Method` subclass (its :class:`Option` s declared on it) and
one line in :data:`METHODS` (docs/runs-and-sweeps.md § "Adding a method").
Importing this package is light (no torch, no SB3): methods import those when they build.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from taskexp.errors import ConfigError, TaskexpError
from taskexp.methods.base import Method, Option
from taskexp.methods.colored import ColoredNoiseMethod
from taskexp.methods.gsde import GSDEMethod
from taskexp.methods.ppo import PPOMethod
from taskexp.methods.rrl import RRLMethod
from taskexp.methods.taas import TAASMethod
from taskexp.methods.tsb import TSBMethod

METHODS: dict[str, Method] = {method.name: method for method in (PPOMethod(), TAASMethod(), RRLMethod(), TSBMethod(),
                                                                  ColoredNoiseMethod(), GSDEMethod())}


def _declared(methods: Iterable[Method]) -> dict[str, Option]:
    """Every option the ``methods`` declare, once, in registry order; a name declared twice must be one
    :class:`Option` (methods that share an option share its declaration: ``controller_gain``)."""
    options: dict[str, Option] = {}
    for method in methods:
        for option in method.declared_options:
            if options.setdefault(option.name, option) is not option:
                raise TypeError(f"option {option.name} is declared twice, differently (method {method.name}); "
                                "methods that share an option share its Option")
    return options


#: Every method option (:class:`Option`) by name, in registry order.
OPTIONS: dict[str, Option] = _declared(METHODS.values())

#: The method-specific fields of a run configuration (``None`` where a method does not use them).
OPTION_FIELDS = tuple(OPTIONS)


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


def option_users(name: str) -> list[Method]:
    """The methods that use the option ``name``, in registry order."""
    return [method for method in METHODS.values() if name in method.options]


def resolve_options(method: Method, given: Mapping[str, Any]) -> dict[str, Any]:
    """Every one of :data:`OPTION_FIELDS` for a run of ``method``: its own options as :meth:`Method.resolve`
    makes them (given or default, checked), ``None`` for the others; an option given (not ``None``) that
    ``method`` does not use is a :class:`ConfigError` naming the methods that do."""
    for name, value in given.items():
        if name not in OPTIONS:
            raise TaskexpError(f"unknown method option {name!r}")
        if value is not None and name not in method.options:
            users = ", ".join(user.name for user in option_users(name))
            raise ConfigError(name, f"does not apply to method {method.name} (only to {users})")
    return {name: None for name in OPTIONS} | method.resolve(given)


def method_names() -> list[str]:
    return list(METHODS)


def method_help() -> str:
    """``name (help); ...`` of every method, for CLI help texts."""
    return "; ".join(f"{method.name} ({method.help})" for method in METHODS.values())


__all__ = ["METHODS", "OPTIONS", "OPTION_FIELDS", "Method", "Option", "get_method", "method_help", "method_names",
           "option_users", "parse_methods", "resolve_options"]
