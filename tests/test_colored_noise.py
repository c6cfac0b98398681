"""The correlated-noise baselines (issue 18): colored noise (``--method colored --beta B``) and gSDE
(``--method gsde``).

docs/baselines.md. The generator (spectrum, variance, independence), the per-copy reset at episode starts,
the PPO log-probability of the executed action, CLI runs that store rows, and the job keys.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from taskexp.agents.config import RunConfig
from taskexp.exploration.colored import ColoredNoise, check_beta, colored_sequences
from taskexp.storage.provenance import config_key
from taskexp.reporting.methods import Cell
from taskexp.reporting.runs import cell_order


# ----------------------------------------------------------------------------- the generator
def _spectrum_slope(beta: float) -> float:
    """Slope of log power against log frequency, fitted on the mean periodogram of 400 sequences of 256 steps."""
    sequences = colored_sequences(beta, (400, 256), np.random.default_rng(7))
    power = np.mean(np.abs(np.fft.rfft(sequences, axis=-1)) ** 2, axis=0)
    frequencies = np.fft.rfftfreq(256)
    keep = frequencies > 0
    return float(np.polyfit(np.log(frequencies[keep]), np.log(power[keep]), 1)[0])


@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0])
def test_spectrum_slope_is_minus_beta(beta):
    assert _spectrum_slope(beta) == pytest.approx(-beta, abs=0.1)


@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0])
def test_every_step_has_unit_marginal_variance(beta):
    sequences = colored_sequences(beta, (4000, 300), np.random.default_rng(3))
    per_step = sequences.var(axis=0)  # over sequences, at every step t
    assert per_step.mean() == pytest.approx(1.0, abs=0.05)
    assert np.all(np.abs(per_step - 1.0) < 0.2)
    assert abs(sequences.mean()) < 0.05


def test_higher_beta_correlates_neighbouring_steps_more():
    rng = np.random.default_rng(5)
    lag1 = [np.mean([np.corrcoef(s[:-1], s[1:])[0, 1] for s in colored_sequences(b, (200, 300), rng)])
            for b in (0.0, 1.0, 2.0)]
    assert abs(lag1[0]) < 0.05 and lag1[0] < lag1[1] < lag1[2] and lag1[2] > 0.9


def test_copies_and_joints_are_independent():
    """The same step of different copies (and joints) is uncorrelated over many episodes, and not identical."""
    noise = ColoredNoise(1.0, copies=3, dim=2, length=50, rng=np.random.default_rng(11))
    draws = []
    for _ in range(2000):
        noise.reset()
        draws.append(noise.step().ravel())  # (copies · dim,) at t = 0
    correlation = np.corrcoef(np.array(draws).T)
    off_diagonal = correlation[~np.eye(6, dtype=bool)]
    assert np.max(np.abs(off_diagonal)) < 0.1


def test_beta_is_checked():
    assert check_beta(1) == 1.0
    for bad in (-0.5, 2.5, float("nan"), True, "1"):
        with pytest.raises(Exception, match="beta must be a number in"):
            check_beta(bad)


# ------------------------------------------------------------------ resets at episode starts
class _Countdown(gym.Env):
    """A one-joint env whose episodes end after ``length`` steps (a different length per copy)."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,))
    action_space = gym.spaces.Box(-1.0, 1.0, (1,))

    def __init__(self, length: int):
        self.length, self.t = length, 0

    def reset(self, *, seed=None, options=None):
        self.t = 0
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        return np.zeros(1, dtype=np.float32), 0.0, self.t >= self.length, False, {}


def test_a_copy_gets_a_new_sequence_when_its_episode_starts():
    from stable_baselines3.common.vec_env import DummyVecEnv

    from taskexp.methods.colored_sb3 import ColoredNoiseVecEnv

    env = ColoredNoiseVecEnv(DummyVecEnv([lambda: _Countdown(3), lambda: _Countdown(5)]), beta=2.0, length=8,
                             rng=np.random.default_rng(0))
    noise = env.colored_noise
    env.reset()
    first = noise.sequences.copy()
    steps = []
    for _ in range(4):
        steps.append(noise.step())
        env.step(np.zeros((2, 1)))
    # copy 0 ended after 3 steps: its 4th step is step 0 of a new sequence; copy 1 went on with its first
    assert [s[0, 0] for s in steps[:3]] == list(first[0, 0, :3])
    assert [s[1, 0] for s in steps] == list(first[1, 0, :4])
    assert steps[3][0, 0] != first[0, 0, 3] and steps[3][0, 0] == noise.sequences[0, 0, 0]
    assert list(noise.t) == [1, 4]
    env.reset()  # a reset starts every copy's episode
    assert list(noise.t) == [0, 0] and not np.array_equal(noise.sequences[1], first[1])


