"""Run a declarative experiment on Ray, and write the results page from its rows.

    .venv/bin/ctr-experiment run training/experiments/smoke.yaml [--address ADDR]
        [--max-concurrent N] [--seeds N] [--trials NAME ...] [--steps N] [--out DIR]
        [--results DIR]
    .venv/bin/ctr-experiment ship training/experiments/shipped.yaml TRIAL [--name NAME]
        [--results DIR] [--policies DIR] [--episodes N] [--regression-episodes N]
    .venv/bin/ctr-experiment report [--results DIR] [--page FILE]

``run`` runs every trial of the spec (``ctr_training.spec``: configs x training seeds, each
through train, fine-tune, select, export and its evaluations) as one Ray task, which declares
the spec's ``cpus_per_trial`` and gives torch as many threads. Without ``--address`` it starts
a local Ray instance sized to this machine (on 127.0.0.1); with it, it joins that cluster.
``--seeds N`` runs seeds 0..N-1 instead of the spec's, ``--trials`` some of its trials only
(a grid in pieces), ``--steps N`` trains every stage for N steps (a quick look, not the
spec's figures).

Trials write their run folders (checkpoints, logs, snapshots) under ``--out`` (default
``training/runs/experiments/<spec>``) on the node that runs them. What is kept comes back to
this driver through Ray as it is ready, and the driver writes it under ``--results``
(default: the spec's ``results:``, else ``training/results``): a row per (trial, stage,
evaluation) appended to ``runs.csv``, and per trial ``experiments/<spec>/<trial>/``: the
training curves (``*_eval.csv``), ``selection.json`` and the exported policy (``policy/``,
with its ``provenance``).

Running a spec again skips the trials whose rows are all in ``runs.csv`` (for the config hash
the trial trains with), and goes on with the others from where they were cut: finished
stages are skipped, a training stage resumes from its last checkpoint. Rows already in
``runs.csv`` are not written twice. Progress is printed as trials start, checkpoint, select
and finish.

``ship`` puts the seed of a trial that the declared rule picks (``ctr_training.release``: the
lowest selection error among the spec's seeds) into ctr_core's shipped policies and records
its ``release`` rows, the ones ``make test`` replays.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

from ctr_training import runs
from ctr_training.spec import Spec, SpecError, Trial, load_spec, trial_id

REPOSITORY = Path(__file__).resolve().parents[2]
RESULTS = REPOSITORY / "training" / "results"
SHIPPED_POLICIES = REPOSITORY / "src" / "ctr_core" / "ctr_core" / "policies"
QUEUE_WAIT_S = 5.0
EXPERIMENTS = "experiments"


def expected_stages(spec: Spec) -> set[tuple[str, str]]:
    """The (stage, eval seed) of the rows a finished trial has written last."""
    return {(evaluation.stage, str(seed)) for evaluation in spec.evaluations
            for seed in evaluation.seeds} | {("select", str(spec.selection_seed))}


def finished_trials(spec: Spec, rows: list[dict[str, str]], seeds: list[int],
                    steps: int | None) -> set[str]:
    """The trials of ``spec`` whose rows are all in ``rows``, for the config they train."""
    done = set()
    wanted = expected_stages(spec)
    for trial in spec.trials:
        for seed in seeds:
            name = trial_id(trial, seed)
            config_sha256 = trial.last.resolved(seed, steps).sha256()
            have = {(row["stage"], row["eval_seed"]) for row in rows
                    if row["experiment"] == spec.name and row["trial"] == name
                    and row["config_sha256"] == config_sha256}
            if wanted <= have:
                done.add(name)
    return done


class Recorder:
    """The driver's side: writes what trials send back, prints progress."""

    def __init__(self, spec: Spec, results: Path) -> None:
        self.spec = spec
        self.runs_file = results / "runs.csv"
        self.artifacts = results / EXPERIMENTS / spec.name
        runs.check_file(self.runs_file)
        self.rows = runs.read_rows(self.runs_file) if self.runs_file.exists() else []

    def handle(self, message: dict[str, Any]) -> None:
        trial, event = message["trial"], message["event"]
        folder = self.artifacts / trial
        if event == "row":
            self.record(trial, message["row"])
        elif event == "file":
            if message["text"] is not None:
                folder.mkdir(parents=True, exist_ok=True)
                (folder / message["name"]).write_text(message["text"])
        elif event == "policy":
            (folder / "policy").mkdir(parents=True, exist_ok=True)
            for name, data in message["files"].items():
                (folder / "policy" / name).write_bytes(data)
            print(f"[{trial}] exported to {self._shown(folder / 'policy')}", flush=True)
        elif event == "checkpoint":
            print(f"[{trial}] {message['stage']}: checkpoint at step {message['step']} of "
                  f"{message['of']}", flush=True)
        elif event == "started":
            print(f"[{trial}] {message['stage']}: started ({message['steps']} steps)",
                  flush=True)
        elif event == "resumed":
            print(f"[{trial}] {message['stage']}: resuming from its checkpoint", flush=True)
        elif event == "selected":
            print(f"[{trial}] select: snapshot at step {message['step']} "
                  f"({message['mean_error_mm']:.3f} mm on the selection episodes)", flush=True)

    def record(self, trial: str, row: dict[str, Any]) -> None:
        if row["stage"] not in ("train", "fine_tune"):
            row = dict(row, policy=self._shown(self.artifacts / trial / "policy"))
        text = {column: "" if row.get(column) is None else str(row[column])
                for column in runs.COLUMNS}
        if text in self.rows:
            return
        runs.append_row(row, self.runs_file)
        self.rows.append(text)
        figure = (f"{float(row['mean_error_mm']):.3f} mm" if row.get("mean_error_mm") is not None
                  else f"{row['steps_per_s']} steps/s")
        print(f"[{trial}] {row['stage']}: row recorded ({figure})", flush=True)

    @staticmethod
    def _shown(path: Path) -> str:
        try:
            return str(path.resolve().relative_to(REPOSITORY))
        except ValueError:
            return str(path)


