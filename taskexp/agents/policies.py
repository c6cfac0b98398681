"""Trained policies as artifacts: the two formats a run's final policy is serialised in, and reading them.

Two formats (the ``format`` of a run's ``policy`` row, :mod:`taskexp.storage.artifacts`):

* ``sb3-zip`` (SB3 trainer): ``model.save`` of the Stable-Baselines3 algorithm, a zip (policy and
  optimizer state, hyperparameters). Loaded with ``model.set_parameters``, which reads only the
  tensors (``torch.load(weights_only=True)``), into the model the SB3 trainer builds for the run.
* ``batched-state-dict`` (batched trainer): the agent's slice of the stacked parameters under the
  names of its SB3 policy's ``state_dict()`` (:meth:`BatchedPolicy.sb3_state_dict`: the ``i``-th
  ``(S, in, out)`` weight is the transposed ``(out, in)`` ``nn.Linear`` weight of
  ``mlp_extractor.policy_net.{2k}`` / ``action_net`` / ``mlp_extractor.value_net.{2k}`` / ``value_net``;
  biases ``(S, 1, out)`` → ``(out,)``; ``log_std`` (PPO) or ``task_log_std`` and ``null_log_std`` (TAAS)),
  saved with ``torch.save``. It loads with ``strict=True`` into the SB3 policy of the same method
  (:class:`~taskexp.taas.policy.UniformInitPolicy`, :class:`~taskexp.taas.policy.TAASPolicy`), which
  then gives the batched agent's actions, values and log-probabilities (tested).

The trainers write these (:func:`sb3_artifact`, :func:`batched_artifact`); loading a stored policy back into
the model its trainer builds and evaluating it again needs the trainers, so that lives above them, in
:mod:`taskexp.trainers.policies` (:func:`~taskexp.trainers.policies.evaluate_stored`,
:func:`~taskexp.trainers.policies.load_policy`).
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

from taskexp.errors import TaskexpError
from taskexp.storage.artifacts import artifact_row

if TYPE_CHECKING:  # pragma: no cover
    import torch

    from taskexp.agents.config import RunConfig

SB3_ZIP = "sb3-zip"
BATCHED_STATE_DICT = "batched-state-dict"
FORMATS = (SB3_ZIP, BATCHED_STATE_DICT)


def sb3_artifact(model, config: RunConfig) -> dict:
    """The in-flight ``policy`` row of an SB3 run: ``model.save`` to bytes."""
    import stable_baselines3

    buffer = io.BytesIO()
    model.save(buffer)
    parameters = sum(tensor.numel() for tensor in model.policy.state_dict().values())
    return artifact_row(buffer.getvalue(), SB3_ZIP, trainer="sb3", method=config.method, parameters=parameters,
                        stable_baselines3=stable_baselines3.__version__)


def batched_artifact(state: dict[str, torch.Tensor], config: RunConfig) -> dict:
    """The in-flight ``policy`` row of a batched run: its SB3-named state dict, ``torch.save``'d."""
    import torch

    buffer = io.BytesIO()
    torch.save(state, buffer)
    return artifact_row(buffer.getvalue(), BATCHED_STATE_DICT, trainer="batched", method=config.method,
                        parameters=sum(tensor.numel() for tensor in state.values()), torch=torch.__version__)


def read_state_dict(blob: bytes) -> dict[str, torch.Tensor]:
    """A ``batched-state-dict`` artifact's tensors (``torch.load(weights_only=True)``: no code is run)."""
    import torch

    try:
        state = torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise TaskexpError(f"cannot read the policy's state dict: {exc}") from None
    if not isinstance(state, dict):
        raise TaskexpError("the policy artifact holds no state dict")
    return state
