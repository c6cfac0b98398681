"""``taas``: PPO with Task-Space-Aware Action Sampling and Null Space Reduction (thesis §4.5).

Options: ``nsr`` (Null Space Reduction in percent, §4.6.2; σ₀ = (1 − NSR)·σ_old and σ_v
from eq. 4.5) and ``power`` (the Jacobian power p; the thesis' runs use p = 0).
"""

from __future__ import annotations

from typing import Any

from taskexp.exploration.limits import NSR as NSR_LIMIT
from taskexp.exploration.limits import POWER as POWER_LIMIT
from taskexp.methods.base import Method, Option

#: The thesis' NSR grid (Tables A.1–A.6): what ``sweep`` runs unless ``--nsr`` says otherwise.
THESIS_NSRS = "0,50,90,99.9,100"


NSR = Option("nsr", float, 0.0, NSR_LIMIT.check, "Null Space Reduction in percent", lambda nsr: f"NSR {nsr:g} %",
             shown_default="0", sweep_default=THESIS_NSRS, axis=True)
POWER = Option("power", float, 0.0, POWER_LIMIT.check, "Jacobian power p", lambda p: f"p = {p:g}" if p else "",
               shown_default="0, as in the thesis")


class TAASMethod(Method):
    """TAAS: task-space noise through the Jacobian method of power p plus reduced null-space noise."""

    name = "taas"
    label = "TAAS"
    help = "Task-Space-Aware Action Sampling with Null Space Reduction (--nsr, --power)"
    declared_options = (NSR, POWER)
    batched_head = "task-space"

    def policy(self, config, robot) -> tuple[type, dict[str, Any]]:
        from taskexp.envs import get_env_spec
        from taskexp.taas.policy import TAASPolicy

        return TAASPolicy, dict(self.network(config), robot=robot, observation=get_env_spec(config.env).observation,
                                std=config.std, nsr=config.nsr, power=config.power)

