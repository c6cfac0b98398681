"""Task Space Biasing: surrogate, bias policy, per-episode bookkeeping, bias initialisation, chapter-5 figures."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.stats import multivariate_normal
from stable_baselines3.common.callbacks import BaseCallback
from torch import nn

from taskexp.agents.config import RunConfig
from taskexp.envs import get_env_spec
from taskexp.envs.planar_vec import PlanarReachVecEnv
from taskexp.errors import TaskexpError
from taskexp.methods import get_method
from taskexp.methods.bias_init import BIAS_INITS, bias_prior, goal_region
from taskexp.methods.residual import ResidualVecEnv
from taskexp.methods.rrl import base_action
from taskexp.methods.tsb import clipped_surrogate
from taskexp.methods.tsb_sb3 import TSBPPO, TSBPolicy

CLIP = 0.1


# ----------------------------------------------------------------------------- the surrogate
# (ρ^π, ρ^φ, Â, objective, ∂/∂ρ^π, ∂/∂ρ^φ), by hand with ε = 0.1.
HAND_CASES = [
    (1.00, 1.00, 2.0, 2.0, 2.0, 2.0),            # both inside: the unclipped objective ρ^π ρ^φ Â
    (0.95, 1.08, -3.0, -3.078, -3.24, -2.85),    # both inside, negative advantage
    (1.20, 1.00, 1.0, 1.1, 0.0, 1.1),            # ρ^π above its range, Â > 0: the clipped term decides, no ρ^π gradient
    (1.20, 1.00, -1.0, -1.2, -1.0, -1.2),        # same ratios, Â < 0: the unclipped term is smaller
    (0.80, 1.05, 1.0, 0.84, 1.05, 0.8),          # ρ^π below its range, Â > 0: unclipped 0.84 < clipped 0.945
    (0.80, 1.05, -1.0, -0.945, 0.0, -0.9),       # Â < 0: clipped −0.945 decides; ρ^φ inside still learns
    (1.05, 1.30, 2.0, 2.31, 2.2, 0.0),           # ρ^φ above its range: the bias ratio is cut off, the local one is not
    (1.05, 0.70, -2.0, -1.89, -1.8, 0.0),        # ρ^φ below its range with Â < 0: clipped −1.89 < unclipped −1.47
    (1.20, 0.85, 1.0, 0.99, 0.0, 0.0),           # both outside, opposite sides: clipped 1.1·0.9 decides, no gradient
]


@pytest.mark.parametrize("local, bias, advantage, objective, d_local, d_bias", HAND_CASES)
def test_clipped_surrogate_against_hand_computed_values(local, bias, advantage, objective, d_local, d_bias):
    ratio_local = torch.tensor([local], dtype=torch.float64, requires_grad=True)
    ratio_bias = torch.tensor([bias], dtype=torch.float64, requires_grad=True)
    value = clipped_surrogate(ratio_local, ratio_bias, torch.tensor([advantage], dtype=torch.float64), CLIP)
    assert value.shape == (1,)
    assert value.item() == pytest.approx(objective, abs=1e-12)
    value.sum().backward()
    assert ratio_local.grad.item() == pytest.approx(d_local, abs=1e-12)
    assert ratio_bias.grad.item() == pytest.approx(d_bias, abs=1e-12)


finite_ratio = st.floats(0.5, 1.5)


@settings(max_examples=300, deadline=None)
@given(local=finite_ratio, bias=finite_ratio, advantage=st.floats(-3, 3))
def test_gradient_vanishes_exactly_where_that_ratios_clipping_decides(local, bias, advantage):
    assume(abs(advantage) > 1e-3)
    assume(all(abs(abs(r - 1) - CLIP) > 1e-6 for r in (local, bias)))
    clip = lambda r: min(max(r, 1 - CLIP), 1 + CLIP)  # noqa: E731
    unclipped, clipped = local * bias * advantage, clip(local) * clip(bias) * advantage
    assume(abs(unclipped - clipped) > 1e-9 or (clip(local) == local and clip(bias) == bias))
    ratio_local = torch.tensor([local], dtype=torch.float64, requires_grad=True)
    ratio_bias = torch.tensor([bias], dtype=torch.float64, requires_grad=True)
    clipped_surrogate(ratio_local, ratio_bias, torch.tensor([advantage], dtype=torch.float64), CLIP).sum().backward()
    clipped_decides = clipped < unclipped - 1e-9
    for grad, ratio in ((ratio_local.grad.item(), local), (ratio_bias.grad.item(), bias)):
        assert (grad == 0.0) == (clipped_decides and clip(ratio) != ratio), (local, bias, advantage, grad)


def test_with_a_bias_ratio_of_one_the_surrogate_is_ppos(rng):
    ratio = torch.as_tensor(rng.uniform(0.5, 1.5, 100))
    advantages = torch.as_tensor(rng.normal(size=100))
    ppo = torch.min(ratio * advantages, torch.clamp(ratio, 0.8, 1.2) * advantages)
    assert torch.allclose(clipped_surrogate(ratio, torch.ones(100, dtype=torch.float64), advantages, 0.2), ppo)


# ----------------------------------------------------------------------------- the bias policy
def planar_tsb_env(copies: int = 4, seed: int = 5, goal=None) -> ResidualVecEnv:
    venv = PlanarReachVecEnv(copies, seed=seed, fixed_goal=goal)
    return ResidualVecEnv(venv, venv.robot, "sincos", targets=None)


def tsb_model(env: ResidualVecEnv, n_steps: int = 300, **kwargs) -> TSBPPO:
    policy_kwargs = dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=nn.ReLU, std=kwargs.pop("std", 1.0),
                         x_prior=kwargs.pop("x_prior", [0.5, -0.5]), bias_std=kwargs.pop("bias_std", 0.7))
    options = dict(n_steps=n_steps, batch_size=300, n_epochs=2, learning_rate=3e-4, gamma=0.99, gae_lambda=0.98,
                   clip_range=CLIP, ent_coef=0.0, device="cpu", seed=0)
    return TSBPPO(TSBPolicy, env, policy_kwargs=policy_kwargs, **{**options, **kwargs})


def test_bias_policy_starts_at_the_prior_and_trains_with_the_local_policy():
    model = tsb_model(planar_tsb_env())
    policy = model.policy
    contexts = torch.tensor([[1.0, 2.0], [-3.0, 0.5]])
    assert torch.equal(policy.bias_mean(contexts), torch.tensor([[0.5, -0.5], [0.5, -0.5]]))  # g ≡ 0
    assert policy.bias_std == pytest.approx(0.7)
    optimised = {id(p) for group in policy.optimizer.param_groups for p in group["params"]}
    for parameter in (policy.bias_net.weight, policy.bias_net.bias, policy.bias_log_std, policy.log_std):
        assert id(parameter) in optimised


@pytest.mark.parametrize("dim", [2, 3])
def test_bias_log_probability_and_entropy_match_scipy(dim, rng):
    env = planar_tsb_env()
    policy = TSBPolicy(env.observation_space, env.action_space, lambda _: 3e-4, x_prior=rng.normal(size=dim).tolist(),
                       bias_std=0.3)
    with torch.no_grad():
        policy.bias_net.weight.copy_(torch.as_tensor(rng.normal(0, 0.5, (dim, dim))))
        policy.bias_net.bias.copy_(torch.as_tensor(rng.normal(0, 0.2, dim)))
        policy.bias_log_std.fill_(math.log(0.45))
    contexts, x = rng.normal(size=(16, dim)), rng.normal(size=(16, dim))
    with torch.no_grad():
        distribution = policy.bias_distribution(torch.as_tensor(contexts, dtype=torch.float32))
        log_prob = distribution.log_prob(torch.as_tensor(x, dtype=torch.float32)).numpy()
        entropy = distribution.entropy().numpy()
        means = distribution.mean.double().numpy()
    prior = np.asarray(policy.prior_centre)
    np.testing.assert_allclose(means, prior + (contexts - prior) @ policy.bias_net.weight.detach().double().numpy().T
                               + policy.bias_net.bias.detach().double().numpy(), atol=1e-5)
    for i in range(16):
        reference = multivariate_normal(mean=means[i], cov=0.45**2 * np.eye(dim))
        assert log_prob[i] == pytest.approx(reference.logpdf(x[i]), rel=1e-5, abs=1e-5)
        assert entropy[i] == pytest.approx(reference.entropy(), rel=1e-5, abs=1e-5)


def test_bias_samples_have_the_policys_mean_and_spread():
    env = planar_tsb_env()
    policy = TSBPolicy(env.observation_space, env.action_space, lambda _: 3e-4, x_prior=[1.0, -2.0], bias_std=0.5)
    torch.manual_seed(0)
    samples = policy.sample_targets(np.zeros((20_000, 2)))
    # Standard errors: 0.5 / √20000 ≈ 0.0035 for the mean, ≈ 0.0025 for the std; bounds ≈ 5 standard errors.
    np.testing.assert_allclose(samples.mean(0), [1.0, -2.0], atol=0.02)
    np.testing.assert_allclose(samples.std(0), [0.5, 0.5], atol=0.015)
    np.testing.assert_array_equal(policy.sample_targets(np.zeros((3, 2)), deterministic=True), [[1.0, -2.0]] * 3)


# ----------------------------------------------------------------------------- rollouts and the stored episode data
class TargetRecorder(BaseCallback):
    """Each step's bias targets, and whether the shown b is J_0† d(x, q) for them."""

    def _on_training_start(self) -> None:
        self.targets: list[np.ndarray] = []
        self.bias_consistent: list[bool] = []

    def _on_step(self) -> bool:
        env: Any = self.training_env  # the TSB wrapper: targets and robot besides the VecEnv interface
        obs = self.locals["obs_tensor"].numpy()
        q = np.arctan2(obs[:, :4], obs[:, 4:8])
        self.targets.append(env.targets.copy())
        self.bias_consistent.append(np.allclose(obs[:, 8:], base_action(env.robot, q, env.targets), atol=1e-5))
        return True


