"""Training throughput: stock SB3 PPO on a plain planar environment vs. our agents.

Two sections, each measured in one process run so that its ratios do not depend on the
machine's speed or load:

``planar`` (default; thesis Table A.8 hyperparameters: 10 episodes of 300 steps per update,
10 epochs, minibatch 300, 64 hidden ReLU units, one torch thread):

1. **stock**: ``stable_baselines3.PPO("MlpPolicy")`` on ``DummyVecEnv([PlainPlanarReach])``,
   a straightforward single-environment Gymnasium implementation written below (one
   environment, ``n_steps = 3000``, i.e. the same 10 episodes per update);
2. **ours, PPO**: ``PPO(UniformInitPolicy)`` on the natively vectorised ``PlanarReachVecEnv``
   (10 lock-step copies, ``n_steps = 300``);
3. **ours, TAAS**: ``PPO(TAASPolicy)`` (NSR 50 %, p = 0) on the same vectorised environment.

Targets: ours ≥ 1.5× stock, TAAS at most 1.3× the cost of our PPO.

``tiago`` (issue 9): the machine-speed reference (a) is stock SB3 PPO on ``PlainPlanarReach`` in
a ``DummyVecEnv`` of 10 copies (``n_steps = 300``, minibatch 300), timed before and after the
TIAGo runs (their mean is the reference); (b) is our PPO and TAAS (NSR 50 %, p = 0, σ = 1)
training on ``tiago-reach`` and ``tiago-shelf`` exactly as ``taskexp train`` builds them
(``make_vec_env``, ``policy_and_kwargs``, the task's hyperparameters, Tables A.10 and A.12), for
``--updates`` updates after one warm-up update, without evaluation, once with the SB3 trainer
and once with the batched trainer (:class:`~taskexp.trainers.batched.BatchedPPO`, a group of
``--group`` agents, default the sweep's cap for the task, ``EnvSpec.group_size``: all agents of the
group count; the resident memory the group's environments and tensors added is printed too; each
group runs in a spawned process of its own, so that its memory is measurable).
The figure of merit is (b)/(a), per wall-clock second and per CPU second of the process (the
rate other processes disturb least). The SB3 part only uses APIs that the starting commit has
too, so the same file measures an older checkout (``PYTHONPATH=<old tree> python
benchmarks/bench_training.py --section tiago``; checkouts without a batched TIAGo trainer skip
that part). Targets: reach ≥ 4× and shelf ≥ 2× the ratios of the starting commit.

``batched-planar`` (issue 17): the batched trainer's cost of TAAS against PPO on planar reaching, two
groups of ``--group`` agents (default 25, the sweep's cap) built as the sweep builds them (Std 1; TAAS
NSR 50 %, p = 0), one untimed update each, then ``--updates`` updates each, alternating PPO and TAAS so
that load changes hit both alike. Per method the CPU seconds of rollouts and updates (the process's
CPU time: the figure other processes on a shared machine disturb least) and the ratio TAAS / PPO of the
CPU time per environment step. Target: at most 1.5×.

``arm`` (any arm's reaching, docs/arms.md): ``reach`` on ``--robot`` (default ``panda``), PPO and TAAS (NSR 50 %,
p = 0, σ = 1), the SB3 trainer (``make_vec_env`` and ``build_model`` as ``taskexp train --trainer sb3``, 10 copies)
and the batched trainer (a group of ``--group`` agents, default the arm's cap ``EnvSpec.group_size``, in a spawned
process of its own), each ``--updates`` updates after one warm-up update, no evaluation; printed: environment steps
per CPU second of each and the ratio batched / SB3 (and the same per wall-clock second).

``shelf`` (issue 17's "tiago-shelf, PPO, RRL and TSB, batched MuJoCo vs today's SB3 PyBullet: at least 8×"):
``tiago-shelf-v1``, for each of ``ppo``, ``rrl`` and ``tsb`` (Std 1, the thesis' well-informed bias), the SB3 trainer
on PyBullet (``make_vec_env``, the method's ``wrap_env`` and ``build_model``, as ``taskexp train --trainer sb3``) and
the batched trainer on MuJoCo (a group of ``--group`` agents, default the task's ``EnvSpec.group_size``, in a
spawned process), each ``--updates`` updates after a warm-up update, no evaluation; printed: environment steps per
CPU second and per wall-clock second, and the ratios batched MuJoCo / SB3 PyBullet.

Run::

    .venv/bin/python benchmarks/bench_training.py [--section planar|tiago|batched-planar|arm|shelf] [--steps 60000]
        [--updates 3] [--group S] [--robot panda]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

import taskexp
from taskexp.agents.environments import make_vec_env
from taskexp.taas.policy import TAASPolicy, UniformInitPolicy

HORIZON, EPISODES, LINKS = 300, 10, 4
HYPERPARAMETERS: dict[str, Any] = dict(learning_rate=3e-4, batch_size=300, n_epochs=10, gamma=0.99, gae_lambda=0.98,
                                       clip_range=0.2, ent_coef=0.0, device="cpu", verbose=0)
NET = dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=nn.ReLU)


class PlainPlanarReach(gym.Env):
    """Planar reaching written the plain way: one arm, per-step numpy, Python scalars."""

    def __init__(self):
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (2 * LINKS,), np.float32)
        self.action_space = gym.spaces.Box(-math.pi, math.pi, (LINKS,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.q = self.np_random.uniform(-math.pi, math.pi, LINKS)
        radius, angle = 4 * math.sqrt(self.np_random.uniform()), self.np_random.uniform(-math.pi, math.pi)
        self.goal = np.array([radius * math.cos(angle), radius * math.sin(angle)])
        self.t = 0
        return self._obs(), {}

    def _obs(self):
        return np.concatenate([np.sin(self.q), np.cos(self.q)]).astype(np.float32)

    def step(self, action):
        self.q = self.q + 0.1 * np.clip(action, -math.pi, math.pi)
        angles = np.cumsum(self.q)
        ee = np.array([np.cos(angles).sum(), np.sin(angles).sum()])
        reward = float(np.linalg.norm(ee - self.goal) <= 0.5)
        self.t += 1
        return self._obs(), reward, False, self.t >= HORIZON, {}


def throughput(model: PPO, steps: int, warmup: int = HORIZON * EPISODES) -> float:
    """Environment steps per second of ``model.learn`` over ``steps`` steps after ``warmup`` steps."""
    return timed_learn(model, steps, warmup)[0]


def timed_learn(model: PPO, steps: int, warmup: int) -> tuple[float, float]:
    """``(steps per wall-clock second, steps per CPU second of this process)`` of ``model.learn``
    over ``steps`` steps after ``warmup`` untimed steps. The CPU-time rate is the one that other
    processes on a shared machine disturb least."""
    model.learn(total_timesteps=warmup)
    wall, cpu = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - wall), steps / (time.process_time() - cpu)


def stock_model(copies: int) -> PPO:
    """Stock SB3 PPO on ``copies`` plain planar environments, 10 episodes of 300 steps per update."""
    return PPO("MlpPolicy", DummyVecEnv([PlainPlanarReach] * copies), n_steps=HORIZON * EPISODES // copies, seed=0,
               policy_kwargs=dict(NET, log_std_init=0.0), **HYPERPARAMETERS)


def planar_section(steps: int) -> None:
    ours = PPO(UniformInitPolicy, make_vec_env("planar-reach", EPISODES, seed=0), n_steps=HORIZON,
               policy_kwargs=dict(NET, std=1.0), **HYPERPARAMETERS)
    taas = PPO(TAASPolicy, make_vec_env("planar-reach", EPISODES, seed=0), n_steps=HORIZON,
               policy_kwargs=dict(NET, std=1.0, robot="planar4", observation="sincos", nsr=50.0, power=0.0),
               **HYPERPARAMETERS)
    rates = {name: throughput(model, steps) for name, model in
             (("stock SB3 PPO + DummyVecEnv(plain env)", stock_model(1)), ("ours: PPO + PlanarReachVecEnv", ours),
              ("ours: TAAS (NSR 50 %) + PlanarReachVecEnv", taas))}
    for name, rate in rates.items():
        print(f"{name:<44} {rate:8,.0f} env steps/s")
    stock_rate, ours_rate, taas_rate = rates.values()
    print(f"ours PPO / stock           {ours_rate / stock_rate:5.2f}x   (target >= 1.5x)")
    print(f"TAAS cost / our PPO cost   {ours_rate / taas_rate:5.2f}x   (target <= 1.3x)")
    print(f"ours TAAS / stock          {taas_rate / stock_rate:5.2f}x")


def tiago_model(env: str, method: str) -> tuple[PPO, int]:
    """Our PPO model for ``env`` and ``method`` as ``taskexp train`` builds it, and its rollout length.

    Uses the trainer's own ``build_model`` where the checkout has one (``taskexp.trainers.sb3``),
    else the construction of the starting commit's ``taskexp.agents.train``.
    """
    from taskexp.agents.config import RunConfig

    options = dict(nsr=50.0, power=0.0) if method == "taas" else dict(nsr=None, power=None)
    config = RunConfig(env=env, method=method, std=1.0, seed=0, steps=1, **options)
    hp = config.hyperparameters
    train_env = make_vec_env(env, hp.episodes_per_update, seed=config.seed)
    # Look in this checkout only (an editable install elsewhere could supply a missing module).
    if (Path(taskexp.__file__).parent / "trainers" / "sb3.py").is_file():
        from taskexp.trainers.sb3 import build_model

        model = build_model(config, train_env)
    else:  # the starting commit
        from taskexp.agents.train import policy_and_kwargs

        policy_class, policy_kwargs = policy_and_kwargs(config, train_env.get_attr("robot")[0])
        model = PPO(policy_class, train_env, learning_rate=hp.learning_rate, n_steps=config.horizon,
                    batch_size=hp.batch_size, n_epochs=hp.n_epochs, gamma=config.gamma, gae_lambda=hp.gae_lambda,
                    clip_range=hp.clip_range, ent_coef=hp.ent_coef, max_grad_norm=hp.max_grad_norm,
                    policy_kwargs=policy_kwargs, device="cpu", verbose=0, seed=None)
    return model, config.horizon * hp.episodes_per_update


def has_batched_trainer() -> bool:
    """Whether this checkout has the batched trainer (a module or, since issue 18, a package)."""
    trainers = Path(taskexp.__file__).parent / "trainers"
    return (trainers / "batched.py").is_file() or (trainers / "batched" / "__init__.py").is_file()


def batched_group(env: str, method: str, size: int | None, physics: str | None = None):
    """A batched-trainer group for ``env`` and ``method`` (seeds 0…S−1, Std 1, NSR 50 %), or ``None``
    where this checkout's batched trainer does not run the task."""
    # This checkout's only (an editable install elsewhere could supply a missing module).
    if not has_batched_trainer():
        return None
    try:
        from taskexp.trainers.batched import BatchedPPO, get_group_env, group_size, tune_malloc
    except ImportError:
        return None
    if get_group_env(env) is None:
        return None
    from taskexp.agents.config import RunConfig

    tune_malloc()  # as train_group
    options: dict[str, Any] = dict(nsr=50.0, power=0.0) if method == "taas" else {}
    if physics is not None:
        options["physics"] = physics
    return BatchedPPO([RunConfig(env=env, method=method, std=1.0, seed=seed, steps=1, trainer="batched", **options)
                       for seed in range(size or group_size(env))])