def test_a_copy_that_outlives_its_sequence_continues_with_a_new_one():
    noise = ColoredNoise(1.0, copies=1, dim=1, length=4, rng=np.random.default_rng(2))
    old = noise.sequences.copy()
    assert [noise.step()[0, 0] for _ in range(4)] == list(old[0, 0])
    fifth = noise.step()[0, 0]
    assert fifth == noise.sequences[0, 0, 0] and not np.array_equal(noise.sequences, old)


# --------------------------------------------------------------------------- the SB3 policy
def _model(config: RunConfig, copies: int = 4):
    from taskexp.agents.environments import make_vec_env
    from taskexp.methods import get_method
    from taskexp.trainers.sb3 import build_model

    env = get_method(config.method).wrap_env(make_vec_env(config.env, copies, seed=config.seed), config)
    return build_model(config, env), env


def test_log_probability_is_the_per_step_gaussian_density_of_the_executed_action():
    import torch

    config = RunConfig("planar-reach", "colored", 0.5, 0, 3000, beta=2.0, trainer="sb3")
    model, env = _model(config)
    policy = model.policy
    obs = torch.as_tensor(env.reset())
    policy.use_noise(env.colored_noise)
    with torch.no_grad():
        eps = torch.as_tensor(env.colored_noise.sequences[:, :, 0], dtype=torch.float32)
        actions, _, log_prob = policy(obs)
        mean = policy.action_net(policy.mlp_extractor.forward_actor(policy.extract_features(obs)))
        std = policy.log_std.exp()
        assert torch.allclose(actions, mean + std * eps, atol=1e-6)  # u = μ(s) + σ ε_t
        expected = torch.distributions.Normal(mean, std).log_prob(actions).sum(-1)
        assert torch.allclose(log_prob, expected, atol=1e-5)
        _, update_log_prob, _ = policy.evaluate_actions(obs, actions)  # the PPO update uses the same density
        assert torch.allclose(update_log_prob, expected, atol=1e-5)
    assert list(env.colored_noise.t) == [1] * 4
    deterministic = policy.predict(env.reset(), deterministic=True)[0]
    assert list(env.colored_noise.t) == [0] * 4  # the mean action draws no noise
    assert np.allclose(deterministic, np.clip(mean.numpy(), env.action_space.low, env.action_space.high), atol=1e-5)
    env.close()


def test_white_colored_noise_is_ppo_sampling_in_law():
    """β = 0: the executed actions' steps are independent with the policy's std."""
    noise = ColoredNoise(0.0, copies=1, dim=1, length=300, rng=np.random.default_rng(4))
    eps = np.array([noise.step()[0, 0] for _ in range(300 * 20)])
    assert eps.std() == pytest.approx(1.0, abs=0.05) and abs(np.corrcoef(eps[:-1], eps[1:])[0, 1]) < 0.05


def test_gsde_builds_sb3s_state_dependent_policy_with_the_thesis_network():
    import math

    from stable_baselines3.common.distributions import StateDependentNoiseDistribution

    config = RunConfig("planar-reach", "gsde", 0.5, 0, 3000, sde_sample_freq=8)
    model, env = _model(config)
    assert model.use_sde and model.sde_sample_freq == 8
    assert isinstance(model.policy.action_dist, StateDependentNoiseDistribution)
    assert model.policy.log_std_init == pytest.approx(math.log(0.5))
    assert [layer.out_features for layer in model.policy.mlp_extractor.policy_net if hasattr(layer, "out_features")] \
        == [config.hyperparameters.policy_hidden] * config.hyperparameters.hidden_layers
    env.close()


# --------------------------------------------------------------------------- runs and keys
@pytest.mark.parametrize("argv", [["--method", "colored", "--beta", "1"], ["--method", "gsde"],
                                  ["--method", "gsde", "--sde-sample-freq", "-1"]])
def test_cli_runs_finish_and_store_rows(cli, tmp_db, argv):
    from taskexp.storage import Database

    code, out, err = cli("train", "--env", "planar-reach", *argv, "--std", "0.5", "--steps", "3000", "--db", tmp_db)
    assert code == 0, err
    assert "stochastic" in out and "deterministic" in out
    jobs = {job.config["method"]: job.config for job, _ in Database(tmp_db).latest_results("train", "eval")}
    (config,) = jobs.values()
    assert config["trainer"] == "sb3"
    if "colored" in argv:
        assert config["beta"] == 1.0 and "sde_sample_freq" not in config
    else:
        assert config["sde_sample_freq"] == -1 and "beta" not in config
    kinds = {result.kind for _, result in Database(tmp_db).latest_results("train")}
    assert {"eval", "curve", "train_curve", "summary"} <= kinds


