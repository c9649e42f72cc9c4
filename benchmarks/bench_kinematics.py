"""Kinematics benchmark: warm (continuation) and cold (minimum-energy) solves per second on one
core, tip error against the slow SciPy reference solver, and the speed ratio to it.

    .venv/bin/python benchmarks/bench_kinematics.py [--walk 20000] [--cold 2000] [--reference 100]

The JIT compile time is measured apart, in a subprocess with an empty numba cache.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

FIRST_CALL = (
    "import time; t = time.perf_counter(); import ctr_core; r = ctr_core.load_robot();"
    " r.forward(r.home_joints); r.forward(r.home_joints, warm_start=[0.0, 0.0, 0.0]);"
    " print(time.perf_counter() - t)"
)


def first_call_seconds(cache_dir: str | None) -> float:
    """Import plus first cold and warm solve in a fresh interpreter."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    output = subprocess.run([sys.executable, "-c", FIRST_CALL], env=env, check=True,
                            capture_output=True, text=True).stdout
    return float(output.strip().splitlines()[-1])


def random_walk(robot, rng: np.random.Generator, steps: int) -> list[np.ndarray]:
    """Valid joints along a walk of uniform steps of at most one substep's increment per joint
    (1 mm, 5 deg)."""
    from ctr_core.simulation import StepLimits

    q = robot.sample_joints(rng)
    walk = [q]
    limits = StepLimits().increment_bound
    for _ in range(steps):
        q = robot.clip(q + rng.uniform(-limits, limits))
        walk.append(q)
    return walk


def solve_rates(robot, rng: np.random.Generator, walk_steps: int, cold: int,
                reference: int) -> dict:
    """Warm (continuation along a random walk), cold and batched solves per second, and the
    tip error and speed of the SciPy reference on ``reference`` of the cold configurations."""
    from ctr_core.reference import reference_solve

    walk = random_walk(robot, rng, walk_steps)
    result = robot.forward(walk[0])
    snaps = 0
    start = time.perf_counter()
    for q in walk[1:]:
        result = robot.forward(q, warm_start=result.base_torsion)
        snaps += result.snapped
    warm_rate = walk_steps / (time.perf_counter() - start)
    configurations = [robot.sample_joints(rng) for _ in range(cold)]
    start = time.perf_counter()
    solved = [robot.forward(q) for q in configurations]
    cold_rate = cold / (time.perf_counter() - start)
    start = time.perf_counter()
    robot.forward_batch(np.array(configurations))
    batch_rate = cold / (time.perf_counter() - start)
    errors = []
    start = time.perf_counter()
    for q, fast in zip(configurations[:reference], solved):
        exact = reference_solve(robot.description, q, fast.base_torsion)
        errors.append(np.linalg.norm(exact.position - fast.position))
    reference_rate = reference / (time.perf_counter() - start)
    errors_um = np.array(errors) * 1e6
    return {
        "warm_solves_per_s": round(warm_rate, 1),
        "warm_snaps": int(snaps),
        "cold_solves_per_s": round(cold_rate, 1),
        "cold_batch_solves_per_s": round(batch_rate, 1),
        "reference_solves_per_s": round(reference_rate, 3),
        "median_tip_error_um": float(np.median(errors_um)),
        "max_tip_error_um": float(errors_um.max()),
        "warm_speedup_vs_reference": round(warm_rate / reference_rate, 1),
        "cold_speedup_vs_reference": round(cold_rate / reference_rate, 1),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--walk", type=int, default=20000, help="warm solves (random walk)")
    parser.add_argument("--cold", type=int, default=2000, help="cold solves")
    parser.add_argument("--reference", type=int, default=100,
                        help="configurations solved by the reference too")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

    with tempfile.TemporaryDirectory() as empty_cache:
        compile_s = first_call_seconds(empty_cache)
    cached_s = first_call_seconds(None)

    import ctr_core

    figures = solve_rates(ctr_core.load_robot(), np.random.default_rng(args.seed), args.walk,
                          args.cold, args.reference)
    figures.update(jit_compile_s=round(compile_s, 1),
                   cached_import_and_first_call_s=round(cached_s, 2))
    print(f"warm (continuation) solves/s : {figures['warm_solves_per_s']:10.0f}  ({args.walk} "
          f"steps <= 1 mm, 5 deg; {figures['warm_snaps']} snaps)")
    print(f"cold (minimum-energy) solves/s: {figures['cold_solves_per_s']:10.0f}  (batched: "
          f"{figures['cold_batch_solves_per_s']:.0f})")
    print(f"reference (SciPy) solves/s    : {figures['reference_solves_per_s']:10.2f}  (single "
          "branch polish)")
    print(f"tip error vs reference        : median {figures['median_tip_error_um']:.4f} um, "
          f"max {figures['max_tip_error_um']:.4f} um over {args.reference} configurations")
    print(f"speed ratio to reference      : warm x{figures['warm_speedup_vs_reference']:.0f}, "
          f"cold x{figures['cold_speedup_vs_reference']:.0f}")
    print(f"JIT compile (empty cache)     : {compile_s:.1f} s; cached import + first call "
          f"{cached_s:.2f} s")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