def test_x_is_drawn_once_per_episode_and_redrawn_at_the_next():
    env = planar_tsb_env(copies=3)
    model = tsb_model(env, n_epochs=1)
    recorder = TargetRecorder()
    model.learn(2 * 300 * 3, callback=recorder)
    targets = np.stack(recorder.targets)  # (600, copies, 2)
    assert targets.shape == (600, 3, 2) and all(recorder.bias_consistent)
    first, second = targets[:300], targets[300:]
    assert (first == first[0]).all() and (second == second[0]).all()  # constant within each episode
    assert not np.isclose(first[0], second[0]).any()  # a fresh sample for every copy's next episode
    assert not np.isclose(first[0][0], first[0][1]).any()  # and one per copy
    history = model.bias_history
    assert [entry["step"] for entry in history] == [0, 900]
    np.testing.assert_array_equal(np.stack([h["sample"] for h in history]), targets[[0, 300]].astype(np.float32))


def test_stored_log_phi_old_is_the_rollout_policys_and_first_ratios_are_one():
    env = planar_tsb_env(copies=4)
    model = tsb_model(env)
    _, callback = model._setup_learn(1200, None)
    callback.on_training_start(locals(), globals())
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, 300)
    buffer, policy = model.rollout_buffer, model.policy
    with torch.no_grad():
        expected = policy.bias_distribution(buffer.contexts).log_prob(buffer.targets)
    assert torch.equal(buffer.bias_log_prob_old, expected)
    np.testing.assert_array_equal(buffer.contexts.numpy(), env.contexts.astype(np.float32))
    seen = set()
    for batch in buffer.get(300):
        with torch.no_grad():
            _, log_prob, _ = policy.evaluate_actions(batch.observations, batch.actions)
            bias_ratio = torch.exp(policy.bias_distribution(buffer.contexts).log_prob(buffer.targets)
                                   - buffer.bias_log_prob_old)[batch.episodes]
        assert torch.allclose(torch.exp(log_prob - batch.old_log_prob), torch.ones(300), atol=1e-5)
        assert torch.equal(bias_ratio, torch.ones(300))
        # Every sample's episode index is its copy: its shown b is J_0† d(x_episode, q).
        obs = batch.observations.numpy()
        q = np.arctan2(obs[:, :4], obs[:, 4:8])
        np.testing.assert_allclose(obs[:, 8:], base_action(env.robot, q, buffer.targets[batch.episodes].numpy()),
                                   atol=1e-5)
        seen.update(batch.episodes.tolist())
    assert seen == {0, 1, 2, 3}