# Ray resolves a node address of 127.0.0.1 to the machine's external one, and its servers
# then listen on every interface, unless this is off (it is named for the platforms where it
# is off by default): a local instance, or a driver joining a head on loopback, stays there.
LOOPBACK_ONLY = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
LOOPBACK_HOSTS = ("127.0.0.1", "localhost")


def _start_ray(address: str | None):
    if address is None or address.rpartition(":")[0] in LOOPBACK_HOSTS:
        os.environ.update(LOOPBACK_ONLY)
    import ray

    if address is None:
        # A new local instance (not a cluster this machine may have started before), on
        # loopback only, with this machine's CPUs.
        ray.init(address="local", num_cpus=os.cpu_count(), include_dashboard=False,
                 _node_ip_address="127.0.0.1", log_to_driver=False)
    else:
        ray.init(address=address, log_to_driver=False)
    return ray


def _trial_task(spec: Spec, trial: Trial, seed: int, folder: str, steps: int | None,
                queue) -> dict[str, Any]:
    """A trial as a Ray task: stage by stage, everything kept sent back through ``queue``."""
    import torch

    from ctr_training.trial import run_trial

    threads = spec.cpus_per_trial
    torch.set_num_threads(threads)
    os.chdir(REPOSITORY)
    name = trial_id(trial, seed)

    def report(message: dict[str, Any]) -> None:
        queue.put({**message, "trial": name})

    return run_trial(spec, trial, seed, Path(folder), steps, threads, report)


def results_folder(spec: Spec, option: Path | None) -> Path:
    """Where a spec's rows and artifacts go: ``--results``, else the spec's ``results:``
    (the smoke spec keeps its check's rows out of the committed record), else
    ``training/results``."""
    return (option or spec.results or RESULTS).resolve()


