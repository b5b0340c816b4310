"""The experiment commands at the ``tiny`` budget (the slice of the smoke ladder the suite can afford)."""

import json
from pathlib import Path

import pytest

from amfea_ros.experiments import BUDGETS, EXPERIMENTS, main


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


def test_results_tables_are_generated_from_the_committed_summaries():
    """Every table of docs/results.md sits in a generated block and equals what ``python -m amfea_ros.experiments
    tables --write`` makes from docs/results/*.json."""
    from amfea_ros.experiments import BLOCK, regenerate

    docs = Path(__file__).resolve().parents[1] / "docs"
    text = (docs / "results.md").read_text()
    assert len(BLOCK.findall(text)) >= 3
    assert regenerate(text, docs) == text, "run: python -m amfea_ros.experiments tables --write"
    outside = BLOCK.sub("", text)
    assert not [line for line in outside.splitlines() if line.startswith("|")], "a table outside a generated block"


def test_performance_tables_are_generated_from_the_committed_benchmark_results():
    import importlib.util

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("bench_report", root / "benchmarks" / "report.py")
    report = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(report)
    text = (root / "docs" / "performance.md").read_text()
    assert len(report.BLOCK.findall(text)) == 3
    assert report.regenerate(text) == text, "run: python benchmarks/report.py"