def test_tsb_update_is_the_shared_ppo_loss_with_each_episodes_bias_ratio(monkeypatch):
    """TSB's update optimises :func:`~taskexp.methods.ppo_objective.ppo_loss` (the batched trainer's) with the
    bias ratio of each sample's episode, ε = the model's clip range, and the local policy's entropy."""
    import taskexp.methods.tsb_sb3 as tsb_sb3

    calls, shared = [], tsb_sb3.ppo_loss

    def recording(*args, **kwargs):
        terms = shared(*args, **kwargs)
        calls.append((args, kwargs, terms))
        return terms

    monkeypatch.setattr(tsb_sb3, "ppo_loss", recording)
    env = planar_tsb_env(copies=4)
    model = tsb_model(env)
    model.learn(1200)  # one rollout of 4 × 300 steps, then the update
    minibatches = model.n_epochs * (1200 // model.batch_size)
    assert len(calls) == minibatches
    for args, kwargs, terms in calls:
        assert kwargs["bias_ratio"] is not None and kwargs["bias_ratio"].shape == args[0].shape
        assert args[5] == model.clip_range(1.0) and args[6] == model.vf_coef
        assert terms.loss.ndim == 0 and terms.entropy_loss is not None
    # the first minibatch starts from the rollout's policies: both ratios are one
    first = calls[0][1]["bias_ratio"]
    assert torch.equal(first, torch.ones_like(first))


@pytest.mark.parametrize("n_steps, message", [(150, "ended inside an episode"), (450, "without a bias target")])
def test_rollouts_must_be_one_episode_per_copy(n_steps, message):
    model = tsb_model(planar_tsb_env(copies=2), n_steps=n_steps, batch_size=n_steps)
    with pytest.raises(TaskexpError, match=message):
        model.learn(2 * n_steps)


def test_evaluation_draws_x_from_phi_or_uses_its_mean():
    train_env = planar_tsb_env()
    model = tsb_model(train_env)
    with torch.no_grad():
        model.policy.bias_net.bias.fill_(0.25)
    method = get_method("tsb")
    env = planar_tsb_env(copies=3, seed=11)
    method.prepare_evaluation(env, model, deterministic=True)
    env.reset()
    np.testing.assert_allclose(env.targets, [[0.75, -0.25]] * 3, atol=1e-6)  # μ(c) = x_prior + g(c)
    method.prepare_evaluation(env, model, deterministic=False)
    first = env.reset(), env.targets.copy()
    second = env.reset(), env.targets.copy()
    assert not np.isclose(first[1], second[1]).any() and not np.isclose(first[1], 0.75).any()


def test_tsb_run_through_the_cli_stores_the_bias_row(cli, tmp_db):
    from taskexp.storage import Database

    code, _, err = cli("train", "--method", "tsb", "--bias-init", "shifted", "--seed", "297", "--steps", "6000",
                       "--db", tmp_db)
    assert code == 0, err
    (job,) = Database(tmp_db).jobs(kind="train")
    assert job.config["bias_init"] == "shifted" and job.config["hyperparameters"]["clip_range"] == 0.1
    results = Database(tmp_db).find_done(job.key).results
    assert [result.kind for result in results] == ["eval", "eval", "curve", "train_curve", "bias", "summary", "policy"]
    bias = next(result.data for result in results if result.kind == "bias")
    assert bias["step"] == [0, 3000] and bias["episodes"] == 10 and len(bias["sigma"]) == 2
    assert all(np.asarray(bias[key]).shape == (2, 10, 2) for key in ("mean", "goal", "sample"))
    prior = bias_prior("planar-reach", "shifted")
    assert bias["x_prior"] == prior.centre.tolist() == [4.0, 0.0]
    assert bias["initial_sigma"] == bias["sigma"][0] == prior.sigma == 2.0
    np.testing.assert_allclose(bias["mean"][0], [prior.centre] * 10)  # the untrained bias mean is x_prior
    goal = np.asarray(bias["goal"][0][0])
    np.testing.assert_allclose(bias["goal"], np.broadcast_to(goal, (2, 10, 2)))  # one trial: one goal
    assert np.asarray(bias["final_weight"]).shape == (2, 2) and len(bias["final_offset"]) == 2
    assert bias["final_sigma"] != bias["sigma"][-1]  # the last update changed σ


def test_tsb_runs_are_reproducible():
    from taskexp.trainers.sb3 import train

    config = RunConfig("planar-reach", "tsb", std=1.0, seed=4, steps=3000, eval_episodes=3, curve_episodes=3)
    first, second = train(config), train(config)
    strip = lambda rows: [(kind, data) for kind, data in rows if kind != "summary"]  # noqa: E731
    assert strip(first) == strip(second)


@pytest.mark.slow
def test_short_tsb_run_on_an_easy_planar_task_learns_and_moves_the_bias_to_the_goal():
    """Goal (2, 0) fixed; prior 0.7 m off the goal with σ = 0.5 (samples land near the goal often);
    local std 0.3. Six updates of 10 episodes: the bias mean approaches the goal by ≥ 0.08 m and the
    mean training return of the last three updates beats that of the first three."""

    class Returns(BaseCallback):
        def _on_training_start(self) -> None:
            self.returns: list[float] = []

        def _on_rollout_start(self) -> None:
            self.total = 0.0

        def _on_step(self) -> bool:
            self.total += float(np.sum(self.locals["rewards"]))
            return True

        def _on_rollout_end(self) -> None:
            self.returns.append(self.total / self.training_env.num_envs)

    from stable_baselines3.common.utils import set_random_seed

    set_random_seed(2)
    goal = np.array([2.0, 0.0])
    model = tsb_model(planar_tsb_env(copies=10, seed=2, goal=goal), n_epochs=10, x_prior=[2.0, 0.7], bias_std=0.5,
                      std=0.3, seed=None)
    returns = Returns()
    model.learn(6 * 3000, callback=returns)
    distance = [np.linalg.norm(entry["mean"][0] - goal) for entry in model.bias_history]
    assert distance[0] == pytest.approx(0.7, abs=1e-6)
    assert distance[-1] < distance[0] - 0.08, distance
    assert np.mean(returns.returns[3:]) > np.mean(returns.returns[:3]) + 10, returns.returns


# ----------------------------------------------------------------------------- options and hyperparameters
def test_tsb_options_hyperparameters_and_environments():
    shelf = RunConfig("tiago-shelf", "tsb", std=1.0, seed=0, steps=1000)
    assert shelf.bias_init == "well-informed" and (shelf.nsr, shelf.power) == (None, None)
    assert (shelf.hyperparameters.clip_range, shelf.hyperparameters.ent_coef) == (0.1, 0.004)  # Table A.12
    assert shelf.hyperparameters == replace(get_env_spec("tiago-shelf").hyperparameters, clip_range=0.1)
    planar = RunConfig("planar-reach", "tsb", std=1.0, seed=0, steps=1000, bias_init="wide")
    assert (planar.hyperparameters.clip_range, planar.hyperparameters.ent_coef) == (0.1, 0.0)
    assert get_method("tsb").describe(planar.options) == "TSB, wide"
    with pytest.raises(TaskexpError, match="bias_init must be one of"):
        RunConfig("planar-reach", "tsb", std=1.0, seed=0, steps=1000, bias_init="far")
    with pytest.raises(TaskexpError, match="needs the goal region of env moon"):
        get_method("tsb").check_env(replace(get_env_spec("planar-reach"), name="moon", task="moon",
                                                   goal_region=None))


# ----------------------------------------------------------------------------- bias initialisation
def test_shelf_bias_initialisation_covers_the_goal_region(rng):
    from taskexp.envs.tiago import ShelfGeometry

    shelf = ShelfGeometry()
    region = goal_region("tiago-shelf")
    np.testing.assert_allclose(region.centre, shelf.centre)
    np.testing.assert_allclose(region.centre, [0.64, -0.25, 0.89], atol=1e-12)  # docs/tsb.md
    goals = np.stack([shelf.goal_region().sample(rng) for _ in range(5000)])
    distances = np.linalg.norm(goals - region.centre, axis=1)
    well = bias_prior("tiago-shelf", "well-informed")
    assert distances.max() <= 2 * well.sigma + 1e-12 and distances.max() > 0.95 * 2 * well.sigma  # 2σ covers, tightly
    assert well.sigma == pytest.approx(0.5 * 0.5 * math.sqrt(0.18**2 + 0.46**2 + 0.48**2))  # half the box diagonal / 2
    shifted, wide = bias_prior("tiago-shelf", "shifted"), bias_prior("tiago-shelf", "wide")
    np.testing.assert_allclose(shifted.centre, [0.64, -0.25, 1.13])  # the top of the region (z is its longest axis)
    assert shifted.sigma == well.sigma and wide.sigma == 2 * well.sigma
    np.testing.assert_array_equal(wide.centre, well.centre)


@pytest.mark.parametrize("env, centre, sigma, shifted", [
    ("tiago-reach", [0.6, -0.25, 0.85], 0.1, [0.8, -0.25, 0.85]),
    ("planar-reach", [0.0, 0.0], 2.0, [4.0, 0.0]),
])
def test_reach_bias_initialisations(env, centre, sigma, shifted):
    priors = {init: bias_prior(env, init) for init in BIAS_INITS}
    np.testing.assert_allclose(priors["well-informed"].centre, centre)
    assert priors["well-informed"].sigma == pytest.approx(sigma) and priors["wide"].sigma == pytest.approx(2 * sigma)
    np.testing.assert_allclose(priors["shifted"].centre, shifted)


# ----------------------------------------------------------------------------- figures
def bias_row(updates: int = 6, episodes: int = 5, dim: int = 3, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    goal = rng.uniform(0.4, 0.8, (updates, episodes, dim))
    mean = goal + np.linspace(0.3, 0.05, updates)[:, None, None] * np.eye(dim)[0]  # an x offset that shrinks
    return {"step": [3000 * i for i in range(updates)], "sigma": np.linspace(0.2, 0.1, updates).tolist(),
            "mean": mean.tolist(), "goal": goal.tolist(), "sample": mean.tolist(), "episodes": episodes,
            "x_prior": [0.6] * dim, "initial_sigma": 0.2, "final_weight": np.eye(dim).tolist(),
            "final_offset": [0.05] + [0.0] * (dim - 1), "final_sigma": 0.1}


@pytest.mark.parametrize("dim", [2, 3])
def test_bias_figures_are_drawn(dim, tmp_path):
    from taskexp.reporting.ch5_figures import final_bias_mean, plot_bias

    bias = bias_row(dim=dim)
    plot_bias(bias, tmp_path / "fig5_5_6.png")
    plot_bias(bias, tmp_path / "fig5_5.png", panels=["positions"])
    assert all((tmp_path / name).stat().st_size > 10_000 for name in ("fig5_5_6.png", "fig5_5.png"))
    contexts = np.full((2, dim), 0.7)
    np.testing.assert_allclose(final_bias_mean(bias, contexts), contexts + np.eye(dim)[0] * 0.05)
    with pytest.raises(TaskexpError, match="no updates"):
        plot_bias({**bias, "step": []}, tmp_path / "empty.png")
    with pytest.raises(TaskexpError, match="bias panels are positions, tracking, got map"):
        plot_bias(bias, tmp_path / "map.png", panels=["map"])


def test_bias_initialisation_figure_in_the_scene(tmp_path):
    from taskexp.envs.tiago import TiagoShelfEnv
    from taskexp.reporting.ch5_figures import plot_bias_initialisation, project_points

    env = TiagoShelfEnv()
    try:
        goal = [0.64, -0.25, 0.75]
        env.reset(seed=0, options={"goal": goal})
        with_goal, without = env.render_image(320, 240), env.render_image(320, 240, show_goal=False)
        rows, columns = np.nonzero(np.abs(with_goal.astype(int) - without.astype(int)).sum(-1) > 30)
        # The projected goal lies where the renderer drew the goal marker (its visible pixels' centroid).
        np.testing.assert_allclose(project_points(np.array([goal]), env.camera, 320, 240)[0],
                                   [columns.mean(), rows.mean()], atol=3.0)
        np.testing.assert_allclose(project_points(np.array([env.camera[1]]), env.camera, 320, 240)[0], [160, 120],
                                   atol=1e-4)
        priors = [bias_prior("tiago-shelf", init) for init in BIAS_INITS]
        plot_bias_initialisation(priors, goal_region("tiago-shelf"), without, env.camera, tmp_path / "fig5_7.png")
        plot_bias_initialisation(priors[:1], goal_region("tiago-reach"), without, env.camera, tmp_path / "ball.png")
        with pytest.raises(TaskexpError, match="3-D scenes only"):
            plot_bias_initialisation([bias_prior("planar-reach")], goal_region("planar-reach"), without, env.camera,
                                     tmp_path / "planar.png")
    finally:
        env.close()
    assert all((tmp_path / name).stat().st_size > 10_000 for name in ("fig5_7.png", "ball.png"))