def run(args: argparse.Namespace) -> int:
    spec = load_spec(args.spec)
    seeds = list(range(args.seeds)) if args.seeds else list(spec.seeds)
    results = results_folder(spec, args.results)
    out = (args.out or REPOSITORY / "training" / "runs" / EXPERIMENTS / spec.name).resolve()
    recorder = Recorder(spec, results)
    done = finished_trials(spec, recorder.rows, seeds, args.steps)
    chosen = set(args.trials or [trial.name for trial in spec.trials])
    unknown = sorted(chosen - {trial.name for trial in spec.trials})
    if unknown:
        raise SpecError(f"{spec.path}: no trial named {unknown}; its trials: "
                        f"{[trial.name for trial in spec.trials]}")
    todo = [(trial, seed) for trial in spec.trials for seed in seeds
            if trial.name in chosen and trial_id(trial, seed) not in done]
    for name in sorted(done):
        print(f"[{name}] done: its rows are in {recorder._shown(recorder.runs_file)}; skipped")
    if not todo:
        print("every trial is done")
        return 0
    started = time.monotonic()
    ray = _start_ray(args.address)
    from ray.util.queue import Empty, Queue

    print(f"ray: {ray.cluster_resources().get('CPU', 0):.0f} CPUs "
          f"({'local instance' if args.address is None else args.address}), "
          f"{time.monotonic() - started:.1f} s to start; {len(todo)} trial(s), "
          f"{spec.cpus_per_trial} CPU(s) each", flush=True)
    queue = Queue(actor_options={"num_cpus": 0})
    task = ray.remote(_trial_task).options(num_cpus=spec.cpus_per_trial, max_retries=0)
    limit = args.max_concurrent or len(todo)
    pending: dict[Any, str] = {}
    failed = []

    def drain() -> None:
        while True:
            try:
                recorder.handle(queue.get_nowait())
            except Empty:
                return

    try:
        while todo or pending:
            while todo and len(pending) < limit:
                trial, seed = todo.pop(0)
                folder = out / trial_id(trial, seed)
                pending[task.remote(spec, trial, seed, str(folder), args.steps, queue)] = \
                    trial_id(trial, seed)
            # Block on the queue, not on the tasks: a row is written as soon as it arrives, and
            # an idle driver makes one call per QUEUE_WAIT_S instead of several a second.
            try:
                recorder.handle(queue.get(block=True, timeout=QUEUE_WAIT_S))
            except Empty:
                pass
            drain()
            ready, _ = ray.wait(list(pending), num_returns=len(pending), timeout=0)
            for reference in ready:
                name = pending.pop(reference)
                try:
                    summary = ray.get(reference)
                except Exception as error:  # a failed trial: report it, go on with the rest
                    failed.append(name)
                    print(f"[{name}] failed: {error}", file=sys.stderr, flush=True)
                    continue
                drain()
                print(f"[{name}] finished in {summary['wall_s']:.0f} s (snapshot at step "
                      f"{summary['snapshot_step']})", flush=True)
    finally:
        drain()
        ray.shutdown()
    if failed:
        print(f"{len(failed)} trial(s) failed: {', '.join(failed)}; run the spec again to "
              f"go on from where they stopped", file=sys.stderr)
        return 1
    print(f"all trials done in {time.monotonic() - started:.0f} s; rows in "
          f"{recorder._shown(recorder.runs_file)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    run_parser = commands.add_parser("run", help="run a spec's trials")
    run_parser.add_argument("spec", type=Path, help="training/experiments/NAME.yaml")
    run_parser.add_argument("--address", help="join this Ray cluster (ray start --head's "
                            "address, e.g. 192.168.1.10:6379) instead of a local instance")
    run_parser.add_argument("--max-concurrent", type=int, metavar="N",
                            help="at most N trials at once (default: as many as fit)")
    run_parser.add_argument("--seeds", type=int, metavar="N",
                            help="training seeds 0..N-1 instead of the spec's")
    run_parser.add_argument("--trials", nargs="+", metavar="NAME",
                            help="run only these trials of the spec (default: all)")
    run_parser.add_argument("--steps", type=int, metavar="N",
                            help="train every stage for N steps instead of the spec's")
    run_parser.add_argument("--out", type=Path, help="run folders (default: "
                            "training/runs/experiments/<spec>)")
    run_parser.add_argument("--results", type=Path,
                            help="where runs.csv and the trials' artifacts go "
                                 "(default: the spec's results:, else training/results)")
    ship_parser = commands.add_parser(
        "ship", help="ship the seed of a trial that the selection rule picks, with its "
                     "release rows")
    ship_parser.add_argument("spec", type=Path, help="training/experiments/NAME.yaml")
    ship_parser.add_argument("trial", help="the spec's trial (e.g. ego_decay)")
    ship_parser.add_argument("--name", help="the shipped policy's name (default: the trial's)")
    ship_parser.add_argument("--results", type=Path,
                             help="runs.csv and experiments/ (default: the spec's "
                                  "results:, else training/results)")
    ship_parser.add_argument("--policies", type=Path,
                             help="the shipped policies' folder (default: "
                                  "src/ctr_core/ctr_core/policies)")
    ship_parser.add_argument("--episodes", type=int, default=1000,
                             help="Table II episodes of the release row (default: 1000)")
    ship_parser.add_argument("--regression-episodes", type=int, default=100,
                             help="episodes of the regression row make test replays "
                                  "(default: 100)")
    report_parser = commands.add_parser("report", help="write the results page")
    report_parser.add_argument("--results", type=Path,
                               help="runs.csv and experiments/ (default: training/results)")
    report_parser.add_argument("--page", type=Path,
                               help="the page (default: RESULTS/README.md)")
    return parser


def ship_command(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from ctr_training.release import ShipError, ship

    for option in ("episodes", "regression_episodes"):
        if getattr(args, option) <= 0:
            parser.error(f"--{option.replace('_', '-')} must be positive")
    try:
        ship(args.spec, args.trial, results_folder(load_spec(args.spec), args.results),
             (args.policies or SHIPPED_POLICIES).resolve(), args.name, args.episodes,
             args.regression_episodes)
    except (SpecError, ShipError, runs.RunsFileError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "run":
        for option in ("max_concurrent", "seeds", "steps"):
            value = getattr(args, option)
            if value is not None and value <= 0:
                parser.error(f"--{option.replace('_', '-')} must be positive")
        try:
            return run(args)
        except (SpecError, runs.RunsFileError) as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
    if args.command == "ship":
        return ship_command(parser, args)
    from ctr_training.report import write_report

    results = (args.results or RESULTS).resolve()
    page = write_report(results, args.page or results / "README.md")
    print(f"wrote {page}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
