"""``python -m amfea_ros.experiments``: list, run, report, tables."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..settings import add_arguments
from . import __doc__ as DESCRIPTION
from .catalogue import BUDGETS, EXPERIMENTS
from .runs import execute, markdown_tables, regenerate, report


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="one line per experiment (its runs counted) and the budgets")
    sub.add_parser("show", help="an experiment's question and the settings of each of its runs").add_argument(
        "experiment", choices=sorted(EXPERIMENTS))
    t = sub.add_parser("tables", help="print the markdown tables of docs/results.md for one budget, or with --write "
                                      "regenerate every generated block of docs/results.md")
    t.add_argument("--budget", default="smoke", choices=sorted(BUDGETS))
    t.add_argument("--docs", default="docs")
    t.add_argument("--write", action="store_true", help="rewrite the generated blocks of <docs>/results.md")
    for command in ("run", "report"):
        c = sub.add_parser(command)
        c.add_argument("experiment", choices=sorted(EXPERIMENTS))
        c.add_argument("--budget", default="smoke", choices=sorted(BUDGETS))
        c.add_argument("--root", default="runs/experiments")
        c.add_argument("--docs", default="docs")
        add_arguments(c, (), ("workers",), presets=False)
        c.add_argument("--only", nargs="*", help="run only these runs of the experiment")
    a = p.parse_args(argv)
    if a.command == "list":
        for e in EXPERIMENTS.values():
            print(f"{e.name} ({len(e.runs)} run{'s' * (len(e.runs) != 1)}): {e.question}")
        for n, b in BUDGETS.items():
            print(f"budget {n}: {vars(b)}")
        return 0
    if a.command == "show":
        e = EXPERIMENTS[a.experiment]
        print(f"{e.name}: {e.question}")
        for r in e.runs:
            extra = [f"preset {r.preset}"] if r.preset else []
            if r.generations_divisor > 1 and "generations" not in r.settings:
                extra.append(f"generations / {r.generations_divisor}")
            print(f"  {r.name}: " + ", ".join(extra + [f"{k}={v!r}" for k, v in sorted(r.settings.items())]))
        return 0
    if a.command == "tables":
        if a.write:
            path = Path(a.docs) / "results.md"
            path.write_text(regenerate(path.read_text(), Path(a.docs)))
            print(path)
        else:
            print(markdown_tables(a.budget, Path(a.docs)))
        return 0
    if a.command == "run":
        code = execute(a.experiment, a.budget, Path(a.root), a.workers, a.only)
        if code:
            return code
    payload = report(a.experiment, a.budget, Path(a.root), Path(a.docs))
    print(json.dumps({n: round(s["mean_best_success"], 3) for n, s in payload["runs"].items()}))
    return 0