def timed_group(group, updates: int) -> tuple[float, float]:
    """``(steps per wall-clock second, steps per CPU second)`` of ``updates`` rollouts and updates of
    every agent of ``group``, after one untimed warm-up update."""
    group.train(group.collect_rollout())
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(updates):
        group.train(group.collect_rollout())
    steps = updates * group.agents * group.copies * group.horizon
    return steps / (time.perf_counter() - wall), steps / (time.process_time() - cpu)


def measure_batched(env: str, method: str, size: int | None, updates: int, physics: str | None = None):
    """``(agents, MiB, (steps/s, steps per CPU s))`` of a batched group (:func:`batched_group`,
    :func:`timed_group`), or ``None`` where this checkout has none. Run in a fresh process
    (:func:`in_fresh_process`): the memory a group adds is only measurable there, since
    :func:`~taskexp.trainers.batched.tune_malloc` keeps what earlier groups freed in the heap."""
    torch.set_num_threads(1)
    before = resident_mib()
    batched = batched_group(env, method, size, physics)
    if batched is None:
        return None
    agents, mib = batched.agents, resident_mib() - before
    rates = timed_group(batched, updates)
    batched.close()
    return agents, mib, rates


def batched_planar_section(updates: int, size: int) -> None:
    """The batched trainer's TAAS / PPO cost on planar reaching, measured in one run (module docstring)."""
    print(f"uptime before: {uptime()}")
    groups = {method: batched_group("planar-reach", method, size) for method in ("ppo", "taas")}
    if None in groups.values():
        print("this checkout has no batched planar trainer")
        return
    seconds = {method: [0.0, 0.0] for method in groups}  # CPU s of (rollouts, updates)
    for group in groups.values():  # warm-up
        group.train(group.collect_rollout())
    for _ in range(updates):
        for method, group in groups.items():
            start = time.process_time()
            rollout = group.collect_rollout()
            middle = time.process_time()
            group.train(rollout)
            seconds[method][0] += middle - start
            seconds[method][1] += time.process_time() - middle
    print(f"uptime after:  {uptime()}")
    some = next(iter(groups.values()))
    steps = updates * some.agents * some.copies * some.horizon
    print(f"batched trainer, planar-reach, S = {some.agents}, {updates} updates of {steps // updates:,} steps each:")
    for method, (rollout, update) in seconds.items():
        print(f"  {method:>4}: rollouts {rollout:6.2f} CPU s + updates {update:6.2f} CPU s = "
              f"{steps / (rollout + update):9,.0f} steps per CPU s")
    (ppo_rollout, ppo_update), (taas_rollout, taas_update) = seconds["ppo"], seconds["taas"]
    print(f"TAAS cost / PPO cost: {(taas_rollout + taas_update) / (ppo_rollout + ppo_update):5.2f}x (target <= 1.5x); "
          f"rollouts {taas_rollout / ppo_rollout:5.2f}x, updates {taas_update / ppo_update:5.2f}x")
    for group in groups.values():
        group.close()


