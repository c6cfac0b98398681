"""What the reports need to know about training methods, in one place.

Reports are registry-agnostic: a table's columns come from the methods present in the
database, not from a list of names. The little knowledge left is here, so that it can read
the method registry (``taskexp.methods``) once that exists:

* a method's display label (its name in capitals: ``ppo`` → ``PPO``);
* ``THESIS_METHOD``: the method the thesis' Tables A.1–A.6 report (TAAS, by NSR);
* the cell coordinates that tell runs of one method apart in a table (``std``, ``nsr``, and
  ``bias_init`` for methods that have one);
* the selector syntax of ``--a`` / ``--b``: ``method[:option=value,...]``, e.g. ``taas:nsr=50``,
  ``tsb:bias_init=shifted``.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

from taskexp.errors import TaskexpError

THESIS_METHOD = "taas"
"""The method of the thesis' chapter-4 tables (TAAS with p = 0, one column per NSR)."""

SELECTOR_OPTIONS = ("std", "nsr", "bias_init")


def method_label(method: str) -> str:
    """Display label of a method: its name in capitals (``ppo`` → ``PPO``, ``taas`` → ``TAAS``).

    The one place to read the method registry's label from once ``taskexp.methods`` exists.
    """
    return method.upper()


@dataclass(frozen=True, order=True)
class Cell:
    """Coordinates of one table cell: the runs of one method at one setting (all seeds)."""

    method: str
    std: float | None = None
    nsr: float | None = None
    bias_init: str | None = None
    #: The runs' physics engine where it is not the default (``mujoco``; ``None``: PyBullet or none):
    #: runs on another engine are other cells, never pooled with the default's.
    physics: str | None = None

    @property
    def variant(self) -> str:
        """The method with its options that are not table axes (``tsb:bias_init=shifted``)."""
        variant = self.method if self.bias_init is None else f"{self.method}:bias_init={self.bias_init}"
        return variant if self.physics is None else f"{variant}:physics={self.physics}"

    @property
    def _engine(self) -> str:
        return "" if self.physics is None else f" [{self.physics}]"

    @property
    def column(self) -> str:
        """Column label in a Std × NSR grid: ``50 %`` for the thesis' method, else ``PPO``, ``TSB (shifted)``;
        ``[mujoco]`` appended for another physics engine than the default."""
        if self.nsr is not None:
            nsr = f"{self.nsr:g} %" if self.method == THESIS_METHOD else f"{method_label(self.method)} {self.nsr:g} %"
            return nsr + self._engine
        return method_label(self.method) + ("" if self.bias_init is None else f" ({self.bias_init})") + self._engine

    @property
    def label(self) -> str:
        """Full human-readable label: ``TAAS, Std 1, NSR 50 %`` (``TAAS [mujoco], ...`` on MuJoCo)."""
        parts = [method_label(self.method) + ("" if self.bias_init is None else f" ({self.bias_init})") + self._engine]
        if self.std is not None:
            parts.append(f"Std {self.std:g}")
        if self.nsr is not None:
            parts.append(f"NSR {self.nsr:g} %")
        return ", ".join(parts)


@dataclass(frozen=True)
class Selector:
    """A set of cells named on the command line: ``method[:option=value,...]``."""

    method: str
    options: tuple[tuple[str, object], ...] = ()

    def matches(self, cell: Cell) -> bool:
        if cell.method != self.method:
            return False
        for name, value in self.options:
            have = getattr(cell, name)
            if isinstance(value, float):
                if have is None or not math.isclose(have, value, abs_tol=1e-9):
                    return False
            elif have != value:
                return False
        return True

    def __str__(self) -> str:
        if not self.options:
            return self.method
        return self.method + ":" + ",".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                                            for k, v in self.options)


def _finite_number(text: str) -> float | None:
    with contextlib.suppress(ValueError):
        number = float(text)
        return number if math.isfinite(number) else None
    return None


def parse_selector(text: str) -> Selector:
    """Parse ``method[:option=value,...]`` (options: std, nsr, bias_init)."""
    method, _, rest = text.strip().partition(":")
    if not method:
        raise TaskexpError(f"malformed selector {text!r}: expected method[:option=value,...], e.g. taas:nsr=50")
    options: list[tuple[str, object]] = []
    for item in filter(None, (part.strip() for part in rest.split(","))):
        name, equals, value = item.partition("=")
        if not equals or name not in SELECTOR_OPTIONS:
            raise TaskexpError(f"malformed selector {text!r}: options are {', '.join(SELECTOR_OPTIONS)} "
                               f"as option=value")
        if name == "bias_init":
            options.append((name, value))
            continue
        number = _finite_number(value)
        if number is None:
            raise TaskexpError(f"malformed selector {text!r}: {name} needs a finite number, got {value!r}")
        options.append((name, number))
    return Selector(method, tuple(options))
