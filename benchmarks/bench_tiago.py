"""TIAGo simulation: throughput, batched URDF kinematics and the fidelity of the physics settings.

Sections (``--section``, default ``speed``):

``speed``
  * control steps per second of ``TiagoReachEnv`` (25 Hz) and ``TiagoShelfEnv`` (100 Hz) on one
    core, single environments and a ``TiagoVecEnv`` of 10 copies (per copy), random actions
    uniform within the action limits drawn before timing, a reset every 500 steps;
  * forward kinematics and positional Jacobian of 1,000 configurations: one batched NumPy
    call of :class:`taskexp.robots.urdf.UrdfRobot` against a per-configuration PyBullet loop
    (``resetJointState`` per joint, then ``getLinkState`` / ``calculateJacobian``), for the
    TIAGo-like arm, the KUKA iiwa and the Franka Panda.

``fidelity`` (docs/tiago.md, "Physics settings"): the settings before issue 9 (200 Hz physics,
100 solver iterations, PyBullet's default contact ERP) against today's (reach 50 Hz, shelf 100 Hz,
300 iterations, contact ERP 0.9) under the same action sequences (Gaussian σ = 1 rad/s clipped to
the limits, the thesis' untrained policy) from the same seeded starts:

  * one-step velocity tracking in free space, ``max |q' − q − Δt u|`` (no contact within 3 cm,
    no joint limit reached);
  * end-effector deviation between the two settings, over whole episodes and until the first
    contact (within 5 mm) of either run, next to the deviation of the old settings from the same
    settings at twice their physics rate (the old model's own discretisation sensitivity);
  * the deepest penetration when the arm is driven into the torso column and onto a shelf board
    at 0.3 and 1 m/s, and during full-speed bang-bang joint commands, also for today's settings
    with PyBullet's default contact ERP, with 100 solver iterations and (reaching) with 2 physics
    steps per control step.

Targets (issue 4): TiagoReach ≥ 2,000 steps/s, TiagoShelf ≥ 4,000 steps/s, batched Jacobian
≥ 10× the PyBullet loop. Run::

    .venv/bin/python benchmarks/bench_tiago.py [--section speed|fidelity] [--steps 6000] [--repeats 3]

Each speed figure is the best of ``--repeats`` timings (least disturbed by other processes).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import pybullet as pb

from taskexp.envs.tiago import TiagoReachEnv, TiagoShelfEnv, tiago_vec_env
from taskexp.robots.urdf import UrdfRobot, franka_panda, kuka_iiwa, tiago

HORIZON = 500
TARGETS = {"TiagoReach": 2_000.0, "TiagoShelf": 4_000.0}
JACOBIAN_SPEEDUP_TARGET = 10.0

#: The physics settings before issue 9 (constructor keywords of both environments; the contact
#: ERP was left at PyBullet's default). With them the environments reproduce the starting
#: commit's trajectories bit for bit.
OLD_SETTINGS = dict(physics_frequency=200.0, solver_iterations=100, contact_erp=None, preset_velocities=False)
OLD_SETTINGS_FINER = dict(OLD_SETTINGS, physics_frequency=400.0)


# ---- speed -----------------------------------------------------------------------------------------


def env_rate(env_class, steps: int, repeats: int) -> float:
    """Best control-step rate of ``env_class`` over ``repeats`` runs of ``steps`` steps."""
    env = env_class()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(env.action_space.low, env.action_space.high, (steps, env.action_space.shape[0]))
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        for t, action in enumerate(actions.astype(np.float32), start=1):
            env.step(action)
            if t % HORIZON == 0:
                env.reset()
        best = max(best, steps / (time.perf_counter() - start))
    env.close()
    return best


def variant_rates(env_class, variants: dict[str, dict], steps: int, repeats: int) -> dict[str, float]:
    """Control steps per second of ``env_class`` with each variant's constructor keywords, timed in
    interleaved 500-step episodes (same seeds and actions), best of ``repeats``."""
    envs = {name: env_class(**kwargs) for name, kwargs in variants.items()}
    rng = np.random.default_rng(0)
    low, high = envs[next(iter(envs))].action_space.low, envs[next(iter(envs))].action_space.high
    actions = rng.uniform(low, high, (max(steps // HORIZON, 1), HORIZON, len(low)))
    best = dict.fromkeys(envs, 0.0)
    for _ in range(repeats):
        elapsed = dict.fromkeys(envs, 0.0)
        for episode, episode_actions in enumerate(actions):
            for name, env in envs.items():
                env.reset(seed=episode)
                start = time.perf_counter()
                for action in episode_actions:
                    env.step(action)
                elapsed[name] += time.perf_counter() - start
        for name in envs:
            best[name] = max(best[name], actions.size / len(low) / elapsed[name])
    for env in envs.values():
        env.close()
    return best


def vec_env_rate(env_class, steps: int, repeats: int, copies: int = 10) -> float:
    """Best control-step rate per copy of a ``TiagoVecEnv`` of ``copies`` copies (auto-reset every 500 steps)."""
    vec = tiago_vec_env(env_class, range(copies), HORIZON)
    vec.reset()
    rng = np.random.default_rng(0)
    low, high = vec.action_space.low, vec.action_space.high
    actions = rng.uniform(low, high, (steps // copies, copies, len(low))).astype(np.float32)
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        for action in actions:
            vec.step(action)
        best = max(best, len(actions) * copies / (time.perf_counter() - start))
    vec.close()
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
        for joint, angle in zip(self.arm, q, strict=True):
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
        batched_time, batched_value = best_time(lambda b=batched: b(q), repeats)
        looped_time, looped_value = best_time(lambda f=looped: f(q), repeats)
        error = float(np.max(np.abs(np.asarray(batched_value) - np.asarray(looped_value))))
        rows.append((robot.name, name, batched_time, looped_time, looped_time / batched_time, error))
    reference.close()
    return rows


def speed_section(steps: int, configs: int, repeats: int) -> None:
    print(f"TIAGo environments, one core, {steps} random control steps (best of {repeats}):")
    print(f"  {'environment':<12} {'single steps/s':>14} {'vec (10) steps/s':>17} {'target':>8}  ok")
    for name, env_class in (("TiagoReach", TiagoReachEnv), ("TiagoShelf", TiagoShelfEnv)):
        rate = env_rate(env_class, steps, repeats)
        vec_rate = vec_env_rate(env_class, steps, repeats)
        print(f"  {name:<12} {rate:>14,.0f} {vec_rate:>17,.0f} {TARGETS[name]:>8,.0f}  "
              f"{'yes' if rate >= TARGETS[name] else 'NO'}")

    print("\nSingle environments with today's settings, without preset velocities, and with the settings before "
          f"issue 9 ({OLD_SETTINGS}), interleaved episodes:")
    for name, env_class in (("TiagoReach", TiagoReachEnv), ("TiagoShelf", TiagoShelfEnv)):
        rates = variant_rates(env_class, {"today": {}, "no preset velocities": {"preset_velocities": False},
                                          "before issue 9": OLD_SETTINGS}, steps, repeats)
        print(f"  {name:<12} " + ", ".join(f"{key} {rate:,.0f} steps/s" for key, rate in rates.items()))

    print(f"\nBatched NumPy kinematics vs. a per-configuration PyBullet loop, {configs} configurations:")
    print(f"  {'robot':<13} {'quantity':<9} {'batched ms':>10} {'pybullet ms':>11} {'speed-up':>9} {'max |diff|':>11}")
    for robot in (tiago(), kuka_iiwa(), franka_panda()):
        for name, quantity, batched, looped, speedup, error in kinematics_rows(robot, configs, repeats):
            flag = "" if quantity != "jacobian" else (
                "  (target ≥ 10×: " + ("yes)" if speedup >= JACOBIAN_SPEEDUP_TARGET else "NO)"))
            print(f"  {name:<13} {quantity:<9} {batched * 1e3:>10.2f} {looped * 1e3:>11.2f} {speedup:>8.1f}× "
                  f"{error:>11.1e}{flag}")


# ---- fidelity --------------------------------------------------------------------------------------


def policy_actions(env, episodes: int, steps: int, seed: int = 1) -> np.ndarray:
    """Actions of the untrained Gaussian policy (σ = 1 rad/s), clipped to the action box."""
    limits = env.robot.action_limits
    return np.clip(np.random.default_rng(seed).standard_normal((episodes, steps, env.robot.n)), -limits, limits)


def rollout(env, seed: int, actions: np.ndarray) -> dict[str, np.ndarray]:
    """End-effector path, joint angles, contact flags and one-step tracking errors of one episode."""
    env.reset(seed=seed)
    q = env.sim.joint_angles()
    ee, contact, tracking, penetration = [], [], [], []
    lower, upper, dt = env.robot.joint_limits.lower, env.robot.joint_limits.upper, env.robot.control_dt
    for action in actions:
        free_before = not env.sim.robot_contacts(0.03)
        info = env.step(action)[4]
        q_next = env.sim.joint_angles()
        contacts = env.sim.robot_contacts(0.005)
        ee.append(info["ee_position"])
        contact.append(bool(contacts))
        penetration.append(min([c.distance for c in contacts], default=0.0))
        raw = q + dt * action
        if free_before and not env.sim.robot_contacts(0.03) and np.all((raw > lower) & (raw < upper)):
            tracking.append(float(np.max(np.abs(q_next - raw))))
        q = q_next
    return {"ee": np.array(ee), "contact": np.array(contact), "tracking": np.array(tracking),
            "penetration": np.array(penetration)}


def deviation(first: list[dict], second: list[dict]) -> tuple[float, float, float, float]:
    """Max and mean end-effector distance between paired runs, over all steps and before the first contact."""
    whole, free = [], []
    for a, b in zip(first, second, strict=True):
        distance = np.linalg.norm(a["ee"] - b["ee"], axis=1)
        either = a["contact"] | b["contact"]
        whole.append(distance)
        free.append(distance[:int(np.argmax(either)) if either.any() else len(distance)])
    whole_all, free_all = np.concatenate(whole), np.concatenate(free)
    return whole_all.max(), whole_all.mean(), free_all.max(initial=0.0), free_all.mean() if free_all.size else 0.0


def cartesian_command(env, velocity) -> np.ndarray:
    """Joint velocities moving the end-effector at ``velocity`` (pseudo-inverse), within the action limits."""
    command = np.linalg.pinv(env.robot.jacobian(env.sim.joint_angles())) @ np.asarray(velocity, dtype=float)
    return command / max(1.0, float(np.max(np.abs(command) / env.robot.action_limits)))


def push_penetration(env, q0: np.ndarray, velocity, steps: int) -> float:
    """Deepest penetration (m, ≥ 0) while the end-effector is driven at ``velocity`` from ``q0``."""
    env.reset(seed=0, options={"q0": q0})
    deepest = 0.0
    for _ in range(steps):
        env.step(cartesian_command(env, velocity))
        deepest = min([deepest, *(c.distance for c in env.sim.robot_contacts(0.0))])
    return -deepest


def free_configuration_near(env, target, clearance: float = 0.02) -> np.ndarray:
    """A collision-free configuration with the end-effector at ``target`` (damped least squares from many starts)."""
    robot = env.robot
    q = robot.sample_configurations(np.random.default_rng(0), 128)
    for _ in range(150):
        x, jac = robot.fk_and_jacobian(q)
        step = jac.swapaxes(-1, -2) @ np.linalg.solve(jac @ jac.swapaxes(-1, -2) + 1e-3 * np.eye(3),
                                                      (np.asarray(target) - x)[..., None])
        q = robot.joint_limits.clip(q + np.clip(step[..., 0], -0.2, 0.2))
    for candidate in q[np.argsort(np.linalg.norm(robot.fk(q) - target, axis=-1))]:
        if env.sim.configuration_is_free(candidate, clearance):
            return candidate
    raise RuntimeError(f"no free configuration reaches {target}")


def bang_bang_penetration(env, episodes: int, hold: int, seed: int = 0) -> float:
    """Deepest penetration (m, ≥ 0) under full-speed joint commands of random signs held for ``hold`` steps."""
    rng = np.random.default_rng(seed)
    deepest = 0.0
    for episode in range(episodes):
        env.reset(seed=episode)
        for t in range(4 * hold):
            if t % hold == 0:
                command = np.sign(rng.standard_normal(env.robot.n)) * env.robot.action_limits
            env.step(command)
            deepest = min([deepest, *(c.distance for c in env.sim.robot_contacts(0.0))])
    return -deepest


def fidelity_section(episodes: int, steps: int) -> None:
    print(f"Old settings {OLD_SETTINGS} vs today's defaults; {episodes} episodes of {steps} steps, "
          "Gaussian σ = 1 rad/s actions, same seeds.")
    for name, env_class in (("TiagoReach", TiagoReachEnv), ("TiagoShelf", TiagoShelfEnv)):
        envs = {"new": env_class(), "old": env_class(**OLD_SETTINGS), "old, 2× rate": env_class(**OLD_SETTINGS_FINER)}
        actions = policy_actions(envs["new"], episodes, steps)
        runs = {key: [rollout(env, seed, actions[seed]) for seed in range(episodes)] for key, env in envs.items()}
        print(f"\n{name} (new physics {envs['new'].physics_frequency:g} Hz, "
              f"old {OLD_SETTINGS['physics_frequency']:g} Hz)")
        for key, run in runs.items():
            tracking = np.concatenate([r["tracking"] for r in run])
            penetration = np.concatenate([r["penetration"] for r in run])
            contact = np.mean(np.concatenate([r["contact"] for r in run]))
            print(f"  {key:<13} free-space tracking |Δq − Δt·u|: max {tracking.max():.1e} rad, "
                  f"mean {tracking.mean():.1e} ({tracking.size} steps); steps in contact (≤ 5 mm) {contact:.1%}; "
                  f"deepest penetration {max(0.0, -penetration.min()) * 1e3:.1f} mm")
        for label, a, b in (("new vs old", "new", "old"), ("old vs old at 2× rate", "old", "old, 2× rate")):
            whole_max, whole_mean, free_max, free_mean = deviation(runs[a], runs[b])
            print(f"  end-effector {label:<22} whole episodes: max {whole_max * 100:.2f} cm, "
                  f"mean {whole_mean * 100:.2f} cm; before the first contact: max {free_max * 100:.2f} cm, "
                  f"mean {free_mean * 100:.2f} cm")
        variants = dict(envs)
        variants["new, default ERP"] = env_class(contact_erp=None)
        variants["new, 100 iterations"] = env_class(solver_iterations=100)
        variants["new, no preset velocity"] = env_class(preset_velocities=False)
        if name == "TiagoReach":
            variants["new, 2 steps (50 Hz)"] = env_class(physics_frequency=50.0)
        for key, env in variants.items():
            if name == "TiagoReach":
                q0 = free_configuration_near(env, [0.3, 0.0, 0.6])
                pushes = [push_penetration(env, q0, [-speed, 0.0, 0.0], 60) for speed in (0.3, 1.0)]
                where = "torso column"
            else:
                q0 = free_configuration_near(env, [0.62, -0.25, env.shelf.board_tops[1] + 0.1])
                pushes = [push_penetration(env, q0, [0.0, 0.0, -speed], 100) for speed in (0.3, 1.0)]
                where = "shelf board"
            bang = bang_bang_penetration(env, 4, 25 if name == "TiagoReach" else 100)
            print(f"  {key:<24} deepest penetration: {where} push at 0.3 / 1 m/s {pushes[0] * 1e3:.1f} / "
                  f"{pushes[1] * 1e3:.1f} mm, full-speed bang-bang {bang * 1e3:.1f} mm")
        for key in set(variants) - set(envs):
            variants[key].close()
        for env in envs.values():
            env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--section", choices=("speed", "fidelity"), default="speed")
    parser.add_argument("--steps", type=int, default=6_000, help="control steps per environment timing")
    parser.add_argument("--configs", type=int, default=1_000, help="configurations for the kinematics timing")
    parser.add_argument("--repeats", type=int, default=3, help="timings per figure (the best is reported)")
    parser.add_argument("--episodes", type=int, default=6, help="fidelity: episodes per environment")
    parser.add_argument("--episode-steps", type=int, default=500, help="fidelity: steps per episode")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if args.section == "speed":
        speed_section(args.steps, args.configs, args.repeats)
    else:
        fidelity_section(args.episodes, args.episode_steps)


if __name__ == "__main__":
    main()
