"""Figures rendered from a real run log."""

import numpy as np
import pytest

from amfea_ros.figures import FIGURES, render, transfer_counts
from amfea_ros.runlog import read_records

pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from amfea_ros.runner import main

    out = tmp_path_factory.mktemp("run")
    main(["--tasks", "reach-v3,reach-v3,push-v3", "--pop-per-task", "6", "--generations", "4", "--steps", "40",
          "--workers", "0", "--output-dir", str(out), "--held-out-episodes", "1", "--held-out-every", "2"])
    return out


def test_render_writes_every_figure_as_png(run_dir, tmp_path):
    paths = render(run_dir, tmp_path / "figs", title="test")
    assert [p.name for p in paths] == list(FIGURES)
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, p


def test_bubble_counts_are_the_run_logs_improvements_summed(run_dir):
    records = read_records(run_dir / "run_log.jsonl")
    improved, crossed = transfer_counts(records)
    assert improved.shape == crossed.shape == np.asarray(records[-1]["rmp"]).shape
    assert improved.sum() == sum(np.sum(r["improvements"]) for r in records)
    assert np.all(improved <= crossed) and crossed.sum() > 0


def test_render_refuses_an_empty_log(tmp_path):
    (tmp_path / "run_log.jsonl").write_text("")
    with pytest.raises(ValueError, match="no generation records"):
        render(tmp_path)


def test_render_handles_a_single_task_run(tmp_path):
    from amfea_ros.runner import main

    main(["--tasks", "reach-v3", "--pop-per-task", "4", "--generations", "2", "--steps", "30", "--workers", "0",
          "--output-dir", str(tmp_path / "one"), "--held-out-episodes", "0"])
    assert all(p.exists() for p in render(tmp_path / "one"))


def test_held_out_curves_draw_env_steps_and_evolution_time(tmp_path):
    """Points without evolution time give the env-step panel alone; with it, a second panel against time."""
    from amfea_ros.figures import held_out_curves

    old = {"fixed": [[1e5, 0.1, 5], [9e5, 0.2, 50]]}
    new = {"efficient_s0": [[1e6, 0.2, 5, 120.0], [1.8e7, 0.5, 50, 1800.0]], **old}
    for name, curves in (("one.png", old), ("two.png", new)):
        held_out_curves(curves, tmp_path / name, "t")
    from PIL import Image

    one, two = (Image.open(tmp_path / n).size for n in ("one.png", "two.png"))
    assert two[0] > 1.5 * one[0] and two[1] == one[1]
