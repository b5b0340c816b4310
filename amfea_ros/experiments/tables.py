"""The tables of docs/results.md, from the summaries ``report`` wrote (docs/results/<experiment>_<budget>.json).

Each experiment's renderer is ``render(payload, budget, load) -> str | None``: its markdown, or None where the
payload has nothing to show; ``load(name)`` is another experiment's payload at the same budget (None if absent).
The catalogue names each experiment's renderer."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import stats
from .levers import LEVER_BASES, LEVER_LABELS
from .paper import (
    AUTHORS_RESULTS_MT10R,
    PAPER_AVERAGES_A1,
    PAPER_MT10R_BUDGET,
    PAPER_MT10R_STEPS,
    PAPER_STATED_SAMPLES,
    PAPER_TABLE_A1,
    PAPER_TABLE_III,
    PAPER_TABLE_VI,
    PAPER_TABLE_VII,
)


def _pct(x) -> str:
    return "—" if x is None else f"{100 * x:.0f}%"


def _held_out(r: dict) -> str:
    """A seed-table row's held-out success: mean ± std and min–max, two cells."""
    return (f"{_pct(r['held_out_mean'])} ± {100 * r['held_out_std']:.0f} | "
            f"{_pct(r['held_out_min'])}–{_pct(r['held_out_max'])}")


def _training(r: dict) -> str:
    return f"{_pct(r['mean'])} ± {100 * r['std']:.0f}"


def _difference(r: dict, base: dict, label: str | None = None) -> str:
    """One line: a group's held-out success against a baseline group's, and whether it is inside the spread."""
    diff, se = stats.difference(r, base)
    verdict = stats.verdict(r, base)
    return f"- {label or r['group']}: {100 * diff:+.1f} points (standard error {100 * se:.1f}): {verdict}."


def _initial_genes(config: dict) -> str:
    scale = config["algorithm"]["init_weight_scale"]
    return "uniform over the box" if scale == 0 else f"box centre ± {scale:g}"


def _config_of(payload: dict, group: str) -> dict:
    """The configuration of a group's first run (its runs differ only in the seed)."""
    return next(s["config"] for n, s in payload["runs"].items() if stats.group(n) == group)


def _seed_list(runs: dict, group: str) -> str:
    return _seed_range(stats.seeds_of(runs, group))


def _seed_range(seeds: list[int]) -> str:
    if len(seeds) > 1 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}–{seeds[-1]}"
    return ", ".join(map(str, seeds))


def rq1(payload: dict, budget: str, load) -> str | None:
    s = payload["runs"].get("twins")
    if s is None:
        return None
    out = [f"### RQ1: success per task, twins ({budget}; paper's Table III beside)\n",
           "| task | twin #1 | twin #2 | paper twin #1 | paper twin #2 |\n|---|---|---|---|---|"]
    half = len(s["tasks"]) // 2
    for i, task in enumerate(s["tasks"][:half]):
        p = PAPER_TABLE_III.get(task, (None, None))
        out.append(f"| {task} | {_pct(s['best_success'][i])} | {_pct(s['best_success'][i + half])} | "
                   f"{p[0]}% | {p[1]}% |")
    out.append(f"\n{s['generations']} generations, {s['env_steps']:,} env steps, {s['wall_s']:.0f} s.\n")
    return "\n".join(out)


def rq2(payload: dict, budget: str, load) -> str:
    runs = payload["runs"]
    out = [f"### RQ2: MT10 success per task ({budget}; paper's Table A.1, A-MFEA-RL, beside)\n",
           "| task | MT-10 (ours) | MT-10-R (ours) | MT-10 (paper) | MT-10-R (paper) |\n|---|---|---|---|---|"]
    fixed, rnd = runs.get("mt10_fixed"), runs.get("mt10_random")
    for i, task in enumerate((fixed or rnd)["tasks"]):
        p = PAPER_TABLE_A1.get(task, (None, None))
        out.append(f"| {task} | {_pct(fixed['best_success'][i]) if fixed else '—'} | "
                   f"{_pct(rnd['best_success'][i]) if rnd else '—'} | {p[0]}% | {p[1]}% |")
    out.append(f"| **mean** | {_pct(fixed['mean_best_success']) if fixed else '—'} | "
               f"{_pct(rnd['mean_best_success']) if rnd else '—'} | {PAPER_AVERAGES_A1['MT-10']}% | "
               f"{PAPER_AVERAGES_A1['MT-10-R']}% |")
    for name, s in runs.items():
        out.append(f"\n{name}: {s['generations']} generations, {s['env_steps']:,} env steps, {s['wall_s']:.0f} s.")
    out.append("")
    return "\n".join(out)


