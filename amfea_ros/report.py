"""A run as one self-contained HTML page: its curves, its success per task, its RMP, its settings, its videos.

    python -m amfea_ros.report runs/latest                  # writes runs/latest/report.html
    python -m amfea_ros.report runs/latest -o run.html

Everything is inside the file (figures as PNG data, videos as MP4 or GIF data, no script, no link outside it), so it
opens without internet and can be mailed or attached as it is. It holds:

- held-out success (Metaworld's own evaluation) and training success against env steps, per task over generations
  (:func:`amfea_ros.figures.success`);
- the held-out success of every task at the end (``summary.json``);
- the RMP tensor per layer over generations and at the end, and the transfer bubbles (:mod:`amfea_ros.figures`);
- the run's settings (``config.json``) and what produced it: run id, starts, env steps, wall time;
- the videos of ``<run>/videos`` where they were rendered (``--videos``, or ``python -m amfea_ros.evaluate RUN
  --video <run>/videos``).

A result folder kept without its run log (``docs/results/<experiment>/<run>/``: config, summary, policies) gives the
page without the figures drawn from the log.
"""

from __future__ import annotations

import argparse
import base64
import html
import json
import sys
import tempfile
from pathlib import Path

from . import figures
from .runlog import RunPaths, read_records

VIDEO_TYPES = {".mp4": "video/mp4", ".gif": "image/gif"}

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.2em; margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; font-size: 0.9em; } td, th { border: 1px solid #ddd; padding: 2px 8px; }
th { background: #f4f4f4; text-align: left; } td.num { text-align: right; }
img.figure { max-width: 100%; display: block; margin: 1em 0; }
.videos { display: flex; flex-wrap: wrap; gap: 12px; } .videos figure { margin: 0; font-size: 0.8em; }
.bar { background: #4a8; height: 0.8em; display: inline-block; vertical-align: middle; }
"""


def data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode()}"


def _table(headers, rows) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in headers)
    body = "".join("<tr>" + "".join(cell for cell in row) + "</tr>" for row in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _td(value, num: bool = False) -> str:
    return f"<td{' class=num' if num else ''}>{html.escape(str(value))}</td>"


def success_table(summary: dict) -> str:
    per_task = summary.get("held_out_success_per_task") or []
    if not per_task:
        return "<p>No held-out evaluation in this run.</p>"
    trained = summary.get("best_success") or [None] * len(per_task)
    rows = [[_td(task), _td(f"{100 * s:.0f} %", True),
             f'<td><span class="bar" style="width:{int(200 * s)}px"></span></td>',
             _td("" if t is None else f"{100 * t:.0f} %", True)]
            for task, s, t in zip(summary["tasks"], per_task, trained, strict=True)]
    return _table(["task", "held-out success", "", "training success (best)"], rows)


def settings_table(config: dict) -> str:
    rows = [[_td(section), _td(name), _td(json.dumps(value))]
            for section, values in config.items() if isinstance(values, dict) for name, value in values.items()]
    return _table(["section", "setting", "value"], rows)


def produced_by(summary: dict, records: list[dict]) -> str:
    last = records[-1] if records else {}
    facts = [("run id", summary.get("run_id", "")), ("starts", summary.get("starts", "")),
             ("complete", summary.get("complete", "")),
             ("generations", f"{summary.get('generations', '')} of {summary.get('generations_planned', '')}"),
             ("env steps (training and validation)", f"{summary.get('env_steps_total', 0):,}"),
             ("env steps (held-out)", f"{summary.get('held_out_env_steps_total', 0):,}"),
             ("wall time of the last start", f"{last.get('wall_time', 0) / 60:.1f} min"),
             ("held-out success", f"{100 * summary.get('held_out_success', 0):.1f} % over "
                                  f"{summary.get('held_out_episodes', '')} episodes per task")]
    return _table(["", ""], [[_td(k), _td(v)] for k, v in facts])


def videos_section(run: Path) -> str:
    files = sorted(p for p in (run / "videos").glob("*") if p.suffix in VIDEO_TYPES) if (run / "videos").is_dir() \
        else []
    if not files:
        return ("<p>No videos in this run folder (render them with <code>python -m amfea_ros.evaluate RUN --video "
                "RUN/videos</code>, or run with <code>--videos</code>).</p>")
    items = []
    for path in files:
        mime, caption = VIDEO_TYPES[path.suffix], html.escape(path.stem.replace("_", " "))
        source = data_uri(path, mime)
        media = (f'<video src="{source}" width="320" controls muted loop></video>' if path.suffix == ".mp4"
                 else f'<img src="{source}" width="320" alt="{caption}">')
        items.append(f"<figure>{media}<figcaption>{caption}</figcaption></figure>")
    return f'<div class="videos">{"".join(items)}</div>'


def build(run_dir: str | Path, title: str = "") -> str:
    """The page's HTML for the run folder ``run_dir``; ValueError naming what is missing."""
    paths = RunPaths(Path(run_dir))
    if not paths.log.exists() and not paths.summary.exists():
        raise ValueError(f"{paths.root} has neither {paths.log.name} nor {paths.summary.name}: not a run folder (or "
                         "not started)")
    records = read_records(paths.log) if paths.log.exists() else []
    if paths.log.exists() and not records:
        raise ValueError(f"{paths.log} holds no generation yet")
    summary = json.loads(paths.summary.read_text()) if paths.summary.exists() else {"tasks": records[-1]["tasks"]}
    config = json.loads(paths.config.read_text()) if paths.config.exists() else {}
    title = title or f"amfea_ros run {summary.get('run_id') or paths.root.name}"
    pictures = {}
    if records:
        with tempfile.TemporaryDirectory(prefix="amfea_report_") as tmp:
            drawn = {p.name: p for p in figures.render(paths.root, tmp)}
            pictures = {name: data_uri(path, "image/png") for name, path in drawn.items()}

    def figure(name: str, alt: str) -> str:
        if not records:  # a result folder kept without its run log (its summary, settings and policies)
            return f"<p>Not drawn ({html.escape(alt)}): this folder keeps no {html.escape(paths.log.name)}.</p>"
        return f'<img class="figure" src="{pictures[name]}" alt="{html.escape(alt)}">' if name in pictures else ""

    tasks = ", ".join(summary.get("tasks", []))
    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">', f"<title>{html.escape(title)}</title>",
        f"<style>{STYLE}</style></head><body>", f"<h1>{html.escape(title)}</h1>",
        f"<p>Tasks: {html.escape(tasks)}.</p>",
        "<h2>Success against env steps</h2>", figure("success.png", "success per task and against env steps"),
        "<h2>Held-out success per task at the end</h2>", success_table(summary),
        "<h2>The RMP tensor</h2>", figure("rmp_generations.png", "RMP per layer over generations"),
        figure("rmp_final.png", "the final RMP, one heatmap per layer"),
        "<h2>Transfer bubbles</h2>", figure("transfer_bubbles.png", "crossovers that improved the helped task"),
        "<h2>Videos</h2>", videos_section(paths.root),
        "<h2>What produced this run</h2>", produced_by(summary, records),
        "<h2>Settings</h2>", settings_table(config),
        "</body></html>"])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="the run folder")
    p.add_argument("-o", "--output", default=None, help="the page (default: <run>/report.html)")
    p.add_argument("--title", default="")
    a = p.parse_args(argv)
    try:
        page = build(a.run, a.title)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(a.output) if a.output else Path(a.run) / "report.html"
    out.write_text(page)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