def in_fresh_process(function, *args):
    """``function(*args)`` in a spawned process of its own (its CPU time is that process's)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(function, *args).result()


def resident_mib() -> float:
    """Resident memory of this process in MiB (Linux ``/proc/self/statm``)."""
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "load average " + " ".join(f"{v:.2f}" for v in os.getloadavg())


def tiago_section(updates: int, reference_steps: int, group: int | None) -> None:
    print(f"uptime before: {uptime()}")
    reference = [timed_learn(stock_model(EPISODES), reference_steps, HORIZON * EPISODES)]
    rates, memory = {}, {}
    has_batched = has_batched_trainer()
    for env in ("tiago-reach", "tiago-shelf"):
        for method in ("ppo", "taas"):
            model, rollout = tiago_model(env, method)
            rates[env, method, "sb3"] = timed_learn(model, updates * rollout, warmup=rollout)
            if model.env is not None:
                model.env.close()
            batched = in_fresh_process(measure_batched, env, method, group, updates) if has_batched else None
            if batched is not None:
                agents, mib, rate = batched
                memory[env, method] = (agents, mib)
                rates[env, method, f"batched S={agents}"] = rate
    reference.append(timed_learn(stock_model(EPISODES), reference_steps, HORIZON * EPISODES))
    print(f"uptime after:  {uptime()}")
    stock = np.mean(reference, axis=0)  # (wall, cpu)
    print("(a) stock SB3 PPO, planar, DummyVecEnv of 10 copies, minibatch 300: "
          + ", ".join(f"{wall:,.0f} steps/s ({cpu:,.0f} per CPU s)" for wall, cpu in reference)
          + f"; mean {stock[0]:,.0f} ({stock[1]:,.0f} per CPU s)")
    print(f"{'(b) ours':<36} {'steps/s':>9} {'(b)/(a)':>8} {'per CPU s':>10} {'(b)/(a)':>8}")
    for (env, method, trainer), (wall, cpu) in rates.items():
        print(f"    {env + ' ' + method + ', ' + trainer:<32} {wall:9,.0f} {wall / stock[0]:8.3f} {cpu:10,.0f} "
              f"{cpu / stock[1]:8.3f}")
    for (env, method), (agents, mib) in memory.items():
        print(f"memory of a batched group, {env} {method}: {mib:,.0f} MiB for {agents} agents "
              f"({mib / agents:,.0f} MiB per agent; training copies only, no evaluation copies)")


def arm_section(robot: str, updates: int, group: int | None) -> None:
    """SB3 against batched trainer on ``reach[robot]``, measured in one run (module docstring)."""
    from taskexp.envs import env_id

    env = env_id("reach", robot)
    print(f"uptime before: {uptime()}")
    rates: dict[str, dict[str, tuple[float, float]]] = {}
    for method in ("ppo", "taas"):
        model, rollout = tiago_model(env, method)
        rates.setdefault(method, {})["sb3"] = timed_learn(model, updates * rollout, warmup=rollout)
        if model.env is not None:
            model.env.close()
        batched = in_fresh_process(measure_batched, env, method, group, updates)
        if batched is not None:
            agents, mib, rate = batched
            rates[method][f"batched S={agents}"] = rate
            print(f"memory of the batched group, {env} {method}: {mib:,.0f} MiB for {agents} agents")
    print(f"uptime after:  {uptime()}")
    print(f"{env}, {updates} timed updates per agent after one warm-up (10 copies x 500 steps each), no evaluation:")
    print_ratios(rates, "sb3")


def print_ratios(rates: dict[str, dict[str, tuple[float, float]]], reference: str, target: str = "") -> None:
    """Each method's trainers' ``(steps/s, steps per CPU s)`` and their ratios to the ``reference`` trainer's."""
    width = max(len(trainer) for by_trainer in rates.values() for trainer in by_trainer)
    for method, by_trainer in rates.items():
        reference_wall, reference_cpu = by_trainer[reference]
        for trainer, (wall, cpu) in by_trainer.items():
            print(f"  {method:>4} {trainer:<{width}} {wall:8,.0f} steps/s  {cpu:8,.0f} steps per CPU s  "
                  f"(/ {reference}: {wall / reference_wall:5.2f}x wall, {cpu / reference_cpu:5.2f}x CPU{target})")