def rq3(payload: dict, budget: str, load) -> str | None:
    s = payload["runs"].get("mt50")
    if s is None:
        return None
    solved = [t for t, v in zip(s["tasks"], s["best_success"]) if v > 0]
    return (f"### RQ3: MT50 ({budget}, reduced)\n\n"
            f"Mean best success {_pct(s['mean_best_success'])} (paper, MT-50: {PAPER_AVERAGES_A1['MT-50']}%) after "
            f"{s['generations']} generations, {s['env_steps']:,} env steps, {s['wall_s']:.0f} s; solved "
            f"({len(solved)}): {', '.join(t.removesuffix('-v3') for t in solved)}.\n")


def rq4(payload: dict, budget: str, load) -> str | None:
    if not payload.get("table"):
        return None
    out = [f"### RQ4: variants at an equal env-step budget ({budget}, MT10 fixed goals; paper's Table VI, "
           "MT-10-R, beside)\n",
           "| variant | seeds | mean success | ± std | min–max | env steps per run | paper (MT-10-R) |",
           "|---|---|---|---|---|---|---|"]
    for r in payload["table"]:
        paper = PAPER_TABLE_VI.get(r["variant"])
        out.append(f"| {r['variant']} | {r['seeds']} | {_pct(r['mean'])} | {100 * r['std']:.0f} | "
                   f"{_pct(r['min'])}–{_pct(r['max'])} | {r['env_steps']:,} | "
                   f"{'—' if paper is None else f'{paper}%'} |")
    out.append("")
    return "\n".join(out)


