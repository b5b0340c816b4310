"""The paper's numbers quoted in docs/results.md (amfea_ros.experiments) against the paper itself: column averages
of Table A.1 reproduce the printed averages, and, where the paper's text is at hand (../shared/seed, present in the
development checkout only), every constant is read back from it."""

import re
from pathlib import Path

import numpy as np
import pytest

from amfea_ros.experiments import (
    PAPER_AVERAGES_A1,
    PAPER_TABLE_A1,
    PAPER_TABLE_III,
    PAPER_TABLE_VI,
    PAPER_TABLE_VII,
)

PAPER = Path(__file__).resolve().parents[2] / "shared" / "seed" / "a-mfea-rl-paper.txt"


def test_table_a1_columns_average_to_the_printed_averages():
    values = np.array(list(PAPER_TABLE_A1.values()), dtype=float)
    assert len(PAPER_TABLE_A1) == 10
    assert values[:, 0].mean() == pytest.approx(PAPER_AVERAGES_A1["MT-10"], abs=0.05)
    assert values[:, 1].mean() == pytest.approx(PAPER_AVERAGES_A1["MT-10-R"], abs=0.05)
    assert PAPER_TABLE_VI["adaptive"] == PAPER_AVERAGES_A1["MT-10-R"]  # Table VI's adaptive row is Table A.1's C


@pytest.fixture(scope="module")
def paper():
    if not PAPER.exists():
        pytest.skip(f"the paper's text is not here ({PAPER})")
    return PAPER.read_text()


def _row(text: str, name: str) -> list[str]:
    line = next(line for line in text.splitlines() if re.match(rf"{re.escape(name)} \(\w\)\t", line))
    return line.split("\t")[1:]


def test_table_a1_rows_are_the_papers(paper):
    table = paper.split("TABLE A.1", 1)[1]
    for task, (mt10, mt10r) in PAPER_TABLE_A1.items():
        if task == "reach-v3":  # the text's rows are shifted here: reach's values stand on the push-wall row
            cells = _row(table, "push-wall")
        else:
            cells = _row(table, task.removesuffix("-v3"))
        assert (float(cells[2]), float(cells[5])) == (mt10, mt10r), task
    averages = next(line for line in table.splitlines() if line.startswith("Average success rate")).split("\t")
    assert (float(averages[3]), float(averages[6]), float(averages[9])) == (
        PAPER_AVERAGES_A1["MT-10"], PAPER_AVERAGES_A1["MT-10-R"], PAPER_AVERAGES_A1["MT-50"])


def test_tables_iii_vi_vii_are_the_papers(paper):
    iii = paper.split("TABLE III", 1)[1].split("To sum up", 1)[0]
    for task, twins in PAPER_TABLE_III.items():
        cells = next(line for line in iii.splitlines() if line.startswith(task.removesuffix("-v3") + "\t"))
        assert tuple(float(c.rstrip("%")) for c in cells.split("\t")[1:3]) == twins, task
    vi = paper.split("TABLE VI", 1)[1].split("Table VI summarizes", 1)[0]
    labels = {"no_transfer": "No knowledge transfer", "full_transfer": "Random knowledge transfer",
              "mfea": "MFEA", "adaptive": "A-MFEA-RL (adaptive)"}
    for variant, label in labels.items():
        line = next(line for line in vi.splitlines() if line.startswith(label))
        assert float(line.split("\t")[1].rstrip("%")) == PAPER_TABLE_VI[variant], variant
    vii = paper.split("TABLE VII AVERAGE", 1)[1]
    cells = next(line for line in vii.splitlines() if line.startswith("train_time eval_time")).split("\t")[1:4]
    for (train, evaluation), cell in zip(PAPER_TABLE_VII.values(), cells):  # A-MFEA-RL: single, MT10, MT50
        printed_train, printed_eval = (float(part.split("±")[0]) for part in cell.split(" "))
        assert (printed_train, printed_eval) == (train, evaluation), cell
