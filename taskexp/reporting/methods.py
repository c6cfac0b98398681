"""Report cells and selectors, read from the method registry (:mod:`taskexp.methods`).

Reports are registry-agnostic: a table's columns come from the methods present in the
database, not from a list of names, and everything a report says about a method comes from its
:class:`~taskexp.methods.base.Method`:

* its display label (:attr:`Method.label`: ``PPO``, ``TAAS``, ``colored noise``);
* the cell coordinates that tell its runs apart (:attr:`Method.cell_options`): the Std of every run, the
  method's table axes (:attr:`Option.axis`: TAAS' ``nsr``, one column per value) and its variants
  (:attr:`Option.variant`: TSB's ``bias_init``, ``TSB (shifted)``), each labelled by its
  :attr:`Option.label`;
* the selector syntax of ``--a`` / ``--b``: ``method[:option=value,...]`` over ``std`` and those options,
  e.g. ``taas:nsr=50``, ``tsb:bias_init=shifted``.

Reporting's own knowledge is the thesis' table format: :data:`THESIS_METHOD`, whose columns are headed by
the value of :data:`THESIS_AXIS` alone (``50 %``).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

from taskexp.errors import TaskexpError
from taskexp.methods import METHODS, Option

THESIS_METHOD = "taas"
"""The method of the thesis' chapter-4 tables (TAAS with p = 0, one column per NSR)."""

THESIS_AXIS = "nsr"
"""The axis of :data:`THESIS_METHOD` in the thesis' tables: its columns are headed ``0 %``, ``50 %``, ..."""


def cell_options(method: str) -> tuple[Option, ...]:
    """The options that tell runs of ``method`` apart in reports (:attr:`Method.cell_options`; none for a
    method the registry does not know).

    :param method: a ``--method`` name, as stored.
    """
    known = METHODS.get(method)
    return () if known is None else known.cell_options


def method_label(method: str) -> str:
    """Display label of a method: its :attr:`Method.label` (``ppo`` → ``PPO``; a method the registry does not
    know: its stored name).

    :param method: a ``--method`` name, as stored.
    """
    known = METHODS.get(method)
    return method if known is None else known.label


#: The options of every selector: the Std, then every registered method's cell options, in registry order.
SELECTOR_OPTIONS: dict[str, type] = {"std": float} | {option.name: option.kind for method in METHODS.values()
                                                      for option in method.cell_options}


