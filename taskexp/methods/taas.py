"""``taas``: PPO with Task-Space-Aware Action Sampling and Null Space Reduction (thesis §4.5).

Options: ``nsr`` (Null Space Reduction in percent, §4.6.2; σ₀ = (1 − NSR)·σ_old and σ_v
from eq. 4.5) and ``power`` (the Jacobian power p; the thesis' runs use p = 0).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from taskexp.errors import ConfigError
from taskexp.methods.base import Method

#: Largest |p| accepted: S^p of singular values floored at 1e-6 stays finite in float64 far beyond,
#: but powers outside [−10, 10] have no use (the thesis studies −2..2) and only lose precision.
MAX_ABS_POWER = 10.0


class TAASMethod(Method):
    """TAAS: task-space noise through the Jacobian method of power p plus reduced null-space noise."""

    name = "taas"
    help = "Task-Space-Aware Action Sampling with Null Space Reduction (--nsr, --power)"
    defaults: ClassVar[dict[str, Any]] = {"nsr": 0.0, "power": 0.0}
    trainers = ("sb3", "batched")
    batched_head = "task-space"

    def check_options(self, options: dict[str, Any]) -> None:
        nsr, power = options["nsr"], options["power"]
        if not _is_number(nsr) or not 0 <= nsr <= 100:
            raise ConfigError("nsr", f"must be a percentage in [0, 100], got {nsr!r}")
        if not _is_number(power) or abs(power) > MAX_ABS_POWER:
            raise ConfigError("power", f"must be a finite number in [-{MAX_ABS_POWER:g}, {MAX_ABS_POWER:g}], "
                                       f"got {power!r}")
        options["nsr"], options["power"] = float(nsr), float(power)

    def policy(self, config, robot) -> tuple[type, dict[str, Any]]:
        from taskexp.envs import get_env_spec
        from taskexp.taas.policy import TAASPolicy

        return TAASPolicy, dict(self.network(config), robot=robot, observation=get_env_spec(config.env).observation,
                                std=config.std, nsr=config.nsr, power=config.power)

    def describe(self, options: dict[str, Any]) -> str:
        power = "" if not options.get("power") else f", p = {options['power']:g}"
        return f"TAAS, NSR {options['nsr']:g} %{power}"


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