@pytest.mark.parametrize(("argv", "message"), [
    (["--method", "ppo", "--beta", "1"], "--beta does not apply to method ppo (only to colored)"),
    (["--method", "colored", "--beta", "3"], "--beta must be a number in [0, 2]"),
    (["--method", "gsde", "--sde-sample-freq", "-5"], "--sde-sample-freq must be -1"),
])
def test_bad_options_are_refused_in_one_line(cli, tmp_db, argv, message):
    code, _, err = cli("train", *argv, "--db", tmp_db)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_sweep_expands_beta_values(cli, tmp_db):
    code, out, err = cli("sweep", "--method", "colored,ppo", "--beta", "0,1,2", "--std", "1", "--seeds", "2",
                         "--steps", "3000", "--dry-run", "--db", tmp_db)
    assert code == 0, err
    assert "8 jobs to run" in out + err  # 3 β × 2 seeds of colored + 2 seeds of ppo


def test_reports_show_each_beta_as_a_column_of_its_own(cli, tmp_db):
    """β is a variant of the colored column (as TSB's bias initialisation): never pooled in one cell."""
    code, _, err = cli("sweep", "--method", "colored", "--beta", "2,1", "--std", "1", "--seeds", "1",
                       "--steps", "3000", "--trainer", "batched", "--workers", "1", "--db", tmp_db)
    assert code == 0, err
    code, out, err = cli("report", "--table", "performance", "--env", "planar-reach", "--format", "markdown",
                         "--db", tmp_db)
    assert code == 0, err
    header = next(line for line in out.splitlines() if line.startswith("|"))
    assert "colored noise (β = 1)" in header and "colored noise (β = 2)" in header, out
    assert header.index("(β = 1)") < header.index("(β = 2)"), header  # by value, whatever order they were run in
    assert "[1]" in out and "[2]" not in out, out


def test_cells_sort_by_their_options_values():
    cells = [Cell.of("colored", 1.0, beta=beta) for beta in (2.0, 0.0, 1.0)] + [Cell.of("colored", 0.3, beta=1.0)]
    assert [(cell.std, cell.value("beta")) for cell in sorted(cells, key=cell_order)] == \
        [(1.0, 0.0), (1.0, 1.0), (1.0, 2.0), (0.3, 1.0)]


def test_job_keys_of_old_runs_do_not_change_and_beta_is_stored_only_for_colored():
    plain = RunConfig("planar-reach", "ppo", 0.3, 24, 500_000)
    assert "beta" not in plain.to_config() and "sde_sample_freq" not in plain.to_config()
    assert config_key(plain.to_config()) == "bb2ae365301c0dad675521322f2ab8d8aaa32cad4f0941634e0a6c0f3824104b"
    pink = RunConfig("planar-reach", "colored", 0.3, 24, 500_000)
    assert pink.beta == 1.0 and pink.to_config()["beta"] == 1.0
    assert pink.to_config() == RunConfig("planar-reach", "colored", 0.3, 24, 500_000, beta=1).to_config()
    keys = {config_key(RunConfig("planar-reach", "colored", 0.3, 24, 500_000, beta=b).to_config()) for b in (0, 1, 2)}
    assert len(keys) == 3
    assert RunConfig.from_config(pink.to_config()) == pink
    gsde = RunConfig("planar-reach", "gsde", 0.3, 24, 500_000, sde_sample_freq=0)
    assert gsde.sde_sample_freq == -1 and RunConfig.from_config(gsde.to_config()) == gsde


@pytest.mark.parametrize("length", [8, 9, 300])
@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0])
def test_the_variance_correction_is_the_generators_own_variance(beta, length):
    """colorednoise 2.2.0's raw output has marginal variance :func:`_variance_factor` (not 1): the factor the
    sequences are divided by. 20,000 sequences: the sample variance at one step has a standard error of
    v·√(2/N) ≈ 0.01·v, so 5 of them separate 1.09 (pink, T = 300) from 1."""
    import colorednoise

    from taskexp.exploration.colored import _variance_factor

    raw = colorednoise.powerlaw_psd_gaussian(beta, (20_000, length), random_state=np.random.default_rng(12))
    factor = _variance_factor(beta, length)
    assert raw[:, length // 2].var() == pytest.approx(factor, abs=5 * factor * np.sqrt(2 / 20_000))
