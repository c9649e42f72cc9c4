"""Kinematics benchmark: warm (continuation) and cold (minimum-energy) solves per second on one
core, tip error against the slow SciPy reference solver, and the speed ratio to it.

    .venv/bin/python benchmarks/bench_kinematics.py [--walk 20000] [--cold 2000] [--reference 100]

The JIT compile time is measured apart, in a subprocess with an empty numba cache.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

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
    """Valid joints along a walk of uniform steps of <= 1 mm and <= 5 deg per joint."""
    q = robot.sample_joints(rng)
    walk = [q]
    limits = np.array([1e-3] * 3 + [math.radians(5)] * 3)
    for _ in range(steps):
        q = robot.clip(q + rng.uniform(-limits, limits))
        walk.append(q)
    return walk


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
    from reference_model import reference_solve

    robot = ctr_core.load_robot()
    rng = np.random.default_rng(args.seed)
    walk = random_walk(robot, rng, args.walk)
    result = robot.forward(walk[0])
    snaps = 0
    start = time.perf_counter()
    for q in walk[1:]:
        result = robot.forward(q, warm_start=result.base_torsion)
        snaps += result.snapped
    warm_rate = args.walk / (time.perf_counter() - start)

    configurations = [robot.sample_joints(rng) for _ in range(args.cold)]
    start = time.perf_counter()
    cold = [robot.forward(q) for q in configurations]
    cold_rate = args.cold / (time.perf_counter() - start)
    start = time.perf_counter()
    robot.forward_batch(np.array(configurations))
    batch_rate = args.cold / (time.perf_counter() - start)

    errors = []
    start = time.perf_counter()
    for q, fast in zip(configurations[: args.reference], cold):
        reference = reference_solve(robot.description, q, fast.base_torsion)
        errors.append(np.linalg.norm(reference.position - fast.position))
    reference_rate = args.reference / (time.perf_counter() - start)
    errors_um = np.array(errors) * 1e6

    figures = {
        "warm_solves_per_s": round(warm_rate, 1),
        "warm_snaps": int(snaps),
        "cold_solves_per_s": round(cold_rate, 1),
        "cold_batch_solves_per_s": round(batch_rate, 1),
        "reference_solves_per_s": round(reference_rate, 3),
        "median_tip_error_um": float(np.median(errors_um)),
        "max_tip_error_um": float(errors_um.max()),
        "warm_speedup_vs_reference": round(warm_rate / reference_rate, 1),
        "cold_speedup_vs_reference": round(cold_rate / reference_rate, 1),
        "jit_compile_s": round(compile_s, 1),
        "cached_import_and_first_call_s": round(cached_s, 2),
    }
    print(f"warm (continuation) solves/s : {warm_rate:10.0f}  ({args.walk} steps <= 1 mm, "
          f"5 deg; {snaps} snaps)")
    print(f"cold (minimum-energy) solves/s: {cold_rate:10.0f}  (batched: {batch_rate:.0f})")
    print(f"reference (SciPy) solves/s    : {reference_rate:10.2f}  (single branch polish)")
    print(f"tip error vs reference        : median {np.median(errors_um):.4f} um, "
          f"max {errors_um.max():.4f} um over {args.reference} configurations")
    print(f"speed ratio to reference      : warm x{warm_rate / reference_rate:.0f}, "
          f"cold x{cold_rate / reference_rate:.0f}")
    print(f"JIT compile (empty cache)     : {compile_s:.1f} s; cached import + first call "
          f"{cached_s:.2f} s")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
