"""Sweep throughput: today's process pool with SB3 vs. the batched trainer, on the same cores.

One planar mini-grid per method (default: 2 cells × 10 seeds × 60 k steps; TAAS cells Std 1.0
NSR 50 % and Std 0.3 NSR 0 %, PPO cells Std 1.0 and Std 0.3) runs twice in this process run:

1. **sb3**: every seed a job on ``ProcessPoolJobExecutor(workers)`` (the sweep's executor),
   ``taskexp.trainers.sb3.train`` in each worker;
2. **batched**: the same jobs cut by ``plan_groups(workers=workers)`` into groups, each group
   one job (``train_group``) on the same kind of pool.

Both include everything a sweep job does (periodic and final evaluations). Each pool first runs
one warm-up job per worker (imports; a process's first optimizer imports ``torch._dynamo``,
seconds on this machine): the main figure is the steady state a long sweep runs at, the one
"with start-up" counts the warm-up too. Printed per method: environment steps per second of
wall time, and per CPU second of the workers (start-up included; the machine is shared, the CPU
figure is less sensitive to other people's load), and the ratios. ``uptime``
is printed before and after. ``--profile`` instead splits one group's time (CPU seconds of
this process) into rollout, update and evaluation for several group sizes, with the minor page
faults per update (``--untuned-malloc``: without :func:`~taskexp.trainers.batched.tune_malloc`).
Run::

    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_sweep.py [--seeds 10] [--steps 60000] [--methods taas,ppo]
    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_sweep.py --profile [--sizes 1,5,10,25,50] [--untuned-malloc]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import time
from typing import Any

CELLS: dict[str, list[dict[str, Any]]] = {"taas": [dict(std=1.0, nsr=50.0), dict(std=0.3, nsr=0.0)],
                                           "ppo": [dict(std=1.0), dict(std=0.3)]}


def configs(method: str, seeds: int, steps: int, trainer: str) -> list[dict]:
    from taskexp.agents.config import RunConfig

    return [RunConfig("planar-reach", method, seed=seed, steps=steps, trainer=trainer, **cell).to_config()
            for cell in CELLS[method] for seed in range(seeds)]


def children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def warm_up(config: dict, progress) -> list:
    """A worker's one-time start-up (imports; the first optimizer imports torch._dynamo)."""
    import stable_baselines3  # noqa: F401
    import torch

    import taskexp.trainers.batched
    import taskexp.trainers.sb3  # noqa: F401

    torch.optim.Adam([torch.zeros(1, requires_grad=True)])
    return [("warm", {})]


def run_group(config: dict, progress) -> list:
    """One batched group as an executor job (``kind: call``)."""
    from taskexp.agents.config import RunConfig
    from taskexp.trainers.batched import train_group

    return [("group", {"runs": len(train_group([RunConfig.from_config(c) for c in config["group"]], progress))})]


def run_on_pool(jobs: list[dict], workers: int) -> tuple[float, float, float]:
    """``jobs`` on the sweep's process pool (``ProcessPoolJobExecutor``), after one warm-up job per
    worker: wall seconds with and without the start-up, and the workers' CPU seconds (with it)."""
    from taskexp.jobs.executor import ProcessPoolJobExecutor

    cpu, started = children_cpu(), time.perf_counter()
    executor = ProcessPoolJobExecutor(workers)
    warm = [{"kind": "call", "target": "benchmarks.bench_sweep:warm_up"}] * workers
    for batch in (warm, jobs):
        if batch is jobs:
            warmed = time.perf_counter()
        queue, running = list(enumerate(batch)), 0
        while queue or running:
            while queue and running < executor.capacity:
                executor.submit([queue.pop(0)])
                running += 1
            for outcome in executor.wait(0.5):
                running -= 1
                if outcome.error:
                    raise RuntimeError(outcome.error)
    finished = time.perf_counter()
    executor.shutdown()
    return finished - warmed, finished - started, children_cpu() - cpu


def run_sb3(jobs: list[dict], workers: int) -> tuple[float, float, float]:
    """Every run a job: ``taskexp.trainers.sb3.train`` in the workers."""
    return run_on_pool(jobs, workers)