def sb3_shelf_model(env: str, method: str) -> tuple[PPO, int]:
    """The SB3 trainer's model of ``method`` on ``env`` (PyBullet) as ``taskexp train --trainer sb3`` builds it,
    the method's environment wrapper included, and its rollout length."""
    from taskexp.agents.config import RunConfig
    from taskexp.methods import get_method
    from taskexp.trainers.sb3 import build_model

    config = RunConfig(env=env, method=method, std=1.0, seed=0, steps=1, trainer="sb3")
    hp = config.hyperparameters
    train_env = get_method(method).wrap_env(make_vec_env(env, hp.episodes_per_update, seed=config.seed), config)
    return build_model(config, train_env), config.horizon * hp.episodes_per_update


def shelf_section(updates: int, group: int | None) -> None:
    """Batched MuJoCo against SB3 PyBullet on the shelf, PPO, RRL and TSB, measured in one run (module docstring)."""
    env = "tiago-shelf-v1"
    print(f"uptime before: {uptime()}")
    rates: dict[str, dict[str, tuple[float, float]]] = {}
    for method in ("ppo", "rrl", "tsb"):
        model, rollout = sb3_shelf_model(env, method)
        rates.setdefault(method, {})["sb3 pybullet"] = timed_learn(model, updates * rollout, warmup=rollout)
        if model.env is not None:
            model.env.close()
        agents, _, rate = in_fresh_process(measure_batched, env, method, group, updates, "mujoco")
        rates[method][f"batched mujoco S={agents}"] = rate
    print(f"uptime after:  {uptime()}")
    print(f"{env}, {updates} timed updates per agent after one warm-up, no evaluation:")
    print_ratios(rates, "sb3 pybullet", "; target >= 8x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--section", choices=("planar", "tiago", "batched-planar", "arm", "shelf"), default="planar")
    parser.add_argument("--steps", type=int, default=60_000, help="timed training steps per planar agent")
    parser.add_argument("--updates", type=int, default=3, help="timed updates per TIAGo agent (after one warm-up)")
    parser.add_argument("--group", type=int, default=None,
                        help="agents per batched group (default: the sweep's cap for the task)")
    parser.add_argument("--robot", default="panda", help="the arm of --section arm (a name or a .urdf path)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    if args.section == "planar":
        planar_section(args.steps)
    elif args.section == "batched-planar":
        batched_planar_section(args.updates, args.group or 25)
    elif args.section == "arm":
        arm_section(args.robot, args.updates, args.group)
    elif args.section == "shelf":
        shelf_section(args.updates, args.group)
    else:
        tiago_section(args.updates, reference_steps=30_000, group=args.group)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