def _text(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _stored(option: Option, value: Any) -> Any:
    """A stored value of ``option`` as a cell coordinate (numbers as floats; ``None`` and NaN: not given)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    return float(value) if option.kind is float else value


@dataclass(frozen=True, order=True)
class Cell:
    """Coordinates of one table cell: the runs of one method at one setting (all seeds).

    :param method: the ``--method`` name.
    :param std: the runs' Std (``None``: none stored).
    :param options: the method's :func:`cell_options` that the runs give, as ``(name, value)`` pairs in the
        method's label order (options not given are left out); :meth:`of` builds it from keywords.
    :param physics: the runs' physics engine where it is not the default (``mujoco``; ``None``: PyBullet or
        none): runs on another engine are other cells, never pooled with the default's.
    """

    method: str
    std: float | None = None
    options: tuple[tuple[str, Any], ...] = ()
    physics: str | None = None

    @classmethod
    def of(cls, method: str, std: float | None = None, physics: str | None = None, **values: Any) -> Cell:
        """The cell of ``method`` at ``std`` with the cell options ``values`` (``None``: not given).

        :param method: the ``--method`` name.
        :param std: the runs' Std.
        :param physics: as :attr:`physics`.
        :param values: values of the method's :func:`cell_options`; a value of another option is a
            :class:`TaskexpError`.
        """
        names = [option.name for option in cell_options(method)]
        if unknown := sorted(name for name, value in values.items() if value is not None and name not in names):
            raise TaskexpError(f"method {method} has no report cells by {', '.join(unknown)} "
                               f"(it has: {', '.join(names) or 'none'})")
        return cls(method, std, tuple((name, values[name]) for name in names if values.get(name) is not None),
                   physics)

    @classmethod
    def of_config(cls, config: Mapping[str, Any]) -> Cell:
        """The cell of a stored run configuration (as :func:`~taskexp.reporting.runs.normalised_config` fills
        it in): its method, Std, physics and the values of the method's :func:`cell_options`.

        :param config: the stored ``train`` configuration.
        """
        method = config["method"]
        std = config.get("std")
        values = {option.name: _stored(option, config.get(option.name)) for option in cell_options(method)}
        return cls.of(method, None if std is None or math.isnan(std) else float(std), config.get("physics"),
                      **values)

    def value(self, name: str) -> Any:
        """The value of the cell option ``name`` (``None`` where the cell has none).

        :param name: an option name (:data:`SELECTOR_OPTIONS`).
        """
        return self.std if name == "std" else dict(self.options).get(name)

    def with_options(self, **values: Any) -> Cell:
        """This cell with the cell options ``values`` set (``None``: left out).

        :param values: values of the method's :func:`cell_options`.
        """
        return replace(self, options=Cell.of(self.method, **(dict(self.options) | values)).options)

    @property
    def nsr(self) -> float | None:
        """The NSR of the thesis' tables (:data:`THESIS_AXIS`; ``None`` for methods without one)."""
        return self.value(THESIS_AXIS)

    @property
    def option_key(self) -> tuple:
        """Sort key of the cell's options: numbers by value before text (``β = 1`` before ``β = 2``)."""
        return tuple((name, isinstance(value, str), value if isinstance(value, str) else float(value))
                     for name, value in self.options)

    @property
    def bias_init(self) -> str | None:
        """TSB's bias initialisation of the thesis' chapter-5 figures (``None`` for methods without one)."""
        return self.value("bias_init")

    def _labelled(self, axis: bool) -> list[tuple[str, Any, Option]]:
        given = dict(self.options)
        return [(option.name, given[option.name], option) for option in cell_options(self.method)
                if option.name in given and option.axis == axis]

    @property
    def variant(self) -> str:
        """The method with its options that are not table axes (``tsb:bias_init=shifted``)."""
        variants = ",".join(f"{name}={_text(value)}" for name, value, _ in self._labelled(axis=False))
        variant = self.method + (f":{variants}" if variants else "")
        return variant if self.physics is None else f"{variant}:physics={self.physics}"

    @property
    def _name(self) -> str:
        """The method's label with its variants and engine: ``TSB (shifted)``, ``TAAS [mujoco]``."""
        variants = ", ".join(filter(None, (option.label(value) for _, value, option in self._labelled(axis=False))))
        engine = "" if self.physics is None else f" [{self.physics}]"
        return method_label(self.method) + (f" ({variants})" if variants else "") + engine

    @property
    def column(self) -> str:
        """Column label in a Std × NSR grid: ``50 %`` for the thesis' method, else ``PPO``, ``TSB (shifted)``;
        ``[mujoco]`` appended for another physics engine than the default."""
        axes = self._labelled(axis=True)
        if self.method == THESIS_METHOD and [name for name, _, _ in axes] == [THESIS_AXIS]:
            return f"{axes[0][1]:g} %" + ("" if self.physics is None else f" [{self.physics}]")
        return " ".join([self._name, *filter(None, (option.label(value) for _, value, option in axes))])

    @property
    def label(self) -> str:
        """Full human-readable label: ``TAAS, Std 1, NSR 50 %`` (``TAAS [mujoco], ...`` on MuJoCo)."""
        parts = [self._name] + ([] if self.std is None else [f"Std {self.std:g}"])
        parts += [option.label(value) for _, value, option in self._labelled(axis=True)]
        return ", ".join(part for part in parts if part)


@dataclass(frozen=True)
class Selector:
    """A set of cells named on the command line: ``method[:option=value,...]``.

    :param method: the ``--method`` name.
    :param options: ``(name, value)`` pairs of :data:`SELECTOR_OPTIONS` a cell must have.
    """

    method: str
    options: tuple[tuple[str, object], ...] = ()

    def matches(self, cell: Cell) -> bool:
        """Whether ``cell`` is one of the selected (numbers compared to within 10⁻⁹).

        :param cell: a report cell.
        """
        if cell.method != self.method:
            return False
        for name, value in self.options:
            have = cell.value(name)
            if isinstance(value, float):
                if have is None or not math.isclose(have, value, abs_tol=1e-9):
                    return False
            elif have != value:
                return False
        return True

    def __str__(self) -> str:
        if not self.options:
            return self.method
        return self.method + ":" + ",".join(f"{k}={_text(v)}" for k, v in self.options)


def _finite_number(text: str) -> float | None:
    with contextlib.suppress(ValueError):
        number = float(text)
        return number if math.isfinite(number) else None
    return None


def parse_selector(text: str) -> Selector:
    """Parse ``method[:option=value,...]`` (options: :data:`SELECTOR_OPTIONS`; numbers must be finite).

    :param text: the selector as given on the command line.
    """
    method, _, rest = text.strip().partition(":")
    if not method:
        raise TaskexpError(f"malformed selector {text!r}: expected method[:option=value,...], e.g. taas:nsr=50")
    options: list[tuple[str, object]] = []
    for item in filter(None, (part.strip() for part in rest.split(","))):
        name, equals, value = item.partition("=")
        if not equals or name not in SELECTOR_OPTIONS:
            raise TaskexpError(f"malformed selector {text!r}: options are {', '.join(SELECTOR_OPTIONS)} "
                               f"as option=value")
        if SELECTOR_OPTIONS[name] is str:
            options.append((name, value))
            continue
        number = _finite_number(value)
        if number is None:
            raise TaskexpError(f"malformed selector {text!r}: {name} needs a finite number, got {value!r}")
        options.append((name, number))
    return Selector(method, tuple(options))
