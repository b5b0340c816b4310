"""Statistics over runs: groups of seeds, their spread, the project's rule for a difference beyond it, and the twin
analysis of RQ1.

A group is the run name without its ``_s<seed>`` suffix (``random_s3`` is seed 3 of ``random``; a name without the
suffix is seed 0)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..runlog import RunPaths, read_records


def seed0(run_name: str) -> bool:
    """A run of seed 0: no ``_s<k>`` suffix, or ``_s0``."""
    return not re.search(r"_s[1-9]\d*$", run_name)


def group(run_name: str) -> str:
    return re.sub(r"_s\d+$", "", run_name)


def seed(run_name: str) -> int:
    return int(run_name.rsplit("_s", 1)[1])


def by_group(by_run: dict[str, dict]) -> dict[str, list[dict]]:
    """Per-run values gathered by group of runs, in order of appearance."""
    groups: dict[str, list[dict]] = {}
    for name, value in by_run.items():
        groups.setdefault(group(name), []).append(value)
    return groups


def spread(values) -> tuple[float, float]:
    """Mean and sample standard deviation (0 for one value)."""
    values = np.asarray(values, dtype=float)
    return float(values.mean()), float(values.std(ddof=1)) if values.size > 1 else 0.0


def seed_table(summaries: dict) -> list[dict]:
    """One row per group of complete runs, in the order the groups first appear: training success, and held-out
    success where every run of the group measured it, as mean and sample std over seeds."""
    groups = by_group({name: s for name, s in summaries.items() if s.get("complete", True)})
    rows = []
    for name, runs in groups.items():
        algorithm = runs[0]["config"]["algorithm"]
        train = [s["mean_best_success"] for s in runs]
        held = [s["held_out_success"] for s in runs if s.get("held_out_success") is not None]
        mean, std = spread(train)
        row = {"variant": algorithm["variant"], "group": name, "seeds": len(runs),
               "rmp_update": algorithm.get("rmp_update", "symmetric"),
               "mean": mean, "std": std, "min": float(min(train)), "max": float(max(train)),
               "env_steps": int(np.mean([s["env_steps"] for s in runs]))}
        if len(held) == len(runs):
            row["held_out_mean"], row["held_out_std"] = spread(held)
            row["held_out_min"] = float(min(held))
            row["held_out_max"] = float(max(held))
        rows.append(row)
    return rows


def seeds_of(runs: dict, name: str) -> list[int]:
    """The seeds of a group's complete runs."""
    return sorted(seed(n) for n, s in runs.items() if group(n) == name and s.get("complete", True))


def on_seeds_of(runs: dict, baseline: str, name: str) -> dict:
    """The ``baseline`` group's row of :func:`seed_table` over the seeds that group ``name`` ran."""
    seeds = set(seeds_of(runs, name))
    same = {n: s for n, s in runs.items() if group(n) == baseline and seed(n) in seeds}
    return seed_table(same)[0]


def seed_stats(values: np.ndarray) -> dict:
    """A per-seed quantity as :func:`difference` reads a group (key ``d``)."""
    mean, std = spread(values)
    return {"d_mean": mean, "d_std": std, "seeds": values.size}


def difference(a: dict, b: dict, key: str = "held_out") -> tuple[float, float]:
    """Difference of two groups' means and its standard error (sqrt(s_a^2/n_a + s_b^2/n_b))."""
    diff = a[f"{key}_mean"] - b[f"{key}_mean"]
    se = float(np.sqrt(a[f"{key}_std"] ** 2 / a["seeds"] + b[f"{key}_std"] ** 2 / b["seeds"]))
    return diff, se


def verdict(a: dict, b: dict, key: str = "held_out") -> str:
    """The project's spread rule: a difference under two standard errors is inside the spread; fewer than three
    seeds on either side give no spread to compare against."""
    diff, se = difference(a, b, key)
    if min(a["seeds"], b["seeds"]) < 3:  # two seeds' standard deviation is no measure of the spread
        return "too few seeds to compare against a spread"
    if abs(diff) < 2 * se:
        return "inside the spread"
    return f"better than {b['group']}" if diff > 0 else f"worse than {b['group']}"


def paired_verdict(differences) -> tuple[float, float, str]:
    """The spread rule for per-seed differences of two deployments of the same runs: their mean, its standard
    error, and the verdict (under two standard errors: inside the spread; fewer than three seeds: no spread)."""
    d = np.asarray(differences, dtype=float)
    mean, std = spread(d)
    se = std / np.sqrt(d.size)
    if d.size < 3:
        return mean, se, "too few seeds to compare against a spread"
    if abs(mean) < 2 * se:
        return mean, se, "inside the spread"
    return mean, se, "better" if mean > 0 else "worse"


def twin_separation(out: Path) -> dict:
    """Do the twins of RQ1 (task i and task i + K/2 are the same task) find each other? From a run's log: the final
    RMP per layer averaged over twin pairs and over the other off-diagonal pairs, and the share of crossovers that
    improved the child (summed over the run), for twin pairs and for the others."""
    records = read_records(RunPaths(out).log)
    k = len(records[-1]["tasks"])
    half = k // 2
    twin = np.zeros((k, k), dtype=bool)
    twin[np.arange(half), np.arange(half) + half] = True
    twin[np.arange(half) + half, np.arange(half)] = True
    other = ~twin & ~np.eye(k, dtype=bool)
    rmp = np.asarray(records[-1]["rmp"], dtype=float)
    improved = sum(np.asarray(r["improvements"]) for r in records if "improvements" in r)
    crossed = sum(np.asarray(r["crossovers"]) for r in records if "crossovers" in r)
    rate = {name: float(improved[sel].sum() / max(1, crossed[sel].sum()))
            for name, sel in (("twin", twin), ("other", other))}

    def mean_valid(values: np.ndarray):  # entries beyond either task's depth are 0 and never updated
        valid = values > 0
        return float(values[valid].mean()) if valid.any() else None

    return {"rmp_twin": [mean_valid(rmp[twin][:, layer]) for layer in range(rmp.shape[2])],
            "rmp_other": [mean_valid(rmp[other][:, layer]) for layer in range(rmp.shape[2])],
            "rmp_twin_mean": mean_valid(rmp[twin]), "rmp_other_mean": mean_valid(rmp[other]),
            "improving_rate_twin": rate["twin"], "improving_rate_other": rate["other"],
            "crossovers_twin": int(crossed[twin].sum()), "crossovers_other": int(crossed[other].sum())}
