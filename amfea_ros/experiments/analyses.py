"""What ``report`` adds to an experiment's payload beyond its run summaries: each analysis takes the report's
context and the payload, and adds its key (or a figure). An experiment names its analyses in the catalogue."""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

from . import stats


@dataclass(frozen=True)
class Context:
    experiment: str
    budget: str
    folders: dict[str, Path]
    """The run folder of every summarised run, by run name (a run whose folder is gone has none)."""
    figures: Path
    """The experiment's figures folder in the docs."""
    committed: dict
    """The payload committed before this report (empty if none): what a run whose folder is gone keeps."""


def can_draw() -> bool:
    """Whether matplotlib (the optional ``analysis`` extra) is there to draw figures."""
    return importlib.util.find_spec("matplotlib") is not None


def seed_table(context: Context, payload: dict) -> None:
    """``table``: one row per group of seeds (:func:`.stats.seed_table`)."""
    payload["table"] = stats.seed_table(payload["runs"])


def held_out_figure(context: Context, payload: dict) -> None:
    """The held-out curves of the seed-0 runs against env steps and evolution time (with matplotlib)."""
    if not payload["runs"] or not can_draw():
        return
    from ..figures import held_out_curves

    context.figures.mkdir(parents=True, exist_ok=True)
    held_out_curves({n: s["held_out_curve"] for n, s in payload["runs"].items() if stats.seed0(n)},
                    context.figures / "held_out_curve.png",
                    f"{context.experiment} {context.budget}: held-out success")


def twins(context: Context, payload: dict) -> None:
    """``twin_separation``: per run, the RMP and the improving crossovers of twin pairs against the others (a run
    whose folder is gone keeps its committed one)."""
    kept = context.committed.get("twin_separation", {})
    payload["twin_separation"] = {
        name: stats.twin_separation(context.folders[name]) if name in context.folders else kept[name]
        for name in payload["runs"] if name in context.folders or name in kept}


def twins_figure(context: Context, payload: dict) -> None:
    """The twin separation over seeds, one line per seed (with matplotlib)."""
    if not payload.get("twin_separation") or not can_draw():
        return
    from ..figures import twin_separation

    context.figures.mkdir(parents=True, exist_ok=True)
    twin_separation(stats.by_group(payload["twin_separation"]), context.figures / "twin_separation.png",
                    f"{context.experiment} {context.budget}: twin pairs against the other pairs, one line per seed")
