"""Env steps per second of the MuJoCo TIAGo backend against PyBullet's, measured in one run (issue 17).

One control step = ``drive`` (velocity servo with joint-limit clamping over all substeps) plus the
end-effector position of every world (URDF kinematics, as the task layer computes it). Commands:
uniform random within the action limits from the middle of the joint ranges, worlds restored every
500 steps (contacts with torso, base and shelf included). Sections: one world stepped in a Python
loop; N worlds in lock-step through one ``drive`` call. ``mujoco.rollout`` is not used: the servo's
bias feed-forward needs a hook between ``mj_step1`` and ``mj_step2`` and the limit clipping a
round trip per substep, so rollout would run one substep per call with different physics.

Second part (``--copies``): training-like stepping of 10/20/40 copies of ``tiago-reach-v1`` through
:class:`~taskexp.envs.tiago.vec.TiagoVecEnv` (``make_group_vec_env``: the batched trainer's environment,
one copy per seed, random actions in the action box, resets at the horizon), env steps per CPU-second
(``time.process_time``: the other processes on a loaded machine do not count) on either backend, the
ratio against PyBullet measured in the same run. ``--rollout`` adds one rollout of the batched trainer
(``BatchedPPO.collect_rollout``: policy forward passes included) for a group of 10 PPO agents.

    .venv/bin/python benchmarks/bench_mujoco.py [--steps 3000] [--worlds 10] [--repeats 2]
    .venv/bin/python benchmarks/bench_mujoco.py --copies 10,20,40 --vec-steps 1000 [--rollout]
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

from taskexp.envs.tiago.geometry import ShelfGeometry
from taskexp.envs.tiago.mujoco_sim import MujocoTiagoSim
from taskexp.envs.tiago.mujoco_sim import drive as mujoco_drive
from taskexp.envs.tiago.sim import PhysicsSettings, TiagoSim
from taskexp.envs.tiago.sim import drive as pybullet_drive
from taskexp.robots.urdf import tiago

TASKS = {"reaching (25 Hz)": (25.0, False), "shelf (100 Hz)": (100.0, True)}


def rate(sims, drive, robot, steps: int, seed: int = 0) -> float:
    """Control steps per CPU-second per world (env steps per CPU-second summed over the worlds)."""
    rng = np.random.default_rng(seed)
    commands = rng.uniform(-1, 1, (steps, len(sims), robot.n)) * robot.action_limits
    q0 = (robot.joint_limits.lower + robot.joint_limits.upper) / 2
    start = time.process_time()
    for t in range(steps):
        if t % 500 == 0:
            for sim in sims:
                sim.restore()
                sim.set_joint_angles(q0)
        robot.fk(drive(sims, commands[t]))
    return steps * len(sims) / (time.process_time() - start)


def vec_rate(env: str, copies: int, physics: str | None, steps: int, seed: int = 0) -> float:
    """Env steps per CPU-second of ``copies`` copies in one TiagoVecEnv (the batched trainer's)."""
    from taskexp.agents.environments import make_group_vec_env

    vec = make_group_vec_env(env, list(range(copies)), 1, physics=physics)
    rng = np.random.default_rng(seed)
    space = vec.action_space
    assert isinstance(space, gym.spaces.Box)
    low, high = space.low, space.high
    actions = rng.uniform(low, high, (steps, copies, low.size)).astype(np.float32)
    vec.reset()
    start = time.process_time()
    for t in range(steps):
        vec.step(actions[t])
    elapsed = time.process_time() - start
    vec.close()
    return steps * copies / elapsed


def rollout_rate(env: str, agents: int, physics: str | None) -> float:
    """Env steps per CPU-second of one batched-trainer rollout (policy forward passes included)."""
    from taskexp.agents.config import RunConfig
    from taskexp.trainers.batched import BatchedPPO

    configs = [RunConfig(env, "ppo", 1.0, seed, 10**6, trainer="batched", physics=physics) for seed in range(agents)]
    group = BatchedPPO(configs)
    start = time.process_time()
    rollout = group.collect_rollout()
    elapsed = time.process_time() - start
    group.env.close()
    return rollout.rewards.numel() / elapsed


def vec_main(args: argparse.Namespace) -> None:
    print(f"load average {os.getloadavg()[0]:.1f}; best of {args.repeats}; {args.vec_steps} steps per copy; "
          f"{args.env}, env steps per CPU-second")
    print(f"  {'copies':>6} {'PyBullet':>10} {'MuJoCo':>10} {'ratio':>6}")
    for copies in args.copies:
        pb = max(vec_rate(args.env, copies, None, args.vec_steps) for _ in range(args.repeats))
        mj = max(vec_rate(args.env, copies, "mujoco", args.vec_steps) for _ in range(args.repeats))
        print(f"  {copies:>6} {pb:>10,.0f} {mj:>10,.0f} {mj / pb:>5.2f}×")
    if args.rollout:
        pb, mj = rollout_rate(args.env, 10, None), rollout_rate(args.env, 10, "mujoco")
        print(f"  batched rollout, 10 agents × 10 copies: PyBullet {pb:,.0f}, MuJoCo {mj:,.0f} env steps per "
              f"CPU-second ({mj / pb:.2f}×)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--worlds", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--copies", type=lambda text: [int(part) for part in text.split(",")], default=None,
                        help="TiagoVecEnv section instead: copy counts, e.g. 10,20,40")
    parser.add_argument("--vec-steps", type=int, default=500, help="steps per copy of the TiagoVecEnv section")
    parser.add_argument("--env", default="tiago-reach-v1")
    parser.add_argument("--rollout", action="store_true", help="also one batched-trainer rollout per backend")
    args = parser.parse_args()
    if args.copies:
        vec_main(args)
        return
    print(f"load average {os.getloadavg()[0]:.1f}; best of {args.repeats}; {args.steps} control steps")
    print(f"  {'task':<18} {'worlds':>6} {'PyBullet steps/CPU-s':>21} {'MuJoCo steps/CPU-s':>19} {'ratio':>6}")
    for task, (frequency, with_shelf) in TASKS.items():
        robot = tiago(control_dt=1 / frequency)
        obstacles = ShelfGeometry().obstacles() if with_shelf else []
        for worlds in (1, args.worlds):
            pb = [TiagoSim(robot, frequency, PhysicsSettings(frequency), obstacles) for _ in range(worlds)]
            mj = [MujocoTiagoSim(robot, frequency, PhysicsSettings(frequency), obstacles) for _ in range(worlds)]
            steps = max(args.steps // worlds, 500)
            pb_rate = max(rate(pb, pybullet_drive, robot, steps) for _ in range(args.repeats))
            mj_rate = max(rate(mj, mujoco_drive, robot, steps) for _ in range(args.repeats))
            print(f"  {task:<18} {worlds:>6} {pb_rate:>21,.0f} {mj_rate:>19,.0f} {mj_rate / pb_rate:>5.2f}×")
            for sim in pb + mj:
                sim.close()


if __name__ == "__main__":
    main()
