"""Parsing of value lists and ranges given on the command line.

Accepted forms: a single number (``0.5``), a comma list (``0,50,90,99.9``), an inclusive
range with the default step (``-1..2``) or with its own step (``-1..2:0.25``). A list or
range yields at most :data:`MAX_VALUES` values.
"""

from __future__ import annotations

import math

from taskexp.errors import ConfigError

#: Most values a list or range may expand to (grids multiply them; a sweep caps its grid too).
MAX_VALUES = 1000


def _number(text: str, whole: str, field: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(field, f"has a malformed value list {whole!r}: {text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise ConfigError(field, f"has a malformed value list {whole!r}: {text.strip()!r} is not finite")
    return value


def parse_values(text: str, default_step: float = 0.5, field: str = "values") -> list[float]:
    """Expand ``text`` into a list of floats (see module docstring for the syntax).

    :param field: the option the text was given for (named in errors; the CLI shows it as its flag).
    :raises ConfigError: for malformed input, a non-positive step, an empty range or more than
        :data:`MAX_VALUES` values. An empty text is an error, never a default.
    """
    whole = text
    text = text.strip()
    if not text:
        raise ConfigError(field, "is an empty value list")
    if ".." not in text:
        values = [_number(part, whole, field) for part in text.split(",")]
        if len(values) > MAX_VALUES:
            raise ConfigError(field, f"value list {whole!r} has {len(values):,} values, more than {MAX_VALUES:,}")
        return values
    if "," in text:
        raise ConfigError(field, f"has a malformed range {whole!r}: use either a..b[:step] or a comma list")
    bounds, _, step_text = text.partition(":")
    start_text, _, stop_text = bounds.partition("..")
    start, stop = _number(start_text, whole, field), _number(stop_text, whole, field)
    step = _number(step_text, whole, field) if step_text else default_step
    if not math.isfinite(step) or step <= 0:
        raise ConfigError(field, f"has a malformed range {whole!r}: the step must be a positive finite number, "
                                 f"got {step:g}")
    if stop < start:
        raise ConfigError(field, f"has a malformed range {whole!r}: the end {stop:g} is below the start {start:g}")
    intervals = (stop - start) / step  # may overflow to inf for tiny steps
    if not intervals < MAX_VALUES:
        raise ConfigError(field, f"range {whole!r} with step {step:g} has more than {MAX_VALUES:,} values")
    count = math.floor(intervals + 1e-9) + 1
    return [round(start + i * step, 12) for i in range(count)]
