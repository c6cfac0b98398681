"""Throughput of the TIAGo environments and of the batched URDF kinematics, in one run.

* control steps per second of ``TiagoReachEnv`` (25 Hz, 8 physics substeps) and
  ``TiagoShelfEnv`` (100 Hz, 2 substeps) on one core, random actions uniform within the
  action limits drawn before timing, a reset every 500 steps like the time limit would;
* forward kinematics and positional Jacobian of 1,000 configurations: one batched NumPy
  call of :class:`taskexp.robots.urdf.UrdfRobot` against a per-configuration PyBullet loop
  (``resetJointState`` per joint, then ``getLinkState`` / ``calculateJacobian``), for the
  TIAGo-like arm, the KUKA iiwa and the Franka Panda.

Targets (issue 4): TiagoReach ≥ 2,000 steps/s, TiagoShelf ≥ 4,000 steps/s, batched
Jacobian ≥ 10× the PyBullet loop. Run::

    .venv/bin/python benchmarks/bench_tiago.py [--steps 6000] [--configs 1000] [--repeats 3]

Each figure is the best of ``--repeats`` timings (least disturbed by other processes).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import pybullet as pb

from taskexp.envs.tiago import TiagoReachEnv, TiagoShelfEnv
from taskexp.robots.urdf import UrdfRobot, franka_panda, kuka_iiwa, tiago

HORIZON = 500
TARGETS = {"TiagoReach": 2_000.0, "TiagoShelf": 4_000.0}
JACOBIAN_SPEEDUP_TARGET = 10.0


def env_rate(env_class, steps: int, repeats: int) -> float:
    """Best control-step rate of ``env_class`` over ``repeats`` runs of ``steps`` steps."""
    env = env_class()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(env.action_space.low, env.action_space.high, (steps, env.action_space.shape[0])).astype(np.float32)
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        for t, action in enumerate(actions, start=1):
            env.step(action)
            if t % HORIZON == 0:
                env.reset()
        best = max(best, steps / (time.perf_counter() - start))
    env.close()
    return best


class PyBulletKinematics:
    """The per-configuration reference: one DIRECT client with the robot's URDF."""

    def __init__(self, robot: UrdfRobot):
        self.robot = robot
        self.client = pb.connect(pb.DIRECT)
        self.body = pb.loadURDF(str(robot.urdf), useFixedBase=True, physicsClientId=self.client)
        joints = [pb.getJointInfo(self.body, j, physicsClientId=self.client) for j in
                  range(pb.getNumJoints(self.body, physicsClientId=self.client))]
        index = {info[1].decode(): info[0] for info in joints}
        self.arm = [index[name] for name in robot.joint_names]
        self.movable = [info[0] for info in joints if info[2] != pb.JOINT_FIXED]
        self.columns = [self.movable.index(j) for j in self.arm]
        self.ee = next(info[0] for info in joints if info[12].decode() == robot.ee_link)

    def _set(self, q: np.ndarray) -> None:
        for joint, angle in zip(self.arm, q):
            pb.resetJointState(self.body, joint, float(angle), physicsClientId=self.client)

    def fk(self, configs: np.ndarray) -> np.ndarray:
        out = np.empty((len(configs), 3))
        for k, q in enumerate(configs):
            self._set(q)
            out[k] = pb.getLinkState(self.body, self.ee, computeForwardKinematics=True, physicsClientId=self.client)[4]
        return out

    def jacobian(self, configs: np.ndarray) -> np.ndarray:
        out = np.empty((len(configs), 3, self.robot.n))
        zeros = [0.0] * len(self.movable)
        for k, q in enumerate(configs):
            self._set(q)
            positions = [pb.getJointState(self.body, j, physicsClientId=self.client)[0] for j in self.movable]
            linear, _ = pb.calculateJacobian(self.body, self.ee, [0.0, 0.0, 0.0], positions, zeros, zeros,
                                             physicsClientId=self.client)
            out[k] = np.asarray(linear)[:, self.columns]
        return out

    def close(self) -> None:
        pb.disconnect(physicsClientId=self.client)


def best_time(function, repeats: int) -> tuple[float, object]:
    best, result = float("inf"), None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        best = min(best, time.perf_counter() - start)
    return best, result


def kinematics_rows(robot: UrdfRobot, configs: int, repeats: int) -> list[tuple]:
    q = robot.sample_configurations(np.random.default_rng(1), configs)
    reference = PyBulletKinematics(robot)
    rows = []
    for name, batched, looped in (("fk", robot.fk, reference.fk), ("jacobian", robot.jacobian, reference.jacobian)):
        batched_time, batched_value = best_time(lambda: batched(q), repeats)
        looped_time, looped_value = best_time(lambda: looped(q), repeats)
        error = float(np.max(np.abs(np.asarray(batched_value) - np.asarray(looped_value))))
        rows.append((robot.name, name, batched_time, looped_time, looped_time / batched_time, error))
    reference.close()
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6_000, help="control steps per environment timing")
    parser.add_argument("--configs", type=int, default=1_000, help="configurations for the kinematics timing")
    parser.add_argument("--repeats", type=int, default=3, help="timings per figure (the best is reported)")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    print(f"TIAGo environments, one core, {args.steps} random control steps (best of {args.repeats}):")
    print(f"  {'environment':<12} {'steps/s':>10} {'target':>8}  ok")
    for name, env_class in (("TiagoReach", TiagoReachEnv), ("TiagoShelf", TiagoShelfEnv)):
        rate = env_rate(env_class, args.steps, args.repeats)
        print(f"  {name:<12} {rate:>10,.0f} {TARGETS[name]:>8,.0f}  {'yes' if rate >= TARGETS[name] else 'NO'}")

    print(f"\nBatched NumPy kinematics vs. a per-configuration PyBullet loop, {args.configs} configurations:")
    print(f"  {'robot':<13} {'quantity':<9} {'batched ms':>10} {'pybullet ms':>11} {'speed-up':>9} {'max |diff|':>11}")
    for robot in (tiago(), kuka_iiwa(), franka_panda()):
        for name, quantity, batched, looped, speedup, error in kinematics_rows(robot, args.configs, args.repeats):
            flag = "" if quantity != "jacobian" else ("  (target ≥ 10×: " + ("yes)" if speedup >= JACOBIAN_SPEEDUP_TARGET else "NO)"))
            print(f"  {name:<13} {quantity:<9} {batched * 1e3:>10.2f} {looped * 1e3:>11.2f} {speedup:>8.1f}× {error:>11.1e}{flag}")


if __name__ == "__main__":
    main()
