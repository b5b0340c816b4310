"""Figures of a run, rendered from its run log (matplotlib, PNG):

- ``transfer_bubbles.png`` — the transfer bubble matrix of the paper's Fig. 3: helping task (x) × helped task (y),
  one bubble per layer, its area the number of crossovers through that layer that improved the helped task's child
  over its parent, summed over the run; the diagonal holds the own-task (intra-task) crossovers, outlined in black;
- ``rmp_final.png`` — the final RMP tensor as one K × K heatmap per layer;
- ``rmp_generations.png`` — per layer, every task pair's rmp over generations (rows: pairs k -> k');
- ``success.png`` — best success per task over generations, and the mean against env steps: training success and,
  where the log has it, held-out success by Metaworld's own evaluation.

    python -m amfea_ros.figures runs/mt10                # writes the PNGs into runs/mt10/figures/
    python -m amfea_ros.figures runs/mt10 --out docs/figures/mt10
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .runlog import RunPaths, read_records

FIGURES = ("transfer_bubbles.png", "rmp_final.png", "rmp_generations.png", "success.png")
DPI = 90


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only, no display needed
    import matplotlib.pyplot as plt

    return plt


def _labels(tasks: list[str]) -> list[str]:
    short = [t.removesuffix("-v3") for t in tasks]
    return [f"{s} #{short[:i].count(s) + 1}" if short.count(s) > 1 else s for i, s in enumerate(short)]


def transfer_counts(records: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Summed (improvements, crossovers) per (helped, helping, layer) over the run."""
    improved = sum(np.asarray(r["improvements"], dtype=np.int64) for r in records if "improvements" in r)
    crossed = sum(np.asarray(r["crossovers"], dtype=np.int64) for r in records if "crossovers" in r)
    return np.asarray(improved), np.asarray(crossed)


