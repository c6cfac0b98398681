"""TSB's initial bias distribution, derived from each environment's goal region (thesis §5.3, §5.3.2, Fig. 5.7).

The thesis initialises the bias policy "such that its mean is at the center of the shelf,
and two times its standard deviation covers all expected goal positions" (well-informed);
the shifted initialisation moves the centre "to the edge of the shelf", the large-variance
one doubles the standard deviation. No numbers are given, so they are derived here from the
goal regions our environments sample from (numbers per environment in ``docs/tsb.md``):

* :func:`~taskexp.envs.goal_region`: the bounding box of the goals, its centre and the covering radius
  ``R`` (the largest distance of a goal from the centre), as each environment's
  :attr:`~taskexp.envs.EnvSpec.goal_region` derives it (:mod:`taskexp.envs.goals`);
* ``well-informed``: ``x_prior`` = centre, ``σ = R / 2`` (the ball of radius 2σ around the
  centre contains every goal);
* ``shifted``: ``x_prior`` moved from the centre along the bounding box's longest axis (the
  first of equally long ones) to the region's boundary (the centre of that face, on the
  positive side), same σ;
* ``wide``: ``x_prior`` = centre, ``σ = R`` (twice the well-informed σ).

"Two times its standard deviation covers all expected goal positions" has a second reading
(``--bias-sigma half-extent``, spec A5): ``2σ`` = half the extent of the goal region's largest
dimension, a smaller σ where the region is not a ball (v1 shelf: 0.15 instead of 0.20 m). The
default is the covering reading, the only one under which 2σ literally covers every goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from taskexp.envs import goal_region
from taskexp.envs.goals import GoalRegion
from taskexp.errors import ConfigError
from taskexp.methods.base import Option

#: ``--bias-init`` values (thesis §5.3.2: well-informed, shifted, large variance).
BIAS_INITS = ("well-informed", "shifted", "wide")


@dataclass(frozen=True)
class BiasPrior:
    """The initial bias distribution ``N(x_prior, σ² I)`` (thesis §5.2.1: g starts at 0, so μ = x_prior).

    :param name: the ``--bias-init`` value it was derived for.
    :param centre: ``x_prior``, shape ``(m,)``.
    :param sigma: the initial standard deviation σ.
    """

    name: str
    centre: np.ndarray
    sigma: float


def check_bias_init(value) -> str:
    """``value`` if it names a bias initialisation, else a :class:`ConfigError` for ``bias_init``."""
    if value not in BIAS_INITS:
        raise ConfigError("bias_init", f"must be one of {', '.join(BIAS_INITS)}, got {value!r}")
    return value


#: Readings of "2σ covers all expected goal positions" (module docstring); ``covering`` is the default.
BIAS_SIGMAS = ("covering", "half-extent")


def check_bias_sigma(value) -> str | None:
    """The canonical ``bias_sigma``: ``None`` for the default reading (``covering``), else ``half-extent``."""
    if value is not None and value not in BIAS_SIGMAS:
        raise ConfigError("bias_sigma", f"must be one of {', '.join(BIAS_SIGMAS)}, got {value!r}")
    return None if value in (None, BIAS_SIGMAS[0]) else value


#: ``bias_init`` of ``tsb`` (thesis §5.3.2); its value is a variant of TSB's column in the tables.
BIAS_INIT = Option("bias_init", str, BIAS_INITS[0], check_bias_init,
                   f"initial bias distribution ({', '.join(BIAS_INITS)})", str, shown_default=BIAS_INITS[0],
                   variant=True)

#: ``bias_sigma`` of ``tsb`` (spec A5; ``None``: the covering reading, not stored).
BIAS_SIGMA = Option(
    "bias_sigma", str, None, check_bias_sigma,
    "reading of '2σ covers all goals': covering (2σ = the goal region's covering radius) or half-extent "
    "(2σ = half the region's largest extent, spec A5)",
    lambda sigma: "" if sigma is None else f"σ {sigma}", shown_default=BIAS_SIGMAS[0])


def bias_prior(env: str, init: str = "well-informed", sigma_reading: str | None = None) -> BiasPrior:
    """The initial bias distribution of TSB on ``env`` for the initialisation ``init`` and the σ reading
    ``sigma_reading`` (:data:`BIAS_SIGMAS`; ``None``: covering) (module docstring)."""
    region = goal_region(env)
    reading = check_bias_sigma(sigma_reading) or BIAS_SIGMAS[0]
    sigma = region.radius / 2 if reading == "covering" else float(np.max(region.high - region.low)) / 4
    if check_bias_init(init) == "wide":
        return BiasPrior(init, region.centre.copy(), 2 * sigma)
    centre = region.centre.copy()
    if init == "shifted":
        axis = int(np.argmax(np.round(region.high - region.low, 9)))  # the first of equally long axes
        centre[axis] = region.high[axis]
    return BiasPrior(init, centre, sigma)


__all__ = ["BIAS_INIT", "BIAS_INITS", "BIAS_SIGMA", "BIAS_SIGMAS", "BiasPrior", "GoalRegion", "bias_prior",
           "check_bias_init", "check_bias_sigma", "goal_region"]
