"""Every candidate definition of the thesis' "root mean squared action norm", from one pass (docs/action_norm.md).

A stored policy is evaluated as its trainer's final evaluation does (:func:`taskexp.trainers.policies.evaluate_stored`:
the same copies, episodes and random streams), stochastic and then deterministic, while an
:class:`ActionTrace` records, at every step of every episode, the actions before clipping, the actions
sent to the environment and the policy's mean action. :func:`candidates` turns the traces into every
candidate (:data:`CANDIDATES`): four *streams* (:data:`STREAMS`) times four *statistics*
(:data:`STATISTICS`). ``stochastic_clipped_rms`` is the definition stored as ``rms_action_norm``.

Statistics of a stream ``u[e, t]`` (E episodes of T steps):

* ``rms``: ``√(Σ_e Σ_t ‖u‖² / (E·T))``, the squares summed over the steps of each episode first (as the batched
  trainer does, so that it reproduces the stored ``rms_action_norm`` bit for bit);
* ``mean``: ``Σ_e Σ_t ‖u‖ / (E·T)``;
* ``episode_rms``: ``(1/E) Σ_e √(Σ_t ‖u‖² / T)``;
* ``ms``: ``Σ_e Σ_t ‖u‖² / (E·T)`` (the thesis' "effort" E‖u‖², L545, not rooted).

Residual methods (RRL, TSB) send ``u = a + b``; only the sent action is known there, so their unclipped and
mean-action streams are ``None``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from taskexp.errors import TaskexpError

if TYPE_CHECKING:  # pragma: no cover
    from taskexp.agents.evaluation import Evaluation

STREAMS = ("stochastic_clipped", "stochastic_unclipped", "deterministic_clipped", "deterministic_unclipped",
           "stochastic_mean_action")
"""Action streams: sampled actions as sent / before clipping; the mean action on the deterministic trajectory
as sent / before clipping; the mean action on the states of the stochastic trajectory."""
STATISTICS = ("rms", "mean", "episode_rms", "ms")
CANDIDATES = tuple(f"{stream}_{statistic}" for stream in STREAMS for statistic in STATISTICS)
"""Every candidate field of an ``action_norms`` row."""
STORED_CANDIDATE = "stochastic_clipped_rms"
"""The candidate stored as ``rms_action_norm`` by the trainers (:mod:`taskexp.agents.evaluation`)."""
#: Largest relative difference allowed between a trace's ``rms`` and the evaluation's own ``rms_action_norm``
#: (the same actions summed in another order: SB3's evaluation takes one mean over all steps).
TRACE_TOLERANCE = 1e-9


def zero_mean_gaussian_rms(n: int, sigma: float) -> float:
    """``√E‖u‖²`` of ``u ~ N(0, σ² I_n)``: ``√n σ``.

    :param n: dimensions; :param sigma: per-axis standard deviation.
    """
    return math.sqrt(n) * sigma


def zero_mean_gaussian_mean_norm(n: int, sigma: float) -> float:
    """``E‖u‖`` of ``u ~ N(0, σ² I_n)``: ``σ √2 Γ((n+1)/2) / Γ(n/2)`` (the chi distribution's mean).

    :param n: dimensions; :param sigma: per-axis standard deviation.
    """
    return sigma * math.sqrt(2.0) * math.exp(math.lgamma((n + 1) / 2) - math.lgamma(n / 2))


def statistics(actions: np.ndarray) -> dict[str, float]:
    """The four statistics (:data:`STATISTICS`, module docstring) of actions ``(E, T, n)``.

    :param actions: one stream, episode by episode and step by step.
    """
    actions = np.asarray(actions)
    if actions.ndim != 3 or actions.shape[0] == 0 or actions.shape[1] == 0:
        raise ValueError(f"actions must be (episodes, steps, n) with at least one step, got shape {actions.shape}")
    episodes, steps = actions.shape[:2]
    squared = np.zeros(episodes)
    for t in range(steps):  # step by step, as the batched trainer accumulates (bit-identical rms)
        squared += np.sum(actions[:, t].astype(float) ** 2, axis=-1)
    norms = np.sqrt(np.sum(actions.astype(float) ** 2, axis=-1))
    ms = float(squared.mean() / steps)
    return {"rms": math.sqrt(ms), "mean": float(norms.mean()), "episode_rms": float(np.sqrt(squared / steps).mean()),
            "ms": ms}


@dataclass
class ActionTrace:
    """The actions of one evaluation, recorded step by step (each call: one step of every copy).

    :param copies: evaluation copies stepped together; episode ``r·copies + c`` is copy ``c`` of round ``r``.
    :param horizon: steps per episode.
    """

    copies: int
    horizon: int
    unclipped: list[np.ndarray] = field(default_factory=list)
    sent: list[np.ndarray] = field(default_factory=list)
    means: list[np.ndarray] = field(default_factory=list)

    def _episodes(self, steps: list[np.ndarray], name: str) -> np.ndarray | None:
        if not steps:
            return None
        if len(steps) % self.horizon:
            raise TaskexpError(f"the evaluation recorded {len(steps)} steps of {name} actions, not whole episodes "
                               f"of {self.horizon}")
        stacked = np.stack([np.asarray(step, dtype=np.float64).reshape(self.copies, -1) for step in steps])
        rounds = len(steps) // self.horizon
        return stacked.reshape(rounds, self.horizon, self.copies, -1).transpose(0, 2, 1, 3).reshape(
            rounds * self.copies, self.horizon, -1)

    def streams(self) -> dict[str, np.ndarray | None]:
        """``(episodes, T, n)`` arrays of the unclipped, sent and mean actions (``None``: not recorded)."""
        return {"unclipped": self._episodes(self.unclipped, "unclipped"), "sent": self._episodes(self.sent, "sent"),
                "means": self._episodes(self.means, "mean")}


@dataclass(frozen=True)
class ActionNorms:
    """Every candidate of one stored policy, and the evaluations they came from.

    :param values: candidate name → value (``None`` where the stream is unknown: residual methods).
    :param evaluations: the stochastic and deterministic :class:`Evaluation` as the trainer's code computed them.
    :param noise_rms: ``√mean ‖u − μ‖²`` of the stochastic evaluation (the sampled noise alone; ``None``: unknown).
    :param learned_stds: the policy's standard deviations after training (``exp`` of its ``*log_std`` tensors).
    """

    values: dict[str, float | None]
    evaluations: dict[str, Evaluation]
    noise_rms: float | None
    learned_stds: dict[str, list[float]]

    def row(self) -> dict:
        """The ``action_norms`` result row."""
        return {**self.values, "noise_rms": self.noise_rms, "learned_stds": self.learned_stds,
                "episodes": self.evaluations["stochastic"].episodes,
                **{f"{mode}_{key}": getattr(result, key) for mode, result in self.evaluations.items()
                   for key in ("rms_action_norm", "performance", "success")}}


def candidates(stochastic: ActionTrace, deterministic: ActionTrace) -> tuple[dict[str, float | None], float | None]:
    """Every candidate (:data:`CANDIDATES`) from the traces of a stochastic and a deterministic evaluation, and the
    noise RMS of the stochastic one."""
    s, d = stochastic.streams(), deterministic.streams()
    if s["sent"] is None or d["sent"] is None:
        raise TaskexpError("an evaluation recorded no actions")
    streams = {"stochastic_clipped": s["sent"], "stochastic_unclipped": s["unclipped"],
               "deterministic_clipped": d["sent"], "deterministic_unclipped": d["unclipped"],
               "stochastic_mean_action": s["means"]}
    values: dict[str, float | None] = {}
    for stream, actions in streams.items():
        found = statistics(actions) if actions is not None else {}
        values.update({f"{stream}_{statistic}": found.get(statistic) for statistic in STATISTICS})
    noise = None
    if s["unclipped"] is not None and s["means"] is not None:
        noise = statistics(s["unclipped"] - s["means"])["rms"]
    return values, noise


def check_trace(values: dict[str, float | None], evaluation: Evaluation) -> None:
    """The trace's ``stochastic_clipped_rms`` must be the evaluation's own ``rms_action_norm`` (a one-line
    :class:`TaskexpError` otherwise: the recording missed or added steps)."""
    ours, theirs = values[STORED_CANDIDATE], evaluation.rms_action_norm
    if ours is None or not math.isclose(ours, theirs, rel_tol=TRACE_TOLERANCE, abs_tol=1e-12):
        raise TaskexpError(f"the recorded actions give an RMS norm of {ours}, the evaluation {theirs}")


def learned_stds(state: dict[str, Any]) -> dict[str, list[float]]:
    """``exp`` of every ``*log_std`` tensor of a policy state dict, flattened, named ``*std`` (PPO: ``std``;
    TAAS: ``task_std``, ``null_std``).

    :param state: the policy's state dict (tensors).
    """
    stds = {}
    for name, tensor in state.items():
        if name.endswith("log_std"):
            values = np.exp(np.asarray(tensor.detach().cpu().numpy(), dtype=float)).ravel()
            stds[name.replace("log_std", "std")] = [float(v) for v in values]
    return stds
