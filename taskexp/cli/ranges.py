"""Parsing of value lists and ranges given on the command line.

Accepted forms: a single number (``0.5``), a comma list (``0,50,90,99.9``), an inclusive
range with the default step (``-1..2``) or with its own step (``-1..2:0.25``). A list or
range yields at most :data:`MAX_VALUES` values.
"""

from __future__ import annotations

import math

from taskexp.errors import TaskexpError

#: Most values a list or range may expand to (grids multiply them; a sweep caps its grid too).
MAX_VALUES = 1000


def _number(text: str, whole: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise TaskexpError(f"malformed value list {whole!r}: {text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise TaskexpError(f"malformed value list {whole!r}: {text.strip()!r} is not finite")
    return value


def parse_values(text: str, default_step: float = 0.5) -> list[float]:
    """Expand ``text`` into a list of floats (see module docstring for the syntax).

    :raises TaskexpError: for malformed input, a non-positive step or an empty range.
    """
    whole = text
    text = text.strip()
    if not text:
        raise TaskexpError("empty value list")
    if ".." not in text:
        values = [_number(part, whole) for part in text.split(",")]
        if len(values) > MAX_VALUES:
            raise TaskexpError(f"value list {whole!r} has {len(values):,} values, more than {MAX_VALUES:,}")
        return values
    if "," in text:
        raise TaskexpError(f"malformed range {whole!r}: use either a..b[:step] or a comma list")
    bounds, _, step_text = text.partition(":")
    start_text, _, stop_text = bounds.partition("..")
    start, stop = _number(start_text, whole), _number(stop_text, whole)
    step = _number(step_text, whole) if step_text else default_step
    if not math.isfinite(step) or step <= 0:
        raise TaskexpError(f"malformed range {whole!r}: step must be a positive finite number, got {step:g}")
    if stop < start:
        raise TaskexpError(f"malformed range {whole!r}: end {stop:g} is below start {start:g}")
    intervals = (stop - start) / step  # may overflow to inf for tiny steps
    if not intervals < MAX_VALUES:
        raise TaskexpError(f"range {whole!r} with step {step:g} has more than {MAX_VALUES:,} values")
    count = int(math.floor(intervals + 1e-9)) + 1
    return [round(start + i * step, 12) for i in range(count)]
