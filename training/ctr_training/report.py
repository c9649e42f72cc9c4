"""The results page, generated from the rows: ``ctr-experiment report`` writes
``training/results/README.md`` and its figures from ``runs.csv`` and the trials' training
curves (``experiments/<spec>/<trial>/*_eval.csv``).

Figures over training seeds are the mean with a 95 % percentile-bootstrap confidence interval
of that mean (10,000 resamples of the seeds, a fixed generator: the page is the same on every
run). The page's only hand-written text is :data:`PREFACE`; "What we tried" lists the
ablation configs from their own comments and settings, with their rows' figures.
"""

from __future__ import annotations

import re
from collections import defaultdict
from pathlib import Path
from typing import Iterable

import numpy as np

from ctr_core.evaluation import read_eval_log
from ctr_training import runs
from ctr_training.config import load_config
from ctr_training.release import chosen_selection

REPOSITORY = Path(__file__).resolve().parents[2]
ABLATIONS = REPOSITORY / "training" / "configs" / "ablations"
PAPER_CONFIGS = REPOSITORY / "training" / "configs" / "paper"
FIGURES = "figures"
BOOTSTRAP_RESAMPLES = 10_000

PREFACE = """\
Every figure on this page is computed from the rows of [`runs.csv`](runs.csv) (one row per
trial, stage and evaluation, each with its commit, config hash, actor hash and seeds) and the
trials' training curves under [`experiments/`](experiments). Regenerate it with
`.venv/bin/ctr-experiment report`; rerun what it reports with
`.venv/bin/ctr-experiment run training/experiments/<spec>.yaml`.

Protocols. *Table II*: 1000 episodes, each from uniformly sampled valid joints to a goal
from uniformly sampled valid joints, up to 150 steps or until the measured tip is within
1 mm (the paper's "randomly sampled joint configurations and desired goals at each
episode"); goals and starts from one random stream of the evaluation seed, sensor noise from
another, so every policy and noise setting meets the same goals. Error and success are on
the true tip; under noise the success on the measured tip is given beside it. *Paths*: the
goal moves to the next point of the paper's line or circle every 20 steps, after 150 steps
on the first point, with no success feedback; the figure is the mean true-tip error at the
end of each point's 20 steps.
"""

# The paper's Table II (mean error in mm, the variance column as printed, success rate).
PAPER_TABLE_II = {
    ("proprio", "constant"): (2.43, 0.09, 0.85), ("proprio", "linear"): (3.31, 0.15, 0.87),
    ("proprio", "decay"): (3.16, 0.12, 0.80), ("ego", "constant"): (1.97, 0.05, 0.87),
    ("ego", "linear"): (3.38, 0.15, 0.89), ("ego", "decay"): (1.29, 0.03, 0.93),
}
PAPER_CIRCLE_NOISY_MM = {"ego_decay_robust": 1.37, "ego_decay": 1.56}
PAPER_LINE_MM = 0.58
# The targets the shipped recipe is held to (Table II seed 0, random starts; noisy circle).
TARGET_TABLE2_MM, TARGET_TABLE2_SUCCESS, TARGET_CIRCLE_NOISY_MM = 1.0, 0.95, 1.2


def bootstrap_interval(values: Iterable[float], seed: int = 0) -> tuple[float, float, float]:
    """(mean, low, high): the mean of ``values`` and the 95 % percentile-bootstrap interval
    of the mean; a single value is its own interval."""
    values = np.asarray(list(values), dtype=float)
    if values.size == 0:
        raise ValueError("no values")
    mean = float(values.mean())
    if values.size == 1:
        return mean, mean, mean
    rng = np.random.default_rng(seed)
    means = values[rng.integers(0, values.size, (BOOTSTRAP_RESAMPLES, values.size))].mean(1)
    low, high = np.percentile(means, [2.5, 97.5])
    return mean, float(low), float(high)


def over_seeds(values: list[float], digits: int = 2) -> str:
    """``mean [low, high] (n=K)``, or ``-`` for no values."""
    if not values:
        return "-"
    mean, low, high = bootstrap_interval(values)
    if len(values) == 1:
        return f"{mean:.{digits}f} (n=1)"
    return f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}] (n={len(values)})"


def trial_group(trial: str) -> str:
    """A trial's name without its seed (``ego_decay-seed2`` -> ``ego_decay``)."""
    return re.sub(r"-seed\d+$", "", trial)


