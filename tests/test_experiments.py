"""The experiment commands at the ``tiny`` budget (the slice of the smoke ladder the suite can afford)."""

import json
from pathlib import Path

import numpy as np
import pytest

from amfea_ros.experiments import BUDGETS, EXPERIMENTS, main
from amfea_ros.tools import docblocks


def test_rq4_runs_every_variant_at_an_equal_budget_and_reports(tmp_path, capsys):
    root, docs = tmp_path / "runs", tmp_path / "docs"
    seeds0 = [r.name for r in EXPERIMENTS["rq4"].runs if r.name.endswith("_s0")]
    assert len(seeds0) == 5
    assert main(["run", "rq4", "--budget", "tiny", "--root", str(root), "--docs", str(docs), "--workers", "0",
                 "--only", *seeds0]) == 0
    payload = json.loads((docs / "results" / "rq4_tiny.json").read_text())
    assert sorted(payload["runs"]) == sorted(seeds0)
    steps = {r["env_steps"] for r in payload["table"]}
    b = BUDGETS["tiny"]
    assert steps == {10 * b.pop_per_task * (b.generations + 1) * b.steps}  # the same env-step budget for all
    assert [r["variant"] for r in payload["table"]] == ["adaptive", "no_transfer", "full_transfer", "mfea",
                                                       "improved"]
    csv_lines = (docs / "results" / "rq4_tiny.csv").read_text().splitlines()
    assert len(csv_lines) == 1 + 5 * 10
    pytest.importorskip("matplotlib")
    assert (docs / "figures" / "rq4_tiny" / "adaptive_s0" / "transfer_bubbles.png").exists()
    capsys.readouterr()
    main(["run", "rq4", "--budget", "tiny", "--root", str(root), "--docs", str(docs), "--workers", "0",
          "--only", "adaptive_s0"])
    assert "complete, skipped" in capsys.readouterr().out  # finished runs are not run again


def test_a_run_that_does_not_end_well_ends_the_experiment(tmp_path, capsys):
    """The first run's folder is a file: the runner refuses it (exit 2), and the experiment stops there with that
    status instead of going on to the next run and reporting."""
    root, docs = tmp_path / "runs", tmp_path / "docs"
    first, second = EXPERIMENTS["rq2"].runs[:2]
    (root / "rq2" / "tiny").mkdir(parents=True)
    (root / "rq2" / "tiny" / first.name).write_text("not a folder")
    assert main(["run", "rq2", "--budget", "tiny", "--root", str(root), "--docs", str(docs), "--workers", "0"]) == 2
    assert f"rq2/tiny/{first.name}: exit 2; the experiment stops here" in capsys.readouterr().out
    assert not (root / "rq2" / "tiny" / second.name).exists() and not docs.exists()


def test_report_keeps_the_committed_summary_of_a_run_whose_folder_is_gone(tmp_path):
    import shutil

    root, docs = tmp_path / "runs", tmp_path / "docs"
    first, second = EXPERIMENTS["rq2"].runs[:2]
    args = ["--budget", "tiny", "--root", str(root), "--docs", str(docs), "--workers", "0"]
    assert main(["run", "rq2", *args]) == 0
    before = json.loads((docs / "results" / "rq2_tiny.json").read_text())["runs"]
    shutil.rmtree(root / "rq2" / "tiny" / first.name)
    assert main(["report", "rq2", *args]) == 0
    after = json.loads((docs / "results" / "rq2_tiny.json").read_text())["runs"]
    assert after == before and sorted(after) == sorted([first.name, second.name])


def test_results_tables_are_generated_from_the_committed_summaries():
    """Every table of docs/results.md sits in a generated block and equals what ``python -m amfea_ros.experiments
    tables --write`` makes from docs/results/*.json."""
    from amfea_ros.experiments import regenerate

    docs = Path(__file__).resolve().parents[1] / "docs"
    text = (docs / "results.md").read_text()
    assert len(docblocks.arguments(text, "tables")) >= 3
    assert regenerate(text, docs) == text, "run: python -m amfea_ros.experiments tables --write"
    outside = docblocks.outside(text, "tables")
    assert not [line for line in outside.splitlines() if line.startswith("|")], "a table outside a generated block"


def test_performance_tables_are_generated_from_the_committed_benchmark_results():
    from benchmarks import report

    root = Path(__file__).resolve().parents[1]
    text = (root / "docs" / "performance.md").read_text()
    names = docblocks.arguments(text, "bench")
    assert sorted(names) == sorted([*report.RENDER, "summary"]), "every benchmark has its generated block"
    assert report.regenerate(text) == text, "run: python -m benchmarks.report"
    outside = docblocks.outside(text, "bench")
    assert not [line for line in outside.splitlines() if line.startswith("|")], "a table outside a generated block"


