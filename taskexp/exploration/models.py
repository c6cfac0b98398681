"""The noise-model registry: one model per kind of action noise, shared by entropy measurement and learning.

Each model is an :class:`~taskexp.exploration.noise.ActionNoise`: a NumPy sampler (``sample``), its per-step
covariance in closed form (``covariance``), the torch distribution learning samples and scores actions with
(``distribution``), and the limits of its options (``limits``, :mod:`taskexp.exploration.limits`).
``tests/test_noise_models.py`` checks, for every model, that the sampler and the distribution agree in law
and that the distribution's log-density is the closed-form Gaussian density of the sampler's covariance.

* ``gaussian``: :class:`~taskexp.exploration.noise.JointSpaceNoise`, ``N(0, σ² I)``; entropy method
  ``joint``, learning methods ``ppo``, ``rrl``, ``tsb`` (SB3's diagonal Gaussian); no options with a limit.
* ``task-space``: :class:`~taskexp.exploration.noise.TaskSpaceNoise`, the Jacobian method of power p plus
  null-space noise (TAAS, §4.5); entropy methods ``jacobian`` and ``taas``, learning method ``taas``
  (:class:`~taskexp.taas.distribution.TaskSpaceGaussian`); options ``power``, ``nsr``.
* ``colored``: :class:`~taskexp.exploration.colored.ColoredActionNoise`, per-step ``N(0, σ² I)`` correlated
  over an episode with spectrum ``1/f^β``; entropy and learning method ``colored``; option ``beta``.

(gSDE's state-dependent noise is Stable-Baselines3's own and has no NumPy sampler here.)
"""

from __future__ import annotations

from typing import Any

from taskexp.errors import TaskexpError
from taskexp.exploration.colored import ColoredActionNoise
from taskexp.exploration.noise import ActionNoise, JointSpaceNoise, TaskSpaceNoise

#: The noise models by name.
NOISE_MODELS: dict[str, type[ActionNoise]] = {
    "gaussian": JointSpaceNoise,
    "task-space": TaskSpaceNoise,
    "colored": ColoredActionNoise,
}

#: The model of each ``taskexp entropy`` method (:data:`taskexp.exploration.measure.SAMPLING_METHODS`).
ENTROPY_METHOD_MODELS: dict[str, str] = {"joint": "gaussian", "jacobian": "task-space", "taas": "task-space",
                                         "colored": "colored"}

#: The model of each learning method whose action noise is one of :data:`NOISE_MODELS`
#: (:data:`taskexp.methods.METHODS`; ``gsde`` has none).
LEARNING_METHOD_MODELS: dict[str, str] = {"ppo": "gaussian", "rrl": "gaussian", "tsb": "gaussian",
                                          "taas": "task-space", "colored": "colored"}


def noise_model(name: str) -> type[ActionNoise]:
    """The model called ``name``; :class:`TaskexpError` (one line) for an unknown name."""
    try:
        return NOISE_MODELS[name]
    except KeyError:
        raise TaskexpError(f"unknown noise model {name!r}; choose one of {', '.join(NOISE_MODELS)}") from None


def check_method_options(method: str, options: dict[str, Any]) -> dict[str, float]:
    """The options of the learning method ``method`` checked against its noise model's limits, the limits
    the entropy measurement checks too (:meth:`ActionNoise.check_options`).

    :param method: the learning method's name (``taas``, ``colored``, ...); a method without a model here
        has no limited options (an empty result).
    :param options: option values by name; options without a limit and ``None`` values are passed over.
    :return: the checked options that have a limit, as floats.
    :raises ConfigError: one line naming the option, for a value outside its limit.
    """
    if method not in LEARNING_METHOD_MODELS:
        return {}
    given = {name: value for name, value in options.items() if value is not None}
    return noise_model(LEARNING_METHOD_MODELS[method]).check_options(given)