class Rows:
    """The rows of a runs file, looked up by experiment, trial group and stage; a trial
    evaluated twice the same way (stage, seed, noise, protocol, episodes) counts once, with
    its latest row."""

    def __init__(self, rows: list[dict[str, str]]) -> None:
        latest: dict[tuple, dict[str, str]] = {}
        for row in rows:
            latest[tuple(row[key] for key in ("experiment", "trial", "stage", "eval_seed",
                                              "noise", "protocol", "episodes"))] = row
        self.rows = list(latest.values())

    def select(self, experiment: str, group: str | None = None, stage: str | None = None
               ) -> list[dict[str, str]]:
        return [row for row in self.rows if row["experiment"] == experiment
                and (group is None or trial_group(row["trial"]) == group)
                and (stage is None or row["stage"] == stage)]

    def values(self, experiment: str, group: str, stage: str, column: str) -> list[float]:
        return [float(row[column]) for row in self.select(experiment, group, stage)
                if row[column] != ""]

    @property
    def experiments(self) -> list[str]:
        return sorted({row["experiment"] for row in self.rows})


def _table(header: list[str], body: list[list[str]]) -> list[str]:
    return (["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            + ["| " + " | ".join(cells) + " |" for cells in body])


def paper_budget() -> str:
    """The paper configs' training budget in words, as their files set it."""
    budgets = {(config.total_steps, config.algo["n_envs"])
               for config in map(load_config, sorted(PAPER_CONFIGS.glob("*.yaml")))}
    if len(budgets) != 1:
        return "its own number of env steps"
    steps, envs = budgets.pop()
    return f"{steps:,} env steps in all, from {envs} envs"


def table_ii_section(rows: Rows) -> list[str]:
    lines = ["## Table II: representation x curriculum (experiment `paper`)", "",
             f"Each trial trains a `training/configs/paper/` config for {paper_budget()} "
             "(the paper ran 19 parallel workers), and is evaluated on Table II's 1000 "
             "episodes of seed 0. The paper's variance column "
             "is given as printed: beside a mean of 1.29 mm with 7 % failures it cannot be "
             "in mm² and reads as cm²; this project's variance, in mm², is in its own "
             "column, not set beside it. The authors' public model code sets each tube's twist "
             "rate at the base to zero instead of solving for it from the free-end condition, so "
             "its tips are not equilibria of the tubes; figures on this project's solved model "
             "([docs/model.md](../../docs/model.md)) are not a like-for-like comparison with "
             "the paper's.", ""]
    body = []
    for (representation, curriculum), paper in PAPER_TABLE_II.items():
        group = f"{representation}_{curriculum}"
        body.append([representation, curriculum,
                     over_seeds(rows.values("paper", group, "table2", "mean_error_mm")),
                     over_seeds(rows.values("paper", group, "table2", "success_rate"), 3),
                     over_seeds(rows.values("paper", group, "table2", "variance_mm2"), 1),
                     f"{paper[0]:.2f}", f"{paper[1]:.2f}", f"{paper[2]:.2f}"])
    lines += _table(["joints", "curriculum", "error (mm)", "success (true tip)",
                     "variance (mm²)", "paper error (mm)", "paper var (as printed)",
                     "paper success"], body)
    lines += ["", "Mean [95 % CI] over training seeds (n); `-`: no rows yet.", ""]
    return lines


def robust_section(rows: Rows) -> list[str]:
    lines = ["## Robust against non-robust under the paper's sensor noise (experiment "
             "`paper`)", ""]
    body = []
    for group in ("ego_decay_robust", "ego_decay"):
        body.append([group,
                     over_seeds(rows.values("paper", group, "circle_noisy", "mean_error_mm")),
                     f"{PAPER_CIRCLE_NOISY_MM[group]:.2f}",
                     over_seeds(rows.values("paper", group, "table2_noisy", "mean_error_mm")),
                     over_seeds(rows.values("paper", group, "table2_noisy", "success_rate"), 3),
                     over_seeds(rows.values("paper", group, "table2_noisy",
                                            "measured_success_rate"), 3)])
    lines += _table(["policy", "noisy circle (mm)", "paper (mm)", "noisy Table II error (mm)",
                     "success (true tip)", "success (measured tip)"], body)
    line = rows.values("paper", "ego_decay", "line", "mean_error_mm")
    lines += ["", f"Line, noise-free, `ego_decay`: {over_seeds(line)} mm (paper: "
              f"{PAPER_LINE_MM:.2f} mm).", ""]
    return lines


# Each trial's figures, one per column: (stage, runs.csv column, digits, title).
TRIAL_COLUMNS = (
    ("select", "mean_error_mm", 3, "selection error (mm)"),
    ("table2", "mean_error_mm", 3, "Table II error (mm)"),
    ("table2", "median_error_mm", 3, "Table II median error (mm)"),
    ("table2", "success_rate", 3, "Table II success"),
    ("table2_noisy", "mean_error_mm", 3, "noisy Table II error (mm)"),
    ("table2_noisy", "success_rate", 3, "noisy Table II success (true tip)"),
    ("line", "mean_error_mm", 3, "line (mm)"),
    ("circle", "mean_error_mm", 3, "circle (mm)"),
    ("circle_noisy", "mean_error_mm", 3, "noisy circle (mm)"),
)


def trial_cells(rows: Rows, experiment: str, trial: str) -> list[str]:
    """One trial's row of figures (:data:`TRIAL_COLUMNS`), ``-`` where it has none."""
    cells = [trial]
    for stage, column, digits, _ in TRIAL_COLUMNS:
        found = [row[column] for row in rows.rows if row["experiment"] == experiment
                 and row["trial"] == trial and row["stage"] == stage and row[column]]
        cells.append(f"{float(found[-1]):.{digits}f}" if found else "-")
    return cells


def paper_trials_section(rows: Rows) -> list[str]:
    """Every seed of experiment ``paper`` on its own: the spread behind the means above."""
    trials = sorted({row["trial"] for row in rows.select("paper")})
    if not trials:
        return []
    lines = ["## Every trial of experiment `paper`", "",
             "Each seed's own figures, on the protocols above; the selection error is the "
             "exported snapshot's, on the selection episodes (seed 1000).", ""]
    lines += _table(["trial"] + [title for *_, title in TRIAL_COLUMNS],
                    [trial_cells(rows, "paper", trial) for trial in trials])
    return lines + [""]


def shipped_section(rows: Rows) -> list[str]:
    lines = ["## The shipped recipe (experiment `shipped`)", "",
             "Each trial trains its `training/configs/shipped/` source config, fine-tunes it, "
             "and exports the fine-tune's snapshot with the lowest mean error on the "
             "selection episodes (seed 1000). The seed a policy ships from is the one with "
             "the lowest selection figure; the report seeds do not choose. `ctr-experiment ship "
             "training/experiments/shipped.yaml TRIAL` ships that seed once every seed the "
             "spec declares has its rows.", ""]
    groups = sorted({trial_group(row["trial"]) for row in rows.select("shipped")})
    if not groups:
        return lines + ["No rows yet.", ""]
    body = []
    for group in groups:
        body += [trial_cells(rows, "shipped", trial)
                 for trial in sorted({row["trial"] for row in rows.select("shipped", group)})]
        body.append([f"**{group}** over seeds"] + [
            over_seeds(rows.values("shipped", group, stage, column), digits)
            for stage, column, digits, _ in TRIAL_COLUMNS])
    lines += _table(["trial"] + [title for *_, title in TRIAL_COLUMNS], body)
    lines += [""] + shipped_choice(rows, groups) + [""]
    return lines


def shipped_choice(rows: Rows, groups: list[str]) -> list[str]:
    """Which seed each shipped policy comes from by the declared rule, and the targets."""
    lines = []
    for group in groups:
        selected = rows.select("shipped", group, "select")
        if not selected:
            continue
        chosen = chosen_selection(selected)
        verdicts = []
        table2 = [row for row in rows.select("shipped", group, "table2")
                  if row["trial"] == chosen["trial"] and row["eval_seed"] == "0"]
        if table2 and group == "ego_decay":
            error, success = float(table2[0]["mean_error_mm"]), float(table2[0]["success_rate"])
            met = error <= TARGET_TABLE2_MM and success >= TARGET_TABLE2_SUCCESS
            verdicts.append(f"Table II seed 0: {error:.3f} mm, {success:.3f} against ≤ "
                            f"{TARGET_TABLE2_MM} mm and ≥ {TARGET_TABLE2_SUCCESS}: "
                            f"{'met' if met else 'not met'}")
        circle = [row for row in rows.select("shipped", group, "circle_noisy")
                  if row["trial"] == chosen["trial"]]
        if circle and group == "ego_decay_robust":
            error = float(circle[0]["mean_error_mm"])
            verdicts.append(f"noisy circle: {error:.3f} mm against ≤ {TARGET_CIRCLE_NOISY_MM}"
                            f" mm: {'met' if error <= TARGET_CIRCLE_NOISY_MM else 'not met'}")
        seeds = len({row["trial"] for row in selected})
        lines.append(f"- `{group}`: of the {seeds} seed{'s' if seeds > 1 else ''} with rows, "
                     f"the rule picks `{chosen['trial']}` (selection "
                     f"{float(chosen['mean_error_mm']):.3f} mm, actor "
                     f"`{chosen['actor_sha256'][:12]}`)" + (
                         "; " + "; ".join(verdicts) if verdicts else "") + ".")
    return lines


def release_section(rows: Rows) -> list[str]:
    released = rows.select("release", stage="table2")
    lines = ["## The policies in ctr_core (experiment `release`)", "",
             "The actors shipped as `ctr_core/policies/<name>` and the model-based baseline "
             "(`--controller jacobian`), on Table II's protocol; each row's actor and config "
             "hashes trace it to its training.", ""]
    if not released:
        return lines + ["No rows yet.", ""]
    body = [[row["trial"], row["noise"], f"{float(row['mean_error_mm']):.3f}",
             f"{float(row['median_error_mm']):.3f}", f"{float(row['variance_mm2']):.2f}",
             f"{float(row['success_rate']):.3f}",
             f"{float(row['measured_success_rate']):.3f}", row["episodes"], row["eval_seed"],
             f"`{row['actor_sha256'][:12]}`" if row["actor_sha256"] else "-",
             f"`{row['config_sha256'][:12]}`" if row["config_sha256"] else "-",
             f"`{row['commit'][:10]}`"] for row in released]
    lines += _table(["policy", "noise", "error (mm)", "median (mm)", "variance (mm²)",
                     "success (true tip)",
                     "success (measured tip)", "episodes", "seed", "actor", "config",
                     "commit"], body)
    return lines + [""]


def curves_section(results: Path, experiments: list[str], page: Path) -> list[str]:
    """Figs. 4-5 style: mean final error (solid) and success rate (dashed; dotted at the
    tolerance in force) against training step, the mean over seeds with a band from the
    lowest to the highest seed."""
    lines = ["## Training curves", ""]
    drawn = False
    for experiment in experiments:
        folder = results / runs_experiments() / experiment
        curves = defaultdict(list)
        for path in sorted(folder.glob("*/train_eval.csv")):
            curves[trial_group(path.parent.name)].append(read_eval_log(path))
        if not curves:
            continue
        figure = page.parent / FIGURES / f"{experiment}_curves.png"
        plot_curves(curves, figure, experiment)
        lines += [f"![{experiment} training curves]({figure.relative_to(page.parent)})",
                  "", f"Experiment `{experiment}`, the first training stage of each trial "
                  "(the periodic evaluations of its config: error solid, success at 1 mm dashed "
                  "and at the curriculum's tolerance in force dotted; mean over seeds, band "
                  "from the lowest to the highest).", ""]
        drawn = True
    return lines if drawn else lines + ["No curves yet.", ""]


def runs_experiments() -> str:
    from ctr_training.experiment import EXPERIMENTS

    return EXPERIMENTS


def plot_curves(curves: dict[str, list[dict[int, dict[str, float]]]], path: Path,
                title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, error_axes = plt.subplots(figsize=(8, 4.5))
    success_axes = error_axes.twinx()
    for index, (group, seeds) in enumerate(sorted(curves.items())):
        steps = sorted(set.intersection(*(set(curve) for curve in seeds)))
        if not steps:
            continue
        color = f"C{index}"
        columns = [(error_axes, "mean_error_mm", "-"), (success_axes, "success_rate", "--")]
        if all("success_rate_at_tolerance" in curve[step] for curve in seeds for step in steps):
            columns.append((success_axes, "success_rate_at_tolerance", ":"))
        for axes, column, style in columns:
            values = np.array([[curve[step][column] for step in steps] for curve in seeds])
            axes.plot(steps, values.mean(0), style, color=color,
                      label=f"{group} (n={len(seeds)})" if column == "mean_error_mm" else None)
            axes.fill_between(steps, values.min(0), values.max(0), color=color, alpha=0.15)
    error_axes.set_xlabel("training step")
    error_axes.set_ylabel("mean error (mm), solid")
    error_axes.set_yscale("log")
    success_axes.set_ylabel("success at 1 mm, dashed; at the tolerance in force, dotted")
    success_axes.set_ylim(0, 1)
    error_axes.legend(loc="upper right", fontsize="small")
    error_axes.set_title(title)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)


def ablations_section(rows: Rows) -> list[str]:
    """What was tried: each ablation config, its first comment line, what it sets, and its
    rows (experiment ``ablations``, trial group = the config's name) where there are any."""
    lines = ["## What we tried", "",
             "The configs under `training/configs/ablations/`, each a few settings over its "
             "base; figures where the experiment `ablations` has rows for it.", ""]
    for path in sorted(ABLATIONS.glob("*.yaml")):
        text = path.read_text().splitlines()
        comment = ablation_summary(text)
        settings = [line.strip() for line in text
                    if line.strip() and not line.startswith("#")]
        errors = rows.values("ablations", path.stem, "table2", "mean_error_mm")
        figure = f" Table II {over_seeds(errors)} mm." if errors else ""
        lines.append(f"- `{path.stem}`: {comment} (`{'`; `'.join(settings)}`).{figure}")
    return lines + [""]


def ablation_summary(lines: list[str]) -> str:
    """The first sentence of a config's leading comment (what it tries)."""
    words = []
    for line in lines:
        if not line.startswith("#") or line.lstrip("# ").startswith(("Why", "ctr-train")):
            break
        words.append(line.lstrip("#").strip())
    text = " ".join(word for word in words if word)
    match = re.match(r"(.+?(?<!i\.e)(?<!e\.g)\.)(\s|$)", text)  # "i.e." ends no sentence
    return (match.group(1) if match else text).rstrip(".:") + "."


def generic_section(rows: Rows, experiment: str) -> list[str]:
    """Any other experiment (a smoke run, a user's spec): every trial group and stage."""
    lines = [f"## Experiment `{experiment}`", ""]
    body = []
    stages = sorted({(trial_group(row["trial"]), row["stage"], row["noise"], row["protocol"])
                     for row in rows.select(experiment)})
    for group, stage, noise, protocol in stages:
        selected = [row for row in rows.select(experiment, group, stage)
                    if (row["noise"], row["protocol"]) == (noise, protocol)]
        errors = [float(row["mean_error_mm"]) for row in selected if row["mean_error_mm"]]
        successes = [float(row["success_rate"]) for row in selected if row["success_rate"]]
        speeds = [float(row["steps_per_s"]) for row in selected if row["steps_per_s"]]
        body.append([group, stage, noise or "-", protocol, over_seeds(errors, 3),
                     over_seeds(successes, 3), over_seeds(speeds, 1)])
    lines += _table(["trial", "stage", "noise", "protocol", "error (mm)", "success",
                     "steps/s"], body)
    return lines + [""]


def render(results: Path, page: Path) -> str:
    """The page's markdown (and, as a side effect, its figures under ``page``'s folder)."""
    runs_file = results / "runs.csv"
    rows = Rows(runs.read_rows(runs_file) if runs_file.exists() else [])
    lines = ["# Results", "", PREFACE.rstrip(), ""]
    lines += table_ii_section(rows)
    lines += robust_section(rows)
    lines += paper_trials_section(rows)
    lines += shipped_section(rows)
    lines += release_section(rows)
    others = [name for name in rows.experiments
              if name not in ("paper", "shipped", "release", "ablations")]
    for experiment in others:
        lines += generic_section(rows, experiment)
    lines += curves_section(results, rows.experiments, page)
    lines += ablations_section(rows)
    counts = defaultdict(int)
    for row in rows.rows:
        counts[row["experiment"]] += 1
    lines += ["## Rows", "", ", ".join(f"`{name}`: {count}" for name, count in
                                       sorted(counts.items())) or "none", ""]
    return "\n".join(lines)


def write_report(results: Path, page: Path) -> Path:
    page.parent.mkdir(parents=True, exist_ok=True)
    page.write_text(render(results, page))
    return page