def rq4r(payload: dict, budget: str, load) -> str | None:
    if not payload.get("table"):
        return None
    rows = [r for r in payload["table"] if "held_out_mean" in r]
    out = [f"### RQ4 on randomized goals: held-out success of the variants ({budget}, MT-10-R, equal env steps; "
           "paper's Table VI beside)\n",
           "| runs | variant | RMP update | seeds | held-out success mean ± std | min–max | "
           "training success mean ± std | env steps per run | paper, Table VI (MT-10-R) | authors' results file |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        same = r["group"] == r["variant"]
        paper = PAPER_TABLE_VI.get(r["variant"]) if same else None
        authors = AUTHORS_RESULTS_MT10R.get(r["variant"]) if same else None
        update = r["rmp_update"] if r["variant"] in ("adaptive", "improved") else "—"
        out.append(f"| {r['group']} | {r['variant']} | {update} | {r['seeds']} | {_held_out(r)} | {_training(r)} | "
                   f"{r['env_steps']:,} | {'—' if paper is None else f'{paper}%'} | "
                   f"{'—' if authors is None else f'{authors}%'} |")
    table, file = PAPER_TABLE_VI, AUTHORS_RESULTS_MT10R
    out.append("\nThe paper's Table VI and the authors' results file label the two fixed-rmp columns the other way "
               f"round (no transfer {table['no_transfer']} / full transfer {table['full_transfer']} in the table, "
               f"FULL0 {file['no_transfer']} / FULL1 {file['full_transfer']} in the file).")
    base = next((r for r in rows if r["group"] == "adaptive"), None)
    if base:
        out.append("\nEach difference from `adaptive` in held-out success, with its standard error over seeds "
                   "(a difference under two standard errors is inside the spread):\n")
        out += [_difference(r, base) for r in rows if r is not base]
    by = {r["group"]: r for r in rows}
    pairs = [(by[g], by[g.removesuffix("_reference")]) for g in by
             if g.endswith("_reference") and g.removesuffix("_reference") in by]
    if pairs:
        out.append("\nThe RMP update alone (the same variant under the authors' directional update against the "
                   "symmetric one):\n")
        out += [_difference(a, b, f"{a['group']} against {b['group']}") for a, b in pairs]
    out.append("")
    return "\n".join(out)


def network(payload: dict, budget: str, load) -> str | None:
    """The tanh network with the symmetric update against ``--preset reference``, and the preset against rq4r's
    ``adaptive_reference`` (same update and SBX, tanh network), which leaves the network and the initial genes as
    the only difference."""
    if not payload.get("table"):
        return None
    rq4r_payload = load("rq4r")
    rows = [r for r in payload["table"] if "held_out_mean" in r]
    out = [f"### Network and search: the tanh network against the authors' configuration (`--preset reference`), "
           f"randomized goals ({budget})\n",
           "| runs | network | initial genes | RMP update | SBX | seeds | held-out success mean ± std | min–max | "
           "training success mean ± std | env steps per run |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        c = _config_of(payload, r["group"])
        out.append(f"| {r['group']} | {c['space']['activation']} | {_initial_genes(c)} | {r['rmp_update']} | "
                   f"{c['algorithm']['sbx_variant']} | {r['seeds']} | {_held_out(r)} | {_training(r)} | "
                   f"{r['env_steps']:,} |")
    by = {r["group"]: r for r in rows}
    out.append("\nHeld-out success, differences with their standard error over seeds (under two standard errors: "
               "inside the spread):\n")
    for a, b, what in (("reference", "tanh", "network, initial genes and RMP update"),
                       ("reference_centre", "tanh", "network and RMP update"),
                       ("reference_centre", "reference", "initial genes alone")):
        if a in by and b in by:
            out.append(_difference(by[a], by[b], f"{a} against {b} ({what})"))
    alone = next((r for r in (rq4r_payload or {}).get("table", []) if r["group"] == "adaptive_reference"), None)
    if alone and "held_out_mean" in alone:
        genes = _initial_genes(_config_of(rq4r_payload, "adaptive_reference"))
        for a, what in (("reference", "network and initial genes"), ("reference_centre", "network alone")):
            if a in by:
                out.append(_difference(by[a], alone, f"{a} against rq4r's adaptive_reference (tanh network, genes "
                                                     f"{genes}, the same RMP update and SBX: {what})"))
    tanh_runs = [n for n in payload["runs"] if stats.group(n) == "tanh"]
    same = [n for n in tanh_runs if rq4r_payload and rq4r_payload["runs"].get(n.replace("tanh", "adaptive"), {})
            .get("held_out_success") == payload["runs"][n]["held_out_success"]]
    if same:
        out.append(f"\nThe tanh runs repeat rq4r's adaptive runs (same settings and seeds): {len(same)} of "
                   f"{len(tanh_runs)} give the same held-out success to the last episode.")
    out.append("")
    return "\n".join(out)


def levers(payload: dict, budget: str, load) -> str | None:
    """Held-out success of each lever against the defaults on the same seeds, by the project's spread rule. (No
    wall-clock column: these runs shared the machine with other work.)"""
    if not payload.get("table"):
        return None
    rows = [r for r in payload["table"] if "held_out_mean" in r]
    out = [f"### Sample-efficiency levers at the default demo budget (MT10; {budget})\n",
           "| lever | what it changes | seeds | held-out success mean ± std | min–max | training success mean ± std | "
           "env steps per run |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['group']} | {LEVER_LABELS.get(r['group'], '')} | {r['seeds']} | {_held_out(r)} | "
                   f"{_training(r)} | {r['env_steps']:,} |")
    if any(r["group"] == "default" for r in rows):
        out.append("\nHeld-out success against the defaults on the same seeds, with the standard error over seeds "
                   "(under two standard errors: inside the spread, not kept):\n")
        runs = payload["runs"]
        out += [_difference(r, stats.on_seeds_of(runs, "default", r["group"]),
                            f"{r['group']} (seeds {_seed_list(runs, r['group'])})")
                for r in rows if r["group"] != "default"]
    out += _against_bases(payload["runs"], {r["group"] for r in rows})
    out += _validation_pairs(payload["runs"])
    return "\n".join(out) + "\n"


def _against_bases(runs: dict, groups: set[str]) -> list[str]:
    """Each lever that extends another against that one, on the seeds both ran."""
    pairs = [(name, base) for name, base in LEVER_BASES.items() if name in groups and base in groups]
    if not pairs:
        return []
    out = ["\nHeld-out success of the levers that extend another against that one, on the seeds both ran (the same "
           "rule):\n"]
    for name, base in pairs:
        common = sorted(set(stats.seeds_of(runs, name)) & set(stats.seeds_of(runs, base)))
        if not common:
            continue
        r = {**stats.on_seeds_of(runs, name, base), "group": name}
        out.append(_difference(r, stats.on_seeds_of(runs, base, name),
                               f"{name} against {base} (seeds {_seed_range(common)})"))
    return out


def _validation_pairs(runs: dict) -> list[str]:
    """Deployment by validation judged on its own runs: each run's deployed policies against its best by fitness,
    both by Metaworld's evaluation (a paired difference: the same populations)."""
    paired = {n: s for n, s in runs.items() if s.get("held_out_success_by_fitness") is not None}
    if not paired:
        return []
    out = ["\nDeployment by validation against the best by fitness of the same runs (held-out success of both, "
           "per seed; the paired difference with its standard error, by the same two-standard-error rule):\n"]
    for name, group in stats.by_group(paired).items():
        seeds = ", ".join(f"seed {stats.seed(n) if n != name else 0}: {_pct(s['held_out_success'])} against "
                          f"{_pct(s['held_out_success_by_fitness'])}" for n, s in paired.items()
                          if stats.group(n) == name)
        mean, se, verdict = stats.paired_verdict([s["held_out_success"] - s["held_out_success_by_fitness"]
                                                  for s in group])
        out.append(f"- {name} ({seeds}): {100 * mean:+.1f} points (standard error {100 * se:.1f}): {verdict}.")
    return out


def init(payload: dict, budget: str, load) -> str | None:
    """Per network and initial genes, how many seeds solved the task and the success rates."""
    if not payload.get("table"):
        return None
    out = [f"### Initial genes on one task: reach-v3, fixed goal, P_k 16, 20 generations ({budget})\n",
           "| runs | network | initial genes | seeds | seeds solved (training) | held-out success mean ± std | "
           "env steps per run |", "|---|---|---|---|---|---|---|"]
    for r in payload["table"]:
        c = _config_of(payload, r["group"])
        solved = sum(s["mean_best_success"] == 1.0 for n, s in payload["runs"].items()
                     if stats.group(n) == r["group"])
        held = f"{_pct(r['held_out_mean'])} ± {100 * r['held_out_std']:.0f}" if "held_out_mean" in r else "—"
        out.append(f"| {r['group']} | {c['space']['activation']} | {_initial_genes(c)} | {r['seeds']} | "
                   f"{solved} of {r['seeds']} | {held} | {r['env_steps']:,} |")
    out.append("")
    return "\n".join(out)


def rq1r(payload: dict, budget: str, load) -> str | None:
    sep, runs = payload.get("twin_separation"), payload["runs"]
    if not sep:
        return None
    out = [f"### RQ1 on randomized goals: do twins find each other? ({budget})\n",
           "| run | RMP update | final RMP, twin pairs | final RMP, other pairs | improving crossovers, twin pairs | "
           "improving crossovers, other pairs | held-out success | training success |",
           "|---|---|---|---|---|---|---|---|"]
    for name, t in sep.items():
        s = runs[name]
        out.append(f"| {name} | {s['config']['algorithm'].get('rmp_update', 'symmetric')} | {t['rmp_twin_mean']:.3f} | "
                   f"{t['rmp_other_mean']:.3f} | {100 * t['improving_rate_twin']:.1f}% of {t['crossovers_twin']:,} | "
                   f"{100 * t['improving_rate_other']:.1f}% of {t['crossovers_other']:,} | "
                   f"{_pct(s['held_out_success'])} | {_pct(s['mean_best_success'])} |")
    out.append("\nOver seeds, twin pairs minus the other pairs (mean ± std; t = mean / standard error; seeds where "
               "the twin pairs are ahead):\n")
    separations = {}
    for name, ts in stats.by_group(sep).items():
        rmp = np.array([t["rmp_twin_mean"] - t["rmp_other_mean"] for t in ts])
        rate = np.array([t["improving_rate_twin"] - t["improving_rate_other"] for t in ts])
        separations[name] = (rmp, rate)
        parts = []
        for label, d, scale, digits, unit in (("final RMP", rmp, 1, 3, ""),
                                              ("improving share", rate, 100, 1, " points")):
            mean, std = stats.spread(d)
            t_value = mean / (std / np.sqrt(d.size)) if d.size > 1 and std > 0 else float("nan")
            parts.append(f"{label} {scale * mean:+.{digits}f} ± {scale * std:.{digits}f}{unit} (t = {t_value:.1f}; "
                         f"ahead in {int((d > 0).sum())} of {d.size})")
        out.append(f"- {name} ({len(ts)} seeds): " + "; ".join(parts) + ".")
    if len(separations) == 2:
        (a, (rmp_a, rate_a)), (b, (rmp_b, rate_b)) = separations.items()
        out.append(f"\n{b} against {a}, the separation itself (difference of means, standard error over seeds):\n")
        for label, x, y, scale, digits, unit in (("final RMP", rmp_b, rmp_a, 1, 3, ""),
                                                 ("improving share", rate_b, rate_a, 100, 1, " points")):
            diff, se = stats.difference(stats.seed_stats(x), stats.seed_stats(y), key="d")
            verdict = "inside the spread" if abs(diff) < 2 * se else ("larger" if diff > 0 else "smaller")
            out.append(f"- {label}: {scale * diff:+.{digits}f}{unit} (standard error {scale * se:.{digits}f}): "
                       f"{verdict}.")
    out.append("")
    return "\n".join(out)


def rq5(payload: dict, budget: str, load) -> str:
    out = [f"### RQ5: time per generation ({budget}; paper's Table VII beside)\n",
           "| setting | population | train_time s | eval_time s | train/eval | paper train s | paper eval s |",
           "|---|---|---|---|---|---|---|"]
    for name, s in payload["runs"].items():
        p = PAPER_TABLE_VII.get(name, (None, None))
        pop = len(s["tasks"]) * s["config"]["algorithm"]["pop_per_task"]
        out.append(f"| {name} ({len(s['tasks'])} tasks) | {pop} | {s['train_time']:.3f} | {s['eval_time']:.2f} | "
                   f"{100 * s['train_time'] / max(s['eval_time'], 1e-9):.1f}% | {p[0]} | {p[1]} |")
    out.append("")
    return "\n".join(out)


def generalization(payload: dict, budget: str, load) -> str:
    runs = payload["runs"]
    out = [f"### Generalization: held-out success by Metaworld's own evaluation ({budget})\n",
           "| run | goals | variant | held-out success | training success | generations | env steps "
           "(training) | held-out episodes per task | evolution min | held-out success per 10⁶ env steps | "
           "held-out success per evolution hour |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in runs.items():
        evaluation = s["config"]["evaluation"]
        bonus = evaluation["early_success_bonus"]
        search = s["config"]["algorithm"].get("search", "ga")
        variant = ((f"{search} " if search != "ga" else "") + s["config"]["algorithm"]["variant"]
                   + (f" + early-success bonus {bonus:g}" if bonus else "")
                   + (" + progress fitness" if evaluation.get("fitness", "return") == "progress" else "")
                   + (" + phase policies" if s["config"]["space"].get("activation") == "phase" else ""))
        out.append(f"| {name} | {evaluation['goals']} | {variant} | {_pct(s['held_out_success'])} | "
                   f"{_pct(s['mean_best_success'])} | {s['generations']} | {s['env_steps']:,} | "
                   f"{s['held_out_episodes']} | {s['wall_s'] / 60:.0f} | "
                   f"{s['held_out_success'] / (s['env_steps'] / 1e6):.3f} | "
                   f"{s['held_out_success'] / (s['wall_s'] / 3600):.2f} |")
    out.append("")
    seed0 = {n: s for n, s in runs.items() if stats.seed0(n) and s.get("held_out_success_per_task")}
    if seed0:
        tasks = next(iter(seed0.values()))["tasks"]
        out.append("Held-out success per task (seed 0):\n")
        out.append("| run | " + " | ".join(t.removesuffix("-v3") for t in tasks) + " |")
        out.append("|---|" + "---|" * len(tasks))
        for name, s in seed0.items():
            out.append(f"| {name} | " + " | ".join(_pct(v) for v in s["held_out_success_per_task"]) + " |")
        out.append("")
        seeded = {name: np.array([r["held_out_success_per_task"] for r in group_runs])
                  for name, group_runs in stats.by_group(runs).items()
                  if len(group_runs) >= 3 and all(r.get("held_out_success_per_task") for r in group_runs)}
        if seeded:
            out.append("Held-out success per task over seeds (groups of three seeds or more: the mean, and the "
                       "lowest–highest seed):\n")
            out.append("| runs | seeds | " + " | ".join(t.removesuffix("-v3") for t in tasks) + " |")
            out.append("|---|---|" + "---|" * len(tasks))
            for name, per_task in seeded.items():
                out.append(f"| {name} | {len(per_task)} | " + " | ".join(
                    f"{_pct(col.mean())} ({_pct(col.min())}–{_pct(col.max())})" for col in per_task.T) + " |")
            out.append("")
    out.append("Over seeds (a run without `_s<k>` is seed 0):\n")
    out.append("| runs | seeds | held-out success mean ± std | min–max | training success mean |")
    out.append("|---|---|---|---|---|")
    spreads = {}
    for name, group_runs in stats.by_group(runs).items():
        held = np.array([r["held_out_success"] for r in group_runs])
        mean, std = stats.spread(held)
        spreads[name] = {"group": name, "seeds": len(group_runs), "held_out_mean": mean, "held_out_std": std}
        out.append(f"| {name} | {len(group_runs)} | {_pct(mean)} ± {100 * std:.0f} | "
                   f"{_pct(held.min())}–{_pct(held.max())} | "
                   f"{_pct(np.mean([r['mean_best_success'] for r in group_runs]))} |")
    several = [g for g in spreads.values() if g["seeds"] > 1 and g["group"] != "fixed"]
    if "fixed" in spreads and spreads["fixed"]["seeds"] > 1 and several:
        out.append("\nHeld-out success against `fixed`, with the standard error over seeds (under two standard "
                   "errors: inside the spread):\n")
        out += [_difference(g, spreads["fixed"]) for g in several]
    elif len(seeded := [g for g in spreads.values() if g["seeds"] >= 3]) > 1:  # no baseline run: each pair
        out.append("\nHeld-out success between the groups of three seeds or more, with the standard error over "
                   "seeds (under two standard errors: inside the spread):\n")
        out += [_difference(a, b, f"{a['group']} against {b['group']}")
                for i, b in enumerate(seeded) for a in seeded[i + 1:]]
    out.append("")
    return "\n".join(out)


def ladder(payload: dict, budget: str, load) -> str:
    out = [f"### Budget ladder: MT10 fixed goals ({budget})\n",
           "| fitness | mean best success (training) | tasks solved | solved | generations | env steps | "
           "evolution s |", "|---|---|---|---|---|---|---|"]
    for name, s in payload["runs"].items():
        label = "median return (paper)" if name == "return" else "return + early-success bonus 10"
        solved = ", ".join(t.removesuffix("-v3") for t, v in zip(s["tasks"], s["best_success"]) if v > 0)
        out.append(f"| {label} | {_pct(s['mean_best_success'])} | {sum(v > 0 for v in s['best_success'])}/10 | "
                   f"{solved} | {s['generations']} | {s['env_steps']:,} | {s['wall_s']:.0f} |")
    out.append("")
    return "\n".join(out)


def budgets(budgets: dict) -> str:
    """The budgets against the paper's: env steps of one MT10 run with fixed goals (P_k x K x (generations + 1) x
    S x E; a randomized-goal run of half the generations costs the same) and per evaluated individual."""
    out = ["| budget | P_k | generations | S | E | env steps per MT10 run | paper's MT-10-R ÷ this | "
           "env steps per evaluation | paper's (E 300 × S 200) ÷ this |", "|---|---|---|---|---|---|---|---|---|"]
    for name, b in budgets.items():
        if name == "tiny":
            continue
        run = 10 * b.pop_per_task * (b.generations + 1) * b.steps * b.episodes
        per = b.steps * b.episodes
        paper_per = PAPER_MT10R_BUDGET["episodes"] * PAPER_MT10R_BUDGET["steps"]
        out.append(f"| {name} | {b.pop_per_task} | {b.generations} | {b.steps} | {b.episodes} | {run:,} | "
                   f"{PAPER_MT10R_STEPS / run:,.0f} | {per:,} | {paper_per / per:,.0f} |")
    factors = " × ".join(str(v) for v in PAPER_MT10R_BUDGET.values())
    out.append(f"\nThe paper's budget, two ways: the text below Table II states {PAPER_STATED_SAMPLES:.0e} processed "
               f"samples; Table II's settings imply {factors} = {PAPER_MT10R_STEPS:.2e} env steps for an "
               "MT-10-R run. The authors' episodes end at the first success, so the second is an upper bound; the "
               "paper does not say how the first was counted. The ratios above use the second.\n")
    return "\n".join(out)


def commands(experiments: dict, budget: str, docs: Path) -> str:
    """One row per experiment with committed results at ``budget``: its command, runs and evolution time."""
    out = ["| experiment | command | runs | evolution time here, all runs |", "|---|---|---|---|"]
    for name, experiment in experiments.items():
        path = docs / "results" / f"{name}_{budget}.json"
        if not path.exists():
            continue
        runs = json.loads(path.read_text())["runs"]
        wall = sum(s["wall_s"] for s in runs.values())
        out.append(f"| {name} | `python -m amfea_ros.experiments run {name} --budget {budget}` | "
                   f"{len(runs)} of {len(experiment.runs)}: {', '.join(runs)} | {wall / 60:.1f} min |")
    return "\n".join(out) + "\n"
