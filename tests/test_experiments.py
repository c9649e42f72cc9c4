"""Declarative experiments: specs, the smoke spec end to end through a local Ray instance,
resuming, provenance of rows and policies, and the results page generated from the rows (the
cluster path: test_experiments_cluster.py)."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from experiment_util import EXPERIMENTS, ROOT, SMOKE, experiment

from ctr_core.provenance import file_sha256
from ctr_training import report, runs
from ctr_training.experiment import RESULTS, expected_stages, results_folder
from ctr_training.spec import SpecError, load_spec, trial_id


@pytest.fixture(scope="module")
def smoke_results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The smoke spec run once through a local Ray instance."""
    folder = tmp_path_factory.mktemp("smoke")
    done = experiment("run", str(SMOKE), "--results", str(folder / "results"),
                      "--out", str(folder / "runs"))
    assert done.returncode == 0, done.stdout + done.stderr
    (folder / "first_run.log").write_text(done.stdout)
    return folder


def test_the_committed_specs_load_with_three_seeds_or_more() -> None:
    specs = {path.stem: load_spec(path) for path in EXPERIMENTS.glob("*.yaml")}
    assert set(specs) == {"paper", "shipped", "smoke"}
    for name in ("paper", "shipped"):
        assert len(specs[name].seeds) >= 3
        # Selection has its own seed, not one the report uses.
        report_seeds = {seed for evaluation in specs[name].evaluations
                        for seed in evaluation.seeds}
        assert specs[name].selection_seed not in report_seeds
    assert {trial.name for trial in specs["paper"].trials} == {
        f"{representation}_{curriculum}" for representation in ("ego", "proprio")
        for curriculum in ("constant", "linear", "decay")} | {"ego_decay_robust"}
    assert {trial.name for trial in specs["shipped"].trials} == {"ego_decay",
                                                                 "ego_decay_robust"}
    # The smoke spec goes through the shipped recipe's stages.
    assert all(trial.fine_tune is not None for trial in specs["smoke"].trials)
    for trial in specs["paper"].trials:
        assert trial.train.resolved(0).total_steps == 500_000


@pytest.mark.parametrize("text, message", [
    ("trials: []\n", "non-empty list"),
    ("trials: [{config: training/configs/paper/missing.yaml}]\n", "cannot read"),
    ("seeds: [0, 0]\ntrials: [{config: training/configs/paper/ego_decay.yaml}]\n", "twice"),
    ("trials: [{config: training/configs/paper/ego_decay.yaml}]\nsnapshot: 5\n",
     "unknown key"),
    ("trials: [{config: training/configs/paper/ego_decay.yaml, set: {env.nosie: paper}}]\n",
     "nosie"),
    ("trials: [{config: training/configs/paper/ego_decay.yaml}]\n"
     "evaluations: [{stage: select}]\n", "not train, fine_tune or select"),
    ("trials: [{config: training/configs/paper/ego_decay.yaml}]\n"
     "evaluations: [{stage: circle, path: square}]\n", "path must be"),
    ("trials: [{config: training/configs/paper/ego_decay.yaml}]\n"
     "evaluations: [{stage: circle, path: circle, episodes: 3}]\n", "do not apply"),
    ("trials: [{config: training/configs/paper/ego_decay.yaml}]\nresults: [a]\n",
     "results: expected a folder path"),
])
def test_a_malformed_spec_is_refused_with_the_key_named(tmp_path: Path, text: str,
                                                        message: str) -> None:
    path = tmp_path / "training" / "experiments" / "bad.yaml"
    path.parent.mkdir(parents=True)
    path.write_text(text)
    with pytest.raises(SpecError, match=message):
        load_spec(path, root=ROOT)


