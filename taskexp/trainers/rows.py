"""What every trainer shares: the result rows it returns, its progress callback, the evaluation seed.

The row kinds are listed in :mod:`taskexp.trainers`.
"""

from __future__ import annotations

from collections.abc import Callable

ProgressFn = Callable[[int], None]
ResultRows = list[tuple[str, dict]]

#: Evaluation sampling seed = run seed + offset (a stream of its own).
EVAL_SEED_OFFSET = 1_000_003


def curve_row(points: list[dict], **extra) -> dict:
    """A learning curve as one row of arrays: ``{key: [point[key] for point in points]}`` for the
    keys of the points that vary along the curve (``mode`` and ``episodes`` are dropped), plus ``extra``."""
    keys = [key for key in (points[0] if points else {"step": 0}) if key not in ("mode", "episodes")]
    return {**{key: [point[key] for point in points] for key in keys}, **extra}
