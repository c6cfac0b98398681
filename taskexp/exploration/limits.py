"""The limits of the noise models' options: one owner per limit (issue 18).

The entropy measurement (:class:`~taskexp.exploration.measure.EntropySpec`) and learning (the methods'
``check_options``) check an option against the same :class:`Limit`, so ``--power 15`` is valid for both or
for neither. Which model uses which limit: :data:`taskexp.exploration.models.NOISE_MODELS`.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

from taskexp.errors import ConfigError
from taskexp.kinematics.jacobian_methods import DEFAULT_SINGULAR_FLOOR


@dataclass(frozen=True)
class Limit:
    """A closed interval ``[low, high]`` an option must lie in.

    :param field: the option's name (the configuration field; the CLI writes it as its flag).
    :param low: smallest value allowed.
    :param high: largest value allowed.
    :param noun: what a value is, for the error message (``a number``, ``a percentage``).
    :param note: text after the interval in the error message (what the values mean), or empty.
    :param reason: why the interval is what it is (documentation).
    """

    field: str
    low: float
    high: float
    noun: str = "a number"
    note: str = ""
    reason: str = ""

    def check(self, value: Any) -> float:
        """``value`` as a float.

        :raises ConfigError: one line, unless ``value`` is a finite number (not a ``bool``) in ``[low, high]``.
        """
        number = float(value) if isinstance(value, numbers.Real) and not isinstance(value, bool) else math.nan
        if not (math.isfinite(number) and self.low <= number <= self.high):
            note = f" ({self.note})" if self.note else ""
            raise ConfigError(self.field, f"must be {self.noun} in [{self.low:g}, {self.high:g}]{note}, got {value!r}")
        return number

    def __contains__(self, value: object) -> bool:
        try:
            self.check(value)
        except ConfigError:
            return False
        return True


def _largest_finite_power(floor: float = DEFAULT_SINGULAR_FLOOR) -> float:
    """The largest whole |p| for which ``s^{±2p}`` of a singular value at the floor stays a normal float64
    (``2 |p| |ln floor| < ln(max float64)``): 25 for the floor 1e-6."""
    return float(math.floor(math.log(2.0**1023) / (2.0 * abs(math.log(floor)))))


POWER = Limit(
    "power", -20.0, 20.0,
    reason=("The Jacobian method of power p scales singular direction i by s_i^p and E‖u‖² by Σ s_i^{2p}; at the "
            "singular-value floor 1e-6 (taskexp.kinematics) s^{±2p} = 10^{∓12p}, which float64 holds for "
            f"|p| ≤ {_largest_finite_power():g} with σ_v² = E‖u‖² / Σ s_i^{{2p}} (E‖u‖² ≤ 10⁶) also finite: "
            "20 leaves a margin (2·20·ln 1e6 ≈ 553 < 709). The thesis studies −2..2. Entropy measurement and "
            "learning share it (before issue 18: 20 and 10). Learning's float32 policy is finite only while "
            "s^{±p} fits float32, which at the floor (exactly singular Jacobians) ends near |p| = 6 for either "
            "limit; float64 distributions are finite up to the limit (tests/test_noise_models.py)."))
"""Jacobian power p of the task-space model (``taskexp entropy --power``, ``--method taas --power``)."""

NSR = Limit("nsr", 0.0, 100.0, noun="a percentage",
            reason="Null Space Reduction in percent (eq. 4.5): σ₀ = (1 − NSR/100)·σ_old ≥ 0.")
"""Null Space Reduction of the task-space model (``--nsr``)."""

BETA = Limit("beta", 0.0, 2.0, note="0 white, 1 pink, 2 red",
             reason="Exponent of the colored noise's spectrum 1/f^β: white (0) to red (2), the range both "
                    "colored-noise papers study (docs/baselines.md).")
"""Spectral exponent β of the colored model (``--beta``)."""