def test_the_smoke_spec_keeps_its_rows_out_of_the_committed_results(tmp_path: Path) -> None:
    smoke = load_spec(SMOKE)
    assert smoke.results == ROOT / "training" / "runs" / "experiments" / "smoke" / "results"
    ignored = subprocess.run(["git", "check-ignore", "-q", str(smoke.results / "runs.csv")],
                             cwd=ROOT)
    assert ignored.returncode == 0, "the smoke rows' folder must be git-ignored"
    # --results wins over the spec's folder, which wins over training/results.
    assert results_folder(smoke, tmp_path) == tmp_path.resolve()
    assert results_folder(smoke, None) == smoke.results
    assert results_folder(load_spec(EXPERIMENTS / "paper.yaml"), None) == RESULTS.resolve()


def test_a_spec_outside_the_repository_takes_config_paths_from_the_working_directory(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # A copy of a committed spec with other seeds, kept outside the tree.
    copy = tmp_path / "paper_seed1.yaml"
    copy.write_text(EXPERIMENTS.joinpath("paper.yaml").read_text().replace(
        "seeds: [0, 1, 2]", "seeds: [1]"))
    monkeypatch.chdir(ROOT)
    spec = load_spec(copy)
    assert spec.seeds == (1,)
    assert [trial.train.config for trial in spec.trials] == [
        trial.train.config for trial in load_spec(EXPERIMENTS / "paper.yaml").trials]
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SpecError, match="paper/ego_constant.yaml"):
        load_spec(copy)


def test_the_smoke_spec_runs_every_stage_and_writes_rows_with_provenance(
        smoke_results: Path) -> None:
    spec = load_spec(SMOKE)
    results = smoke_results / "results"
    rows = runs.read_rows(results / "runs.csv")
    log = (smoke_results / "first_run.log").read_text()
    for trial in spec.trials:
        for seed in spec.seeds:
            name = trial_id(trial, seed)
            for event in ("train: started", "train: checkpoint at step", "fine_tune: started",
                          "fine_tune: checkpoint at step", "select: snapshot at step",
                          "exported to", "finished in"):
                assert f"[{name}] {event}" in log, (name, event, log)
            mine = [row for row in rows if row["trial"] == name]
            stages = {(row["stage"], row["eval_seed"]) for row in mine}
            assert expected_stages(spec) <= stages
            assert {"train", "fine_tune"} <= {row["stage"] for row in mine}
            policy = results / "experiments" / "smoke" / name / "policy"
            metadata = json.loads((policy / "policy.json").read_text())
            provenance = metadata["provenance"]
            config_sha256 = trial.fine_tune.resolved(seed).sha256()
            assert provenance["config_sha256"] == config_sha256
            assert (provenance["experiment"], provenance["trial"]) == ("smoke", name)
            selection = json.loads((policy.parent / "selection.json").read_text())
            assert provenance["snapshot_step"] == selection["chosen_step"]
            assert provenance["selection"]["seed"] == spec.selection_seed
            assert provenance["selection"]["noise"] == "none"  # as the trial trained
            chosen = min(selection["candidates"],
                         key=lambda item: (item["mean_error_mm"], item["step"]))
            assert chosen["step"] == selection["chosen_step"]
            # Relative to the trial folder: the file reads the same where it was copied to.
            assert selection["chosen_folder"] == chosen["folder"] == \
                selection["chosen_summary"]["policy"] == \
                f"fine_tune/snapshots/{selection['chosen_step']:09d}"
            actor = file_sha256(policy / "actor.safetensors")
            for row in mine:
                assert len(row["commit"]) == 40 and row["dirty"] in ("True", "False")
                if row["stage"] == "train":
                    assert row["config_sha256"] == trial.train.resolved(seed).sha256()
                    assert float(row["steps_per_s"]) > 0
                else:
                    assert row["config_sha256"] == config_sha256
                if row["stage"] not in ("train", "fine_tune"):
                    assert row["actor_sha256"] == actor and row["train_seed"] == str(seed)
                    assert row["policy"].endswith(f"smoke/{name}/policy")
                assert float(row["wall_s"]) > 0, row  # every stage's time, measured
            table2 = [row for row in mine if row["stage"] == "table2"][0]
            assert table2["protocol"] == "random starts" and table2["episodes"] == "6"
            assert (policy.parent / "train_eval.csv").is_file()
            assert (policy.parent / "fine_tune_eval.csv").is_file()


