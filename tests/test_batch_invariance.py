"""Batch invariance of the batched trainer (issue 19, docs/batched.md § Batch invariance).

A seed trained alone, first or last in a group has the same numbers bit for bit:
its parameters, Adam's moments, its rollouts' rewards and its ``train/*`` statistics after every
update, and the rows of a whole run. The kernels that used not to be (a width-1 or width-7 batched
product, the gradient-norm sum, fused Adam, the reductions and the convergence test of the Jacobi
eSVD) are also checked on their own.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest
import torch

from taskexp.agents.config import RunConfig
from taskexp.envs import get_env_spec
from taskexp.kinematics.batch_last import ChainJacobian, jacobi_esvd, sum_rows
from taskexp.robots.urdf import tiago
from taskexp.trainers.batched import BatchedPPO, clip_grad_norms_, make_optimizer, train_group
from taskexp.trainers.batched.layers import stacked_linear

#: Updates per comparison (the issue: curves agreed for 5 updates, then parted).
UPDATES = 10


def bits(tensor: torch.Tensor) -> torch.Tensor:
    """A float tensor's bit patterns (``torch.equal`` would let ``-0.0 == 0.0`` and never ``nan == nan``)."""
    integer = {torch.float32: torch.int32, torch.float64: torch.int64}[tensor.dtype]
    return tensor.detach().contiguous().view(integer)


def assert_same_bits(ours: torch.Tensor, theirs: torch.Tensor, what: str) -> None:
    assert ours.shape == theirs.shape and torch.equal(bits(ours), bits(theirs)), what


def small_config(env: str, method: str, seed: int, std: float, nsr: float, steps: int = 10**6) -> RunConfig:
    """A run with small updates: 2 copies, 2 epochs of minibatches of 100 (planar 6, TIAGo 10 per epoch)."""
    hp = replace(get_env_spec(env).hyperparameters, episodes_per_update=2, n_epochs=2, batch_size=100)
    options: dict[str, Any] = {"nsr": nsr} if method == "taas" else {}
    return RunConfig(env, method, std=std, seed=seed, steps=steps, trainer="batched", hyperparameters=hp,
                     curve_every=3, curve_episodes=2, eval_episodes=3, **options)


def train_agents(configs: list[RunConfig], places: list[int], updates: int) -> list[dict[str, Any]]:
    """Train ``configs`` as one group for ``updates`` updates; what each agent of ``places`` has after each."""
    group = BatchedPPO(configs)
    traces: list[dict[str, Any]] = [{"rewards": [], "statistics": [], "parameters": [],
                                     "initial": group.policy.sb3_state_dict(place)} for place in places]
    for _ in range(updates):
        rollout = group.collect_rollout()
        statistics = group.train(rollout, statistics=True)
        assert statistics is not None
        for place, trace in zip(places, traces, strict=True):
            trace["rewards"].append(torch.from_numpy(rollout.env_rewards[:, place].copy()))
            trace["statistics"].append({name: float(value).hex() for name, value in statistics[place].items()})
            trace["parameters"].append(group.policy.sb3_state_dict(place))
    for place, trace in zip(places, traces, strict=True):
        trace["adam"] = [group.optimizer.state[parameter][name][place].clone()
                         for parameter in group.policy.parameters() for name in ("exp_avg", "exp_avg_sq")]
    group.close()
    return traces


def assert_same_training(ours: dict[str, Any], theirs: dict[str, Any]) -> None:
    for update in range(len(ours["rewards"])):
        assert_same_bits(ours["rewards"][update], theirs["rewards"][update], f"rewards of update {update}")
        assert ours["statistics"][update] == theirs["statistics"][update], f"train/* of update {update}"
        for name, tensor in ours["parameters"][update].items():
            assert_same_bits(tensor, theirs["parameters"][update][name], f"{name} after update {update}")
    for index, (a, b) in enumerate(zip(ours["adam"], theirs["adam"], strict=True)):
        assert_same_bits(a, b, f"Adam moment {index}")


CASES = [("planar-reach", "ppo", UPDATES), ("planar-reach", "taas", UPDATES),
         pytest.param("tiago-reach-v1", "ppo", UPDATES, marks=pytest.mark.slow),
         pytest.param("tiago-reach-v1", "taas", UPDATES, marks=pytest.mark.slow)]


@pytest.mark.parametrize(("env", "method", "updates"), CASES)
def test_a_seed_trains_bit_for_bit_alone_and_first_or_last_in_a_group(env, method, updates):
    def config(seed: int, std: float, nsr: float) -> RunConfig:
        return small_config(env, method, seed, std, nsr)

    target = config(0, 1.0, 50.0)
    (alone,) = train_agents([target], [0], updates)
    # the same run twice in one group of four: first and last, other agents between
    first, neighbour, last = train_agents([target, config(1, 0.5, 20.0), config(2, 0.7, 90.0), target], [0, 1, 3],
                                          updates)
    assert_same_training(alone, first)
    assert_same_training(alone, last)
    # the agent learnt, and its neighbours learnt something else
    weights = "action_net.weight"
    assert not torch.equal(alone["parameters"][-1][weights], alone["initial"][weights])
    assert not torch.equal(neighbour["parameters"][-1][weights], alone["parameters"][-1][weights])