def transfer_bubbles(records: list[dict], path: Path, title: str = "") -> None:
    plt = _pyplot()
    tasks = _labels(records[-1]["tasks"])
    improved, _ = transfer_counts(records)
    k, _, layers = improved.shape
    fig, ax = plt.subplots(figsize=(max(6.5, 2.5 + 0.75 * k), max(4.5, 1.5 + 0.6 * k)))
    colors = plt.get_cmap("viridis")(np.linspace(0.05, 0.9, layers))
    top = max(1, int(improved.max(initial=1)))
    for layer in range(layers):
        xs, ys, sizes, edges = [], [], [], []
        for helped in range(k):
            for helping in range(k):
                n = improved[helped, helping, layer]
                if n > 0:
                    xs.append(helping + (layer - (layers - 1) / 2) * 0.8 / layers)
                    ys.append(helped)
                    sizes.append(400.0 * n / top)
                    edges.append(1.0 if helped == helping else 0.0)
        ax.scatter(xs, ys, s=sizes, color=colors[layer], alpha=0.75, label=f"layer {layer + 1}", edgecolors="black",
                   linewidths=edges)
    ax.set_xticks(range(k), tasks, rotation=60, ha="right")
    ax.set_yticks(range(k), tasks)
    ax.set_xlim(-0.6, k - 0.4)
    ax.set_ylim(k - 0.4, -0.6)
    ax.set_xlabel("helping task")
    ax.set_ylabel("helped task")
    ax.grid(True, alpha=0.2)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, markerscale=0.5, title="bubble area:\n"
              f"improving crossovers\n(largest = {top});\noutlined: own task", title_fontsize=8)
    ax.set_title(title or "Successful transfers per layer")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def rmp_final(records: list[dict], path: Path, title: str = "") -> None:
    plt = _pyplot()
    fig = plt.figure()
    draw_rmp(fig, np.asarray(records[-1]["rmp"], dtype=float), records[-1]["tasks"],
             title or f"RMP after generation {records[-1]['generation']}")
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def draw_rmp(fig, rmp: np.ndarray, task_names: list[str], title: str) -> None:
    """The K x K x L tensor as one heatmap tile per layer (row: task, column: mate task), magma over [0, 1]."""
    tasks = _labels(task_names)
    k, _, layers = rmp.shape
    cols = min(layers, 3)
    rows = -(-layers // cols)
    fig.set_size_inches(3.2 * cols + 1.2, 3.0 * rows + 0.6)
    axes = fig.subplots(rows, cols, squeeze=False)
    for layer in range(rows * cols):
        ax = axes[layer // cols][layer % cols]
        if layer >= layers:
            ax.axis("off")
            continue
        image = ax.imshow(rmp[:, :, layer], vmin=0, vmax=1, cmap="magma")
        ax.set_title(f"layer {layer + 1}", fontsize=9)
        ticks = range(k) if k <= 12 else []
        first_col, last_row = layer % cols == 0, layer // cols == rows - 1 or layer + cols >= layers
        ax.set_xticks(ticks, [tasks[i] for i in ticks] if last_row else [], rotation=90, fontsize=6)
        ax.set_yticks(ticks, [tasks[i] for i in ticks] if first_col else [], fontsize=6)
    fig.colorbar(image, ax=axes, shrink=0.7, label="rmp (row: task, column: mate task)")
    fig.suptitle(title)


def rmp_image(rmp: np.ndarray, task_names: list[str], title: str, dpi: int = 80) -> np.ndarray:
    """:func:`draw_rmp` as an RGB image (height x width x 3, uint8), without pyplot (safe off the main thread):
    what the evolver publishes for rqt_image_view."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure()
    canvas = FigureCanvasAgg(fig)
    draw_rmp(fig, np.asarray(rmp, dtype=float), task_names, title)
    fig.set_dpi(dpi)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


def rmp_generations(records: list[dict], path: Path, title: str = "") -> None:
    plt = _pyplot()
    tasks = _labels(records[-1]["tasks"])
    rmp = np.asarray([r["rmp"] for r in records], dtype=float)  # G x K x K x L
    gens = [r["generation"] for r in records]
    _, k, _, layers = rmp.shape
    pairs = [(a, b) for a in range(k) for b in range(k) if a != b]
    if not pairs:  # one task: there is no inter-task entry to show
        fig, ax = plt.subplots(figsize=(5, 2))
        ax.axis("off")
        ax.text(0.5, 0.5, "a single task: no inter-task rmp", ha="center", va="center")
        fig.savefig(path, dpi=DPI)
        plt.close(fig)
        return
    fig, axes = plt.subplots(1, layers, figsize=(2.6 * layers + 2.4, max(3.2, 1.8 + 0.09 * len(pairs))),
                             squeeze=False)
    fig.subplots_adjust(top=0.82, left=0.16, bottom=0.2)
    for layer in range(layers):
        ax = axes[0][layer]
        grid = np.array([[rmp[g, a, b, layer] for g in range(len(gens))] for a, b in pairs])
        image = ax.imshow(grid, vmin=0, vmax=1, aspect="auto", cmap="magma", interpolation="nearest",
                          extent=(gens[0] - 0.5, gens[-1] + 0.5, len(pairs) - 0.5, -0.5))
        ax.set_title(f"layer {layer + 1}", fontsize=9)
        ax.set_xlabel("generation")
        if layer == 0 and len(pairs) <= 40:
            ax.set_yticks(range(len(pairs)), [f"{tasks[a]} <- {tasks[b]}" for a, b in pairs], fontsize=6)
        elif layer == 0:
            ax.set_ylabel(f"{len(pairs)} task pairs (k, k')")
            ax.set_yticks([])
        else:
            ax.set_yticks([])
    fig.colorbar(image, ax=axes, shrink=0.8, label="rmp")
    fig.suptitle(title or "RMP of every task pair over generations")
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def success(records: list[dict], path: Path, title: str = "") -> None:
    plt = _pyplot()
    tasks = _labels(records[-1]["tasks"])
    gens = [r["generation"] for r in records]
    best = np.asarray([r["best_success"] for r in records], dtype=float)
    steps = np.asarray([r.get("env_steps_total", 0) for r in records], dtype=float)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.2))
    cmap = plt.get_cmap("tab20" if len(tasks) > 10 else "tab10")
    for k, name in enumerate(tasks):
        jitter = (k - len(tasks) / 2) * 0.004  # overlapping 0/1 lines stay visible
        a1.plot(gens, best[:, k] + jitter, color=cmap(k % cmap.N), lw=1.2, label=name)
    a1.set_xlabel("generation")
    a1.set_ylabel("success of the best individual")
    a1.set_ylim(-0.05, 1.05)
    if len(tasks) <= 12:
        a1.legend(fontsize=7, ncol=2)
    a2.plot(steps, best.mean(axis=1), color="k", label="training success (training goals)")
    held = [(r.get("env_steps_total", 0), r["held_out_success"]) for r in records if "held_out_success" in r]
    if held:
        a2.plot(*zip(*held), color="tab:red", marker="o", ms=3, label="held-out success (Metaworld's evaluation)")
    a2.legend(fontsize=7)
    a2.set_xlabel("env steps")
    a2.set_ylabel("mean over tasks")
    a2.set_ylim(-0.05, 1.05)
    a2.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    fig.suptitle(title or "Success per task")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def render(run_dir: str | Path, out_dir: str | Path | None = None, title: str = "") -> list[Path]:
    """Write every figure of ``run_dir``'s run log; returns the paths. Raises ValueError on an empty log."""
    run_dir = Path(run_dir)
    log = RunPaths(run_dir).log
    records = read_records(log)
    if not records:
        raise ValueError(f"{log} has no generation records")
    out = Path(out_dir) if out_dir is not None else RunPaths(run_dir).figures
    out.mkdir(parents=True, exist_ok=True)
    prefix = f"{title}: " if title else ""
    transfer_bubbles(records, out / FIGURES[0], prefix + "successful transfers per layer (diagonal: own task)")
    rmp_final(records, out / FIGURES[1], prefix + f"RMP after generation {records[-1]['generation']}")
    rmp_generations(records, out / FIGURES[2], prefix + "RMP of every task pair over generations")
    success(records, out / FIGURES[3], prefix + "success per task")
    return [out / name for name in FIGURES]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir")
    p.add_argument("--out", default=None, help="output folder (default: RUN_DIR/figures)")
    p.add_argument("--title", default="")
    a = p.parse_args(argv)
    for path in render(a.run_dir, a.out, a.title):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


PAPER_MT10R = (600 * 1001 * 300 * 200, 0.739)
"""The paper's MT-10-R point: env steps (600 individuals x 1001 evaluated generations x E 300 x S 200) and
A-MFEA-RL's success (Table VI)."""


def held_out_curves(curves: dict[str, list], path: Path, title: str = "") -> None:
    """Held-out success against training env steps (log scale), with the paper's MT-10-R point, and against
    evolution time where the points carry it. ``curves`` maps a run name to its ``[[env_steps, held_out_success,
    episodes(, evolution seconds)], ...]``."""
    plt = _pyplot()
    timed = any(len(p) > 3 for points in curves.values() for p in points)
    fig, axes = plt.subplots(1, 2 if timed else 1, figsize=(12.5 if timed else 7.5, 4.5), squeeze=False)
    ax = axes[0, 0]
    for name, points in curves.items():
        if points:
            ax.plot([p[0] for p in points], [p[1] for p in points], marker="o", ms=3, lw=1.2, label=name)
    ax.scatter([PAPER_MT10R[0]], [PAPER_MT10R[1]], marker="*", s=160, color="k", zorder=5,
               label="paper, MT-10-R (its own success measure)")
    ax.set_xscale("log")
    ax.set_xlabel("training env steps")
    ax.set_title(title or "Held-out success against env steps")
    if timed:
        wall = axes[0, 1]
        for name, points in curves.items():
            timed_points = [p for p in points if len(p) > 3]
            if timed_points:
                wall.plot([p[3] / 60 for p in timed_points], [p[1] for p in timed_points], marker="o", ms=3, lw=1.2,
                          label=name)
        wall.set_xlabel("evolution time (min, 2 cores)")
        wall.set_title("against evolution time (the paper reports none)")
    for a in axes[0]:
        a.set_ylim(-0.02, 1.0)
        a.set_ylabel("held-out success (Metaworld's evaluation)")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def twin_separation(groups: dict[str, list[dict]], path: Path, title: str = "") -> None:
    """RQ1 on randomized goals: per run, the final RMP and the share of improving crossovers over twin pairs
    against the other pairs (``experiments.twin_separation`` of each run), one line per seed; ``groups`` maps a
    group of runs (one configuration) to its runs' separations."""
    plt = _pyplot()
    panels = (("rmp_twin_mean", "rmp_other_mean", "final RMP (mean over pairs and layers)"),
              ("improving_rate_twin", "improving_rate_other", "share of crossovers improving the child"))
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 4.0))
    for ax, (twin, other, label) in zip(axes, panels):
        for g, (group, runs) in enumerate(groups.items()):
            shift = 0.08 * (g - (len(groups) - 1) / 2)
            for i, t in enumerate(runs):
                ax.plot([shift, 1 + shift], [t[other], t[twin]], color=f"C{g}", marker="o", ms=4, lw=1, alpha=0.8,
                        label=f"{group} ({len(runs)} seeds)" if i == 0 else None)
        ax.set_xticks([0, 1], ["other pairs", "twin pairs"])
        ax.set_xlim(-0.4, 1.4)
        ax.set_ylabel(label)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title or "Twin pairs against the other pairs (one line per seed)")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