def run_batched(jobs: list[dict], workers: int) -> tuple[tuple[float, float, float], list[int]]:
    """The runs cut by ``plan_groups(workers=workers)``, every group one job on the same pool."""
    from taskexp.trainers.batched import plan_groups

    groups = [[config for _, config in group] for group in plan_groups(list(enumerate(jobs)), workers=workers)]
    calls = [{"kind": "call", "target": "benchmarks.bench_sweep:run_group", "group": group} for group in groups]
    return run_on_pool(calls, workers), [len(group) for group in groups]


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def compare(args: argparse.Namespace) -> None:
    print(f"uptime before: {uptime()}")
    for method in args.methods.split(","):
        steps = len(CELLS[method]) * args.seeds * args.steps
        sb3 = run_sb3(configs(method, args.seeds, args.steps, "sb3"), args.workers)
        batched, sizes = run_batched(configs(method, args.seeds, args.steps, "batched"), args.workers)
        print(f"{method}: {len(CELLS[method])} cells x {args.seeds} seeds x {args.steps:,} steps = {steps:,} steps, "
              f"{args.workers} workers; batched groups {sizes}")
        print(f"  {'':8} {'steps/s wall':>14} {'(with start-up)':>17} {'steps/CPU-s':>13}")
        for name, (wall, wall_total, cpu) in (("sb3", sb3), ("batched", batched)):
            print(f"  {name:<8} {steps / wall:14,.0f} {steps / wall_total:17,.0f} {steps / cpu:13,.0f}"
                  f"   ({wall:.1f} s; {wall_total:.1f} s; {cpu:.1f} CPU-s)")
        print(f"  {'ratio':<8} {sb3[0] / batched[0]:13.1f}x {sb3[1] / batched[1]:16.1f}x {sb3[2] / batched[2]:12.1f}x"
              "   (target >= 5x)")
    print(f"uptime after:  {uptime()}")


def profile(args: argparse.Namespace) -> None:
    """CPU seconds per update of one group: rollout, update, evaluation (one stochastic evaluation)."""
    import torch

    from taskexp.agents.config import RunConfig
    from taskexp.trainers.batched import BatchedPPO, tune_malloc

    torch.set_num_threads(1)
    if not args.untuned_malloc:
        tune_malloc()
    print(f"uptime: {uptime()}; malloc {'glibc defaults' if args.untuned_malloc else 'tuned'}")
    for method in args.methods.split(","):
        for size in (int(s) for s in args.sizes.split(",")):
            cell = CELLS[method][0]
            group = BatchedPPO([RunConfig("planar-reach", method, seed=seed, steps=3_000, trainer="batched", **cell)
                                for seed in range(size)])
            group.train(group.collect_rollout())  # warm-up
            times = {"rollout": 0.0, "update": 0.0}
            faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
            for _ in range(args.updates):
                start = time.process_time()
                rollout = group.collect_rollout()
                middle = time.process_time()
                group.train(rollout)
                times["rollout"] += middle - start
                times["update"] += time.process_time() - middle
            faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults) / args.updates
            start = time.process_time()
            group.evaluate(10, False, list(range(size)))
            evaluation = time.process_time() - start
            per_update = {name: value / args.updates for name, value in times.items()}
            total = sum(per_update.values())
            steps = size * group.copies * group.horizon
            print(f"{method} S={size:3d}: {steps / total:9,.0f} steps/CPU-s   per update: rollout "
                  f"{per_update['rollout']:.3f} s ({per_update['rollout'] / total:4.0%}), update "
                  f"{per_update['update']:.3f} s ({per_update['update'] / total:4.0%}), {faults:8,.0f} page faults; "
                  f"one evaluation {evaluation:.3f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="seeds per cell")
    parser.add_argument("--steps", type=int, default=60_000, help="environment steps per run")
    parser.add_argument("--methods", default="taas,ppo", help="comma list of taas, ppo")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (cores)")
    parser.add_argument("--profile", action="store_true", help="split one group's time instead of comparing")
    parser.add_argument("--sizes", default="1,5,10,25,50", help="group sizes for --profile")
    parser.add_argument("--updates", type=int, default=3, help="timed updates per size for --profile")
    parser.add_argument("--untuned-malloc", action="store_true", help="--profile with glibc's malloc defaults")
    args = parser.parse_args()
    (profile if args.profile else compare)(args)


if __name__ == "__main__":
    main()