def test_a_runs_rows_are_the_same_alone_and_in_a_group():
    def config(seed: int, std: float) -> RunConfig:
        return small_config("planar-reach", "ppo", seed, std, 50.0, steps=4 * 600)

    def rows(configs: list[RunConfig], place: int) -> list:
        return [(kind, data) for kind, data in train_group(configs)[place] if kind != "summary"]

    target = config(0, 1.0)
    alone = rows([target], 0)
    assert dict(alone)["curve"]["step"] == [0, 1_800]
    assert rows([config(1, 0.3), target, config(2, 0.5)], 1) == alone


# ---- the kernels on their own ----------------------------------------------------------------------


def assert_rows_invariant(function, *tensors: torch.Tensor) -> None:
    """``function`` of every agent alone and of every slice of agents equals its rows of the whole batch."""
    whole = function(*tensors)
    agents = tensors[0].shape[0]
    for start, count in [(s, 1) for s in range(agents)] + [(0, 2), (1, 2), (1, 3), (agents - 3, 3)]:
        part = function(*(t[start:start + count] for t in tensors))
        for a, b in zip(part, whole, strict=True):
            assert_same_bits(a, b[start:start + count], f"agents {start}…{start + count - 1}")


@pytest.mark.parametrize(("batch", "inputs", "width"), [(10, 64, 1), (300, 64, 1), (10, 64, 7), (500, 64, 7),
                                                        (10, 23, 64), (300, 64, 4), (100, 64, 3)])
def test_a_stacked_layer_and_its_gradients_do_not_depend_on_the_batch(batch, inputs, width):
    generator = torch.Generator().manual_seed(width)
    agents = 8
    x, weight, bias = (torch.randn(agents, *shape, generator=generator)
                       for shape in ((batch, inputs), (inputs, width), (1, width)))
    upstream = torch.randn(agents, batch, width, generator=generator)

    def forward_and_backward(x, weight, bias, upstream):
        x, weight, bias = (t.clone().requires_grad_() for t in (x, weight, bias))
        y = stacked_linear(bias, x, weight)
        (y * upstream).sum().backward()
        assert x.grad is not None and weight.grad is not None and bias.grad is not None
        return y.detach(), x.grad, weight.grad, bias.grad

    assert_rows_invariant(forward_and_backward, x, weight, bias, upstream)
    y = forward_and_backward(x, weight, bias, upstream)[0]
    assert torch.allclose(y, torch.baddbmm(bias, x, weight), atol=1e-5)


def test_gradient_clipping_and_adam_do_not_depend_on_the_batch():
    shapes = [(10, 64), (1, 64), (64, 4), (1, 4), (64, 1), (1, 1), (1, 3)]
    generator = torch.Generator().manual_seed(0)
    agents, steps = 9, 4
    initial = [torch.randn(agents, *shape, generator=generator) for shape in shapes]
    gradients = [torch.randn(agents, *shape, generator=generator) * 0.3 for _ in range(steps) for shape in shapes]

    def train(*tensors: torch.Tensor) -> list[torch.Tensor]:
        parameters = [t.clone().requires_grad_() for t in tensors[:len(shapes)]]
        optimizer = make_optimizer(parameters, 3e-4)
        norms = []
        for step in range(steps):
            for parameter, gradient in zip(parameters, tensors[len(shapes) * (step + 1):][:len(shapes)], strict=True):
                assert parameter.grad is not None
                parameter.grad.copy_(gradient)
            norms.append(clip_grad_norms_(parameters, 0.5))
            optimizer.step()
        return [p.detach() for p in parameters] + [torch.stack(norms, 1)]

    trained = train(*initial, *gradients)
    assert (trained[-1] > 0.5).any() and not torch.equal(trained[0], initial[0])  # clipped, and moved
    assert_rows_invariant(train, *initial, *gradients)


def test_the_jacobi_esvd_of_a_matrix_does_not_depend_on_the_batch():
    robot = tiago()
    q = torch.from_numpy(robot.sample_configurations(np.random.default_rng(3), 6 * 50, 1.0).reshape(6, 50, 7))
    q[0, 0] = 0.0  # a singular arm
    jacobians = ChainJacobian(robot.chain)(q)

    def decompose(jacobian: torch.Tensor):
        return jacobi_esvd(jacobian, dtype=torch.float32)

    assert_rows_invariant(lambda q: (ChainJacobian(robot.chain)(q),), q)
    assert_rows_invariant(decompose, jacobians)


def test_sum_rows_is_a_sum_in_a_fixed_order():
    x = torch.randn(7, 3, 13, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    assert torch.allclose(sum_rows(x), x.sum(0)) and torch.allclose(sum_rows(x, 1, keepdim=True), x.sum(1, True))
    assert_same_bits(sum_rows(x), ((((((x[0] + x[1]) + x[2]) + x[3]) + x[4]) + x[5]) + x[6]), "left to right")