def test_twin_separation_averages_twin_pairs_against_the_others(tmp_path):
    """K = 4 (two tasks twice): twins are (0, 2) and (1, 3) in both directions; entries beyond a task's depth (0)
    are left out of the means; crossovers and improvements are summed over the log."""
    from amfea_ros.experiments import twin_separation

    k, layers = 4, 2
    rmp = np.full((k, k, layers), 0.5)
    rmp[[0, 2, 1, 3], [2, 0, 3, 1]] = 0.9
    rmp[:, :, 1] = np.where(np.eye(k, dtype=bool), 1.0, rmp[:, :, 1])
    rmp[1, 0, 1] = rmp[0, 1, 1] = 0.0  # a layer one of the pair lacks
    improvements, crossovers = np.zeros((k, k, layers), int), np.full((k, k, layers), 10)
    improvements[0, 2] = improvements[3, 1] = 4
    improvements[0, 1] = 1
    records = [{"generation": g, "tasks": ["a", "b", "a", "b"], "rmp": rmp.tolist(),
                "improvements": improvements.tolist(), "crossovers": crossovers.tolist()} for g in (1, 2)]
    (tmp_path / "run_log.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    t = twin_separation(tmp_path)
    assert t["rmp_twin"] == [0.9, 0.9] and t["rmp_twin_mean"] == pytest.approx(0.9)
    assert t["rmp_other"][0] == pytest.approx(0.5) and t["rmp_other_mean"] == pytest.approx(0.5)
    assert t["crossovers_twin"] == 2 * 8 * 10 and t["crossovers_other"] == 2 * 16 * 10
    assert t["improving_rate_twin"] == pytest.approx(2 * 2 * 2 * 4 / t["crossovers_twin"])
    assert t["improving_rate_other"] == pytest.approx(2 * 2 * 1 / t["crossovers_other"])


def test_every_committed_result_is_what_its_run_runs_now():
    """Rerunning a committed experiment reruns what it reports: for every summary under docs/results, the results
    settings recorded in its run's config.json equal what the catalogue's run resolves to at that budget today
    (settings the recording predates are not compared)."""
    from amfea_ros.experiments.diagnostics import RENDER as DIAGNOSTICS
    from amfea_ros.experiments.runs import differences

    results = Path(__file__).resolve().parents[1] / "docs" / "results"
    compared, differ = 0, []
    for path in sorted(results.glob("*_*.json")):
        name, budget = path.stem.rsplit("_", 1)
        if name.startswith("bench") or name in DIAGNOSTICS:  # benchmarks' results, not runs of an experiment
            continue
        runs = {r.name: r for r in EXPERIMENTS[name].runs}
        for run_name, summary in json.loads(path.read_text())["runs"].items():
            assert run_name in runs, f"{path.name}: {run_name} is not a run of the catalogue"
            compared += 1
            differ += [f"{path.name} {run_name}: {d}" for d in differences(summary["config"], runs[run_name],
                                                                          BUDGETS[budget])]
    assert compared > 100 and not differ, "\n".join(differ)


def test_a_folder_recorded_with_other_settings_is_neither_complete_nor_reported(tmp_path, capsys):
    """A run folder made by an earlier definition of a run (the same name, other settings) is not taken for the
    run: ``run`` refuses to resume it (naming the differences) instead of skipping it as complete, and ``report``
    leaves it out (keeping the summary reported before)."""
    root, docs = tmp_path / "runs", tmp_path / "docs"
    args = ["--budget", "tiny", "--root", str(root), "--docs", str(docs), "--workers", "0"]
    first = EXPERIMENTS["rq2"].runs[0]
    assert main(["run", "rq2", *args, "--only", first.name]) == 0
    config_path = root / "rq2" / "tiny" / first.name / "config.json"
    config = json.loads(config_path.read_text())
    config["space"]["activation"] = "relu_linear"  # as if an earlier definition of the run had run the other network
    config_path.write_text(json.dumps(config))
    capsys.readouterr()
    assert main(["run", "rq2", *args, "--only", first.name]) == 2
    captured = capsys.readouterr()
    assert "complete, skipped" not in captured.out and "activation: recorded 'relu_linear'" in captured.err
    assert main(["report", "rq2", *args]) == 0
    assert "was recorded with other settings (activation: recorded 'relu_linear', runs 'tanh'); left out" in \
        capsys.readouterr().out
    kept = json.loads((docs / "results" / "rq2_tiny.json").read_text())["runs"][first.name]
    assert kept["config"]["space"]["activation"] == "tanh"  # the summary reported before, not the folder's


def test_a_run_not_finished_is_left_out_of_the_report(tmp_path, capsys):
    """A run still going (or stopped early) is not reported: its partial log would count as a seed."""
    root, docs = tmp_path / "runs", tmp_path / "docs"
    args = ["--budget", "tiny", "--root", str(root), "--docs", str(docs), "--workers", "0"]
    first = EXPERIMENTS["rq2"].runs[0]
    assert main(["run", "rq2", *args, "--only", first.name]) == 0
    log = root / "rq2" / "tiny" / first.name / "run_log.jsonl"
    log.write_text(log.read_text().splitlines(keepends=True)[0])  # as if it had stopped after generation 0
    (docs / "results" / "rq2_tiny.json").unlink(missing_ok=True)  # no summary reported before to keep
    capsys.readouterr()
    assert main(["report", "rq2", *args]) == 0
    assert f"rq2/tiny/{first.name}: not finished in" in capsys.readouterr().out
    assert first.name not in json.loads((docs / "results" / "rq2_tiny.json").read_text())["runs"]
    log.write_text("")  # as if it had just started
    assert main(["report", "rq2", *args]) == 0
    assert first.name not in json.loads((docs / "results" / "rq2_tiny.json").read_text())["runs"]


def test_a_run_names_only_settings_it_may_give():
    from amfea_ros.experiments import run

    with pytest.raises(ValueError, match="not settings a run may give"):
        run("x", tasks="MT10", output_dir="elsewhere")
    with pytest.raises(ValueError, match="not settings a run may give"):
        run("x", tasks="MT10", no_such_setting=1)
    with pytest.raises(ValueError, match="unknown preset"):
        run("x", tasks="MT10", preset="fastest")
    with pytest.raises(ValueError):
        run("x", tasks="MT10", pop_per_task=0)


def test_the_documented_worked_example_is_one_entry_that_runs_and_reports(tmp_path, monkeypatch):
    """docs/architecture.md's example experiment, taken from the doc as written: one entry of the catalogue is
    enough for `run` to run it, `report` to summarise it and the tables to show it."""
    import re

    from amfea_ros.experiments import catalogue, markdown_tables

    text = (Path(__file__).resolve().parents[1] / "docs" / "architecture.md").read_text()
    section = text.split("## Adding an experiment", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    experiment = eval(code.strip().rstrip(","), vars(catalogue))
    monkeypatch.setitem(catalogue.EXPERIMENTS, experiment.name, experiment)
    root, docs = tmp_path / "runs", tmp_path / "docs"
    assert main(["run", experiment.name, "--budget", "tiny", "--root", str(root), "--docs", str(docs),
                 "--workers", "0", "--only", "default_s0", "bonus_s0"]) == 0
    payload = json.loads((docs / "results" / f"{experiment.name}_tiny.json").read_text())
    assert sorted(payload["runs"]) == ["bonus_s0", "default_s0"]
    assert payload["runs"]["bonus_s0"]["config"]["evaluation"]["early_success_bonus"] == 10.0
    assert payload["runs"]["bonus_s0"]["config"]["algorithm"]["variant"] == "improved"
    assert payload["runs"]["default_s0"]["config"]["algorithm"]["variant"] == "adaptive"
    table = markdown_tables("tiny", docs, (experiment.name,))
    assert "| bonus |" in table and "| default |" in table


def test_deployment_by_validation_is_judged_against_the_best_by_fitness_of_the_same_runs():
    from amfea_ros.experiments import stats
    from amfea_ros.experiments.tables import _validation_pairs

    runs = {f"validation_s{k}": {"held_out_success": h, "held_out_success_by_fitness": f}
            for k, (h, f) in enumerate(((0.33, 0.28), (0.30, 0.27), (0.31, 0.25)))}
    runs["default_s0"] = {"held_out_success": 0.27}  # no pair: not in the lines
    lines = _validation_pairs(runs)
    assert len(lines) == 2 and lines[1].startswith("- validation (seed 0: 33% against 28%, seed 1: 30% against 27%")
    assert "+4.7 points" in lines[1] and lines[1].endswith(": better.")
    assert stats.paired_verdict([0.05, -0.04, 0.01])[2] == "inside the spread"
    assert stats.paired_verdict([0.05, 0.04])[2] == "too few seeds to compare against a spread"
    assert _validation_pairs({"default_s0": {"held_out_success": 0.27}}) == []
