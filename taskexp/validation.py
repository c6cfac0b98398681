"""Checks of single configuration values, shared by the configuration objects.

Every input is validated once, where its configuration object is built (:class:`~taskexp.agents.config.RunConfig`,
:class:`~taskexp.exploration.measure.EntropySpec`, the figure requests of :mod:`taskexp.reporting.requests`),
under its neutral field name: each check raises :class:`~taskexp.errors.ConfigError` ``(field, problem)``, which
the CLI shows with the field written as its flag (:meth:`~taskexp.errors.ConfigError.for_flag`).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from taskexp.errors import ConfigError

#: Largest seed of a measurement or a picture: NumPy's legacy seeding (``np.random.seed``, which
#: Stable-Baselines3's ``set_random_seed`` calls) takes at most 2**32 − 1. Training runs take at
#: most 2**31 − 1 (:data:`taskexp.agents.config.MAX_SEED`: derived seeds add offsets).
MAX_SEED = 2**32 - 1

#: File formats a figure may be written in (matplotlib picks the format from the suffix).
FIGURE_FORMATS = ("png", "pdf", "svg", "eps", "jpg", "jpeg", "tif", "tiff", "webp")


def whole(field: str, value: Any, low: int, high: int) -> int:
    """``value`` as an ``int`` in ``[low, high]`` (a ``bool`` is not a number here).

    :raises ConfigError: otherwise.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not low <= int(value) <= high:
        raise ConfigError(field, f"must be a whole number in [{low:,}, {high:,}], got {value!r}")
    return int(value)


def seed(value: Any, field: str = "seed", high: int = MAX_SEED) -> int:
    """A seed: a whole number in ``[0, high]``."""
    return whole(field, value, 0, high)


def number(field: str, value: Any, low: float = -math.inf, high: float = math.inf, positive: bool = False) -> float:
    """``value`` as a finite ``float`` in ``[low, high]`` (and above 0 if ``positive``).

    :raises ConfigError: for NaN, ±inf, a non-number or a value out of range.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ConfigError(field, f"must be a finite number, got {value!r}")
    value = float(value)
    if (positive and value <= 0) or not low <= value <= high:
        raise ConfigError(field, f"must be {_range_text(low, high, positive)}, got {value:g}")
    return value


def _range_text(low: float, high: float, positive: bool) -> str:
    if positive:
        return "a positive finite number" if math.isinf(high) else f"a positive number of at most {high:g}"
    if math.isinf(low):
        return "a finite number" if math.isinf(high) else f"a number of at most {high:g}"
    return f"a number of at least {low:g}" if math.isinf(high) else f"a number in [{low:g}, {high:g}]"


def numbers_in(field: str, values: Sequence[Any], low: float = -math.inf, high: float = math.inf,
               length: int | None = None) -> tuple[float, ...]:
    """A non-empty sequence of finite numbers in ``[low, high]`` (of ``length`` values, if given)."""
    if length is not None and len(values) != length:
        raise ConfigError(field, f"needs {length} values, got {len(values)}")
    if not values:
        raise ConfigError(field, "needs at least one value")
    return tuple(number(field, value, low, high) for value in values)


def output_file(field: str, path: str | Path, formats: Sequence[str] = FIGURE_FORMATS) -> str:
    """The path of a figure to write: its suffix names one of ``formats``, and it is not a directory.

    Without this, matplotlib writes ``x`` as ``x.png`` and ``.`` as ``.png``: another file than the one
    reported.

    :raises ConfigError: otherwise.
    """
    text = str(path)
    suffix = Path(text).suffix.lower().lstrip(".")
    if text.endswith(("/", "\\")) or Path(text).is_dir():
        raise ConfigError(field, f"names a directory, not a file: {text}")
    if suffix not in formats:
        names = ", ".join(f".{name}" for name in formats)
        raise ConfigError(field, f"must name a {names} file, got {text}")
    return text
