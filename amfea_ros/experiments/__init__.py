"""The research questions of the paper as experiments: a config per (experiment, budget) and one command each.

The package: :mod:`.catalogue` (budgets and experiments: the one place to add one), :mod:`.runs` (running,
summaries, the docs' tables), :mod:`.stats` (seeds and spreads), :mod:`.analyses` (what a report adds),
:mod:`.tables` (the renderers), :mod:`.paper` (the paper's numbers), :mod:`.cli`.

    python -m amfea_ros.experiments list
    python -m amfea_ros.experiments run rq4 --budget smoke            # runs, then writes tables and figures
    python -m amfea_ros.experiments report rq4 --budget smoke         # tables and figures again from finished runs

Runs go through the runner's library call (:func:`amfea_ros.runner.run_command`: the engine, the evaluation code
and the worker pool the evaluator nodes use) into ``runs/experiments/<experiment>/<budget>/<run>/``; a run already
complete there is not run again, an interrupted one resumes from its checkpoint. ``report`` writes the small
summaries (CSV/JSON) into ``docs/results/`` and the figures into ``docs/figures/<experiment>_<budget>/``;
docs/results.md quotes them.

Budgets (P_k, generations, S, E, held-out episodes) are defined once, in :data:`.catalogue.BUDGETS`; ``list``
prints them. ``tiny`` is what the test suite runs, ``smoke`` minutes on 2 cores, ``demo`` bringup's default run,
``laptop`` under an hour per run on 2 cores, ``paper`` Table II's budget (for a cluster).
"""

from .catalogue import BUDGETS, EXPERIMENTS, Budget, Experiment, Run, run
from .paper import (
    AUTHORS_RESULTS_MT10R,
    PAPER_AVERAGES_A1,
    PAPER_TABLE_A1,
    PAPER_TABLE_III,
    PAPER_TABLE_VI,
    PAPER_TABLE_VII,
)
from .runs import execute, markdown_tables, regenerate, report, run_dir, settings_of
from .stats import twin_separation

__all__ = ["AUTHORS_RESULTS_MT10R", "BUDGETS", "EXPERIMENTS", "PAPER_AVERAGES_A1", "PAPER_TABLE_A1",
           "PAPER_TABLE_III", "PAPER_TABLE_VI", "PAPER_TABLE_VII", "Budget", "Experiment", "Run", "execute", "main",
           "markdown_tables", "regenerate", "report", "run", "run_dir", "settings_of", "twin_separation"]


def main(argv: list[str] | None = None) -> int:
    """The command line (:mod:`.cli`)."""
    from .cli import main as cli_main

    return cli_main(argv)