def test_a_spec_run_again_skips_done_trials_and_resumes_a_cut_one(smoke_results: Path
                                                                  ) -> None:
    results, out = smoke_results / "results", smoke_results / "runs"
    again = experiment("run", str(SMOKE), "--results", str(results), "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert "every trial is done" in again.stdout
    rows_before = (results / "runs.csv").read_text()
    # Cut seed 1 after its training: its selection, policy and evaluations are gone, and
    # its evaluation rows were never written.
    cut = "ego_decay-seed1"
    for path in [out / cut / "selection.json", *sorted((out / cut / "evals").iterdir())]:
        path.unlink()
    for path in sorted((out / cut / "policy").iterdir()):
        path.unlink()
    (out / cut / "policy").rmdir()
    kept = [line for line in rows_before.splitlines(keepends=True)
            if f",{cut}," not in line or ",train," in line or ",fine_tune," in line]
    (results / "runs.csv").write_text("".join(kept))
    resumed = experiment("run", str(SMOKE), "--results", str(results), "--out", str(out))
    assert resumed.returncode == 0, resumed.stderr
    assert "[ego_decay-seed0] done" in resumed.stdout
    assert f"[{cut}] select: snapshot" in resumed.stdout
    assert "started" not in resumed.stdout  # neither training stage ran again

    # The same rows as the first time (but for the evaluations' wall time), none twice.
    def figures(text: str) -> list[tuple]:
        rows = csv.DictReader(text.splitlines())
        return sorted(tuple(value for key, value in row.items() if key != "wall_s")
                      for row in rows)

    assert figures((results / "runs.csv").read_text()) == figures(rows_before)


def _files(folder: Path) -> dict[str, bytes]:
    return {str(path.relative_to(folder)): path.read_bytes()
            for path in sorted(folder.rglob("*")) if path.is_file()}


@pytest.mark.parametrize("edit, message", [
    # Another experiment with a trial of the same name and seed, given the same --out.
    (lambda text: text.replace("name: smoke", "name: other"),
     "holds trial ego_decay-seed0 of experiment smoke, not ego_decay-seed0 of other"),
    # The same experiment, its source config changed since the run.
    (lambda text: text.replace("algo.learning_starts: 300", "algo.learning_starts: 301"),
     "holds a run of ego_decay_source .*not of ego_decay_source as this trial trains it"),
    # The same runs, selected otherwise.
    (lambda text: text.replace("episodes: 4}", "episodes: 5}"),
     "selected on 4 episodes of seed 1000, the spec selects on 5"),
])
def test_a_trial_folder_holding_other_work_is_refused_and_left_as_it_was(
        smoke_results: Path, tmp_path: Path, edit, message: str) -> None:
    from ctr_training.trial import TrialFolderError, run_trial

    folder = tmp_path / "ego_decay-seed0"
    shutil.copytree(smoke_results / "runs" / "ego_decay-seed0", folder)
    before = _files(folder)
    copy = tmp_path / "training" / "experiments" / "smoke.yaml"
    copy.parent.mkdir(parents=True)
    copy.write_text(edit(SMOKE.read_text()))
    spec = load_spec(copy, root=ROOT)
    reported = []
    with pytest.raises(TrialFolderError, match=message):
        run_trial(spec, spec.trials[0], 0, folder, None, 1, reported.append)
    assert reported == []  # no row, curve or policy passed off as this trial's
    assert _files(folder) == before


def test_the_report_is_generated_from_the_rows(smoke_results: Path, tmp_path: Path) -> None:
    page = tmp_path / "README.md"
    report.write_report(smoke_results / "results", page)
    text = page.read_text()
    assert "## Experiment `smoke`" in text and "(n=2)" in text
    assert (tmp_path / "figures" / "smoke_curves.png").stat().st_size > 0
    # Every figure of the smoke table comes from the rows: a changed row changes the page.
    rows = runs.read_rows(smoke_results / "results" / "runs.csv")
    errors = [float(row["mean_error_mm"]) for row in rows if row["stage"] == "table2"]
    assert f"{sum(errors) / len(errors):.3f}" in text


def test_ship_takes_the_seed_the_rule_picks_and_replaces_only_that_policys_release_rows(
        smoke_results: Path, tmp_path: Path) -> None:
    from ctr_training.evaluate import evaluate

    results, policies = tmp_path / "results", tmp_path / "policies"
    shutil.copytree(smoke_results / "results", results)
    runs_file = results / "runs.csv"
    rows = runs.read_rows(runs_file)
    selections = [row for row in rows if row["stage"] == "select"]
    assert len(selections) == 2
    chosen = min(selections, key=lambda row: float(row["mean_error_mm"]))
    # An older release of the same name, and another policy's release row, are there.
    template = next(row for row in rows if row["stage"] == "table2")
    for trial in ("ego_decay", "jacobian"):
        runs.append_row(dict(template, experiment="release", trial=trial, actor_sha256="0" * 64,
                             mean_error_mm="9.9"), runs_file)
    before = runs.read_rows(runs_file)
    command = ("ship", str(SMOKE), "ego_decay", "--results", str(results), "--policies",
               str(policies), "--episodes", "3", "--regression-episodes", "2")

    shipped = experiment(*command)
    assert shipped.returncode == 0, shipped.stdout + shipped.stderr
    assert f"the rule picks {chosen['trial']}" in shipped.stdout
    source = results / "experiments" / "smoke" / chosen["trial"] / "policy"
    assert sorted(path.name for path in (policies / "ego_decay").iterdir()) == sorted(
        path.name for path in source.iterdir())
    assert file_sha256(policies / "ego_decay" / "actor.safetensors") == chosen["actor_sha256"]
    after = runs.read_rows(runs_file)
    released = [row for row in after if (row["experiment"], row["trial"]) ==
                ("release", "ego_decay")]
    assert [(row["stage"], row["episodes"], row["noise"]) for row in released] == [
        ("table2", "3", "none"), ("regression", "2", "none")]  # trained without noise
    assert {row["actor_sha256"] for row in released} == {chosen["actor_sha256"]}
    assert {row["policy"] for row in released} == {"ego_decay"}
    # Every other row is kept, in its order: the other release row among them.
    assert [row for row in after if row not in released] == [
        row for row in before if (row["experiment"], row["trial"]) != ("release", "ego_decay")]
    # The regression row is what the installed policy gives on its episodes.
    regression = released[1]
    replay = evaluate(policies / "ego_decay", 2, 0, None)
    assert replay["mean_error_mm"] == pytest.approx(float(regression["mean_error_mm"]),
                                                    abs=1e-9)
    assert replay["success_rate"] == float(regression["success_rate"])

    # Shipping again replaces its rows rather than adding to them.
    again = experiment(*command)
    assert again.returncode == 0, again.stderr
    assert [row["stage"] for row in runs.read_rows(runs_file)
            if (row["experiment"], row["trial"]) == ("release", "ego_decay")] == [
        "table2", "regression"]
    # Neither the policy's staging folders nor the rows' temporary file is left behind.
    assert [path.name for path in policies.iterdir()] == ["ego_decay"]
    assert sorted(path.name for path in results.iterdir()) == sorted(
        path.name for path in (smoke_results / "results").iterdir())


def test_the_leftovers_of_a_cut_replacement_are_not_listed_as_shipped_policies(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from ctr_core import runtime

    for name in ("ego_decay", "ego_decay.tmp", "ego_decay.old", ".ego_decay-old"):
        (tmp_path / name).mkdir()
        (tmp_path / name / runtime.METADATA_FILE).write_text("{}")
    monkeypatch.setattr(runtime, "shipped_policies_root", lambda: tmp_path)
    assert runtime.shipped_policy_names() == ["ego_decay"]


@pytest.mark.parametrize("case, message", [
    ("missing seed", "no selection row of the current recipe for ego_decay-seed1"),
    ("unknown trial", "no trial 'ego_decy'"),
    ("other actor", "is not the actor its selection row names"),
    ("bad name", "is not a policy name"),
])
def test_ship_refuses_what_the_rule_cannot_stand_behind_and_changes_nothing(
        smoke_results: Path, tmp_path: Path, case: str, message: str) -> None:
    results, policies = tmp_path / "results", tmp_path / "policies"
    shutil.copytree(smoke_results / "results", results)
    runs_file = results / "runs.csv"
    trial, extra = "ego_decay", []
    if case == "missing seed":
        kept = [line for line in runs_file.read_text().splitlines(keepends=True)
                if not (",ego_decay-seed1,select," in line)]
        runs_file.write_text("".join(kept))
    elif case == "unknown trial":
        trial = "ego_decy"
    elif case == "other actor":
        for seed in (0, 1):
            actor = results / "experiments" / "smoke" / f"ego_decay-seed{seed}" / "policy"
            actor = actor / "actor.safetensors"
            actor.write_bytes(actor.read_bytes() + b" ")
    else:
        extra = ["--name", "../elsewhere"]
    rows_before = runs_file.read_text()
    refused = experiment("ship", str(SMOKE), trial, "--results", str(results), "--policies",
                         str(policies), "--episodes", "2", "--regression-episodes", "1", *extra)
    assert refused.returncode == 2
    assert message in refused.stderr
    assert runs_file.read_text() == rows_before
    assert not policies.exists()


def test_the_committed_results_page_is_what_report_generates(tmp_path: Path) -> None:
    results = ROOT / "training" / "results"
    page = tmp_path / "README.md"
    expected = report.render(results, page)
    assert (results / "README.md").read_text() == expected, (
        "training/results/README.md is stale: run .venv/bin/ctr-experiment report")


def test_an_ablations_summary_is_the_first_sentence_of_its_comment() -> None:
    comment = ["# Tuned: the noise annealed (std x tolerance / 20 mm, i.e. 0.05 x at 1 mm,",
               "# e.g. 0.03 mm) instead of floored. More on it.", "# Why: a reason.",
               "base: ../paper/ego_decay"]
    assert report.ablation_summary(comment) == (
        "Tuned: the noise annealed (std x tolerance / 20 mm, i.e. 0.05 x at 1 mm, e.g. 0.03 mm) "
        "instead of floored.")
    assert report.ablation_summary(["# Only a phrase:", "seed: 1"]) == "Only a phrase."


def test_every_paper_trial_gets_a_line_of_its_own_figures() -> None:
    def row(trial: str, stage: str, error: str, success: str = "", median: str = ""
            ) -> dict[str, str]:
        return {"experiment": "paper", "trial": trial, "stage": stage, "eval_seed": "0",
                "noise": "none", "protocol": "random starts", "episodes": "1000",
                "mean_error_mm": error, "median_error_mm": median, "success_rate": success}

    rows = report.Rows([row("ego_decay-seed0", "table2", "4.0", "0.25", "1.0"),
                        row("ego_decay-seed0", "table2", "3.0", "0.5", "2.0"),  # the latest
                        row("ego_decay-seed1", "circle", "2.5"),
                        {**row("ego_decay-seed1", "table2", "9.9"), "experiment": "shipped"}])
    lines = report.paper_trials_section(rows)
    table = [line for line in lines if line.startswith("| ego_decay")]
    assert table == ["| ego_decay-seed0 | - | 3.000 | 2.000 | 0.500 | - | - | - | - | - |",
                     "| ego_decay-seed1 | - | - | - | - | - | - | - | 2.500 | - |"]
    assert report.paper_trials_section(report.Rows([])) == []


def test_bootstrap_interval_brackets_the_mean_and_is_reproducible() -> None:
    mean, low, high = report.bootstrap_interval([1.0, 2.0, 4.0])
    assert low < mean < high and mean == pytest.approx(7 / 3)
    assert report.bootstrap_interval([1.0, 2.0, 4.0]) == (mean, low, high)
    assert report.bootstrap_interval([3.0]) == (3.0, 3.0, 3.0)
    assert report.over_seeds([]) == "-"


def test_a_training_row_and_a_path_row_fill_the_runs_columns(tmp_path: Path) -> None:
    summary = {"config_sha256": "c" * 64, "git_commit": "a" * 40, "git_dirty": False,
               "seed": 2, "steps": 100, "wall_s": 3.0, "steps_per_s": 33.3}
    row = runs.training_row(summary, tmp_path, "e", "t-seed2", "train")
    path = tmp_path / "runs.csv"
    runs.append_row(row, path)
    record = {"points": 5, "steps_per_goal": 20, "approach_steps": 10, "path": "circle",
              "noise": "paper", "mean_tracking_error_mm": 1.5,
              "median_tracking_error_mm": 1.25, "wall_s": 2.0,
              "provenance": {"commit": "b" * 40, "dirty": True, "eval_seed": 0,
                             "actor_sha256": "d" * 64, "train_config_sha256": "c" * 64,
                             "train_seed": 2}}
    runs.append_row(runs.path_row(record, "e", "t-seed2", "circle_noisy"), path)
    with open(path, newline="") as stream:
        written = list(csv.DictReader(stream))
    assert written[0]["steps_per_s"] == "33.3" and written[0]["protocol"].startswith("training")
    assert written[1]["mean_error_mm"] == "1.5" and written[1]["episodes"] == "5"
    assert "circle" in written[1]["protocol"] and written[1]["noise"] == "paper"


def test_the_run_profile_reads_a_trials_training_logs(smoke_results: Path) -> None:
    """``benchmarks/profile_run.py`` on the smoke trials' training runs: every phase and the
    whole run, with the steps the run trained."""
    train = [smoke_results / "runs" / f"ego_decay-seed{seed}" / "train" for seed in (0, 1)]
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "profile_run.py"),
                           *map(str, train), "--phase", "500"], capture_output=True,
                          text=True, timeout=60, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("whole run") == 2 and "summed" in done.stdout
    steps = {int(line.split(" for ")[1].split()[0]) for line in done.stdout.splitlines()
             if "whole run" in line}
    # SB3 logs from its first finished episodes to the last step of the 1,200.
    assert all(0 < count <= 1200 for count in steps), done.stdout
    refused = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "profile_run.py"),
                              str(smoke_results)], capture_output=True, text=True, timeout=60)
    assert refused.returncode != 0 and "progress.csv" in refused.stderr


def test_the_run_profile_drops_the_steps_a_resumed_session_redid(tmp_path: Path) -> None:
    """A run cut at step 300 and resumed from its checkpoint at 200: SB3's clock restarts,
    the redone steps count once, and the resumed session's time follows the kept rows'."""
    run = tmp_path / "run"
    (run / "logs").mkdir(parents=True)
    (run / "logs" / "progress.csv").write_text(
        "time/total_timesteps,time/time_elapsed,rollout/ep_len_mean\n"
        "100,10,50\n200,20,50\n300,30,50\n250,5,50\n400,20,50\n")
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "profile_run.py"),
                           str(run), "--phase", "100"], capture_output=True, text=True,
                          timeout=60, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    whole = [line for line in done.stdout.splitlines() if "whole run" in line]
    assert whole and whole[0].split()[2:7] == ["10.0", "30", "s", "for", "300"], done.stdout
