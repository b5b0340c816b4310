"""The tables of docs/performance.md that come from committed benchmark results (docs/results/bench_*.json).

    python benchmarks/report.py          # rewrite the generated blocks of docs/performance.md
    python benchmarks/report.py --check  # exit 1 if a block differs from what the JSON files give

A block is ``<!-- bench:<name> -->`` ... ``<!-- /bench -->``; ``<name>`` is a JSON file's name without ``bench_``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
DOC = ROOT / "docs" / "performance.md"
BLOCK = re.compile(r"(<!-- bench:(?P<name>\w+) -->\n)(.*?)(<!-- /bench -->)", re.S)


def _table(headers, rows) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    return "\n".join(lines + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows])


def genotype_delivery(d: dict) -> str:
    rows = [(r["design"], r["transport"], r["evaluators"], r["messages"], f"{r['generation_mb']:.0f}",
             f"{r['received_mb']:.0f}", f"{r['delivered_s']:.2f}") for r in d["rows"]]
    out = [_table(["design", "transport", "evaluators", "messages", "MB per generation", "MB received (all)",
                   "delivered s (median)"], rows)]
    for design in ("per-evaluator topic", "one shared topic"):
        for transport in ("default transports", "SHM profile"):
            mine = [r for r in d["rows"] if r["design"] == design and r["transport"] == transport]
            if len(mine) > 1:
                first, last = mine[0], mine[-1]
                out.append(f"- {design}, {transport}: N = {last['evaluators']} against N = {first['evaluators']}: "
                           f"bytes received {last['received_mb'] / first['received_mb']:.2f}×, delivery time "
                           f"{last['delivered_s'] / first['delivered_s']:.2f}×.")
    out.append(f"\nMachine: {d['machine']}; median of {d['rounds']} rounds, P_k = {d['pop_per_task']}.")
    return "\n".join(out)


def system_throughput(d: dict) -> str:
    rows = [(name, len(d["rates"][name]), f"{d['median_rate'][name]:.0f}", f"{min(d['rates'][name]):.0f}")
            for name in ("bare", "ros")]
    return "\n".join([
        _table(["system", "generations measured", "median env steps/s (eval phase)", "min"], rows),
        f"\nROS / bare: **{d['ratio_eval_phase']:.3f}** (eval phase), {d['ratio_incl_train']:.3f} (including the "
        f"evolver's train time). {d['tasks']}, P_k = {d['pop_per_task']}, S = {d['steps']}, {d['evaluators']} "
        f"evaluators, generations 1–{d['generations'] - 1}, {d['repeats']} repeats; machine: {d['machine']}."])


def paper_budget(d: dict) -> str:
    c, i = d["complete"], d["interrupted"]
    return "\n".join([
        f"`{d['command']}`:\n",
        _table(["part", "exit code", "seconds", "withdrawn-lease rejections", "individuals re-leased",
                "longest generation s", "children's exit codes", "SIGKILLed", "Fast DDS segments left"],
               [("to the end", c["exit_code"], f"{c['wall_s']:.0f}", c["rejected_unknown_lease"], c["reassigned"],
                 f"{c['max_eval_time_s']:.0f}", "—", "—", "—"),
                ("Ctrl-C during generation 0", i["exit_code"], f"{i['stop_s']:.2f}", "—", "—", "—",
                 ", ".join(f"{k} {v}" for k, v in i["children_exit_codes"].items()), len(i["sigkilled"]),
                 len(i["shm_segments_left"]))]),
        f"\nMachine: {d['machine']}."])


RENDER = {"genotype_delivery": genotype_delivery, "system_throughput": system_throughput,
          "paper_budget": paper_budget}


def regenerate(text: str) -> str:
    def block(m: re.Match) -> str:
        data = json.loads((RESULTS / f"bench_{m.group('name')}.json").read_text())
        return f"{m.group(1)}{RENDER[m.group('name')](data)}\n{m.group(4)}"

    return BLOCK.sub(block, text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--check", action="store_true")
    a = p.parse_args(argv)
    text = DOC.read_text()
    new = regenerate(text)
    if a.check:
        return 0 if new == text else 1
    DOC.write_text(new)
    print(DOC)
    return 0


if __name__ == "__main__":
    sys.exit(main())
