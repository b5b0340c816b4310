"""The tables of docs/results.md that come from diagnostic benchmarks rather than runs: what each policy class can do
(``python -m benchmarks.policy_ceiling``) against what the search found, and why reach stops short
(``python -m benchmarks.reach_diagnosis``). A block ``<!-- tables:<budget>:<name> -->`` renders
``docs/results/<name>_<budget>.json`` with ``RENDER[name](payload, load)``, ``load`` reading another payload of the
budget (the search's runs)."""

from __future__ import annotations

import numpy as np

from . import stats
from .tables import _pct

SEARCH_GROUPS = ("ars_solved_wide", "ars_progress")
"""The searches the ceiling is set against: ``--preset efficient`` as it was measured, and with the progress
fitness."""


def _cm(x) -> str:
    return "–" if x is None else f"{100 * x:.1f} cm"


def _reward(x) -> str:
    return "–" if x is None else f"{x:.1f}"


def policy_ceiling(payload: dict, load) -> str:
    rows = payload["rows"]
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    classes = list(dict.fromkeys(r["class"] for r in rows))
    by = {(r["class"], r["task"]): r for r in rows}
    s = payload["settings"]
    out = [f"Imitation of the scripted policies with DAgger ({s['demos']} training goals, {s['steps']}-step "
           f"episodes, {s['dagger']} relabelling rounds), judged by Metaworld's evaluation on {s['episodes']} held-out "
           "episodes per task (MT10's goals, 500 steps); the search's rows are its held-out success per task (50 "
           "episodes), the mean over its seeds:\n",
           "| policy | " + " | ".join(t.removesuffix("-v3") for t in tasks) + " | mean |",
           "|---|" + "---|" * (len(tasks) + 1)]
    for name in classes:
        values = [by[(name, t)]["held_out_success"] for t in tasks]
        out.append(f"| imitation: {name} | " + " | ".join(_pct(v) for v in values) + f" | {_pct(np.mean(values))} |")
    laptop = load("generalization")
    if laptop:
        for group, runs in stats.by_group(laptop["runs"]).items():
            if group not in SEARCH_GROUPS or runs[0]["tasks"] != tasks:
                continue
            per_task = np.mean([r["held_out_success_per_task"] for r in runs], axis=0)
            out.append(f"| search: {group} ({len(runs)} seeds) | " + " | ".join(_pct(v) for v in per_task)
                       + f" | {_pct(per_task.mean())} |")
    return "\n".join(out) + "\n"


def reach_diagnosis(payload: dict, load) -> str:
    del load
    radius = payload["success_radius"]
    out = [f"The deployed reach policy of each laptop run on its {payload['rows'][0]['episodes']} held-out episodes "
           f"(success: the hand within {100 * radius:.0f} cm of the goal; Metaworld pays 10 a step there):\n",
           "| run | fitness | held-out success | within 200 steps | the search's mean instead | failed episodes | "
           f"closest, median | failures closer than {200 * radius:.0f} cm | reward a step at the closest, median | "
           "distance at the end, median |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in payload["rows"]:
        out.append(f"| {r['run']} | {r['fitness']} | {_pct(r['success'])} | "
                   f"{_pct(r['success_within_training_steps'])} | {_pct(r.get('centre_success'))} | {r['failed']} | "
                   f"{_cm(r['failed_closest_median'])} | "
                   f"{_pct(r['failed_within_twice_the_radius'])} | {_reward(r['failed_closest_reward_median'])} | "
                   f"{_cm(r['failed_end_median'])} |")
    return "\n".join(out) + "\n"


def learner_pilot(payload: dict, load) -> str:
    del load
    rows = payload["rows"]
    tasks = rows[0]["tasks"]
    out = ["Held-out success (20 episodes a task, Metaworld's evaluation) after 100 generations, seed 0, and what "
           "each run cost on 2 cores:\n",
           "| run | what | " + " | ".join(t.removesuffix("-v3") for t in tasks) + " | mean | env steps | wall | "
           "learner | updates | offers that became the centre | transition bytes / genotype bytes a generation |",
           "|---|---|" + "---|" * (len(tasks) + 7)]
    for r in rows:
        per_task = ", ".join(map(str, r["offers_won_per_task"] or []))
        won = "–" if not r["offers"] else f"{r['offers_won']} of {r['offers']} ({per_task})"
        ratio = r["transition_bytes_per_generation"] / r["genotype_bytes_per_generation"]
        out.append(f"| {r['variant']} | {r['what']} | " + " | ".join(_pct(v) for v in r["held_out_success_per_task"])
                   + f" | {_pct(r['held_out_success'])} | {r['env_steps_total'] / 1e6:.2f} M | "
                   f"{r['wall_s'] / 60:.0f} min | {r['learner_s'] / 60:.0f} min | {r['learner_updates']:,} | {won} | "
                   f"{ratio:.2f} |")
    return "\n".join(out) + "\n"


RENDER = {"policy_ceiling": policy_ceiling, "reach_diagnosis": reach_diagnosis, "learner_pilot": learner_pilot}
