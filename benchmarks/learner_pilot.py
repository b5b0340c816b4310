"""The learned critic on the contact tasks alone: push, pick-place and peg-insert-side under ``--preset efficient``'s
search paid by the progress fitness, a tanh network of two hidden layers of 64 (the class the policy ceiling shows
can do them), 100 generations, seed 0, judged by Metaworld's evaluation on 20 held-out episodes a task; the search
alone against the search guided by TD3 (docs/algorithm.md).

    python -m benchmarks.learner_pilot --run es          # one variant (the runner; about 5-15 min on 2 cores)
    python -m benchmarks.learner_pilot --collect         # docs/results/learner_pilot_laptop.json from the folders

Each run's folder goes under ``runs/learner_pilot/<variant>``; its summary, config, run log and best policies are
copied to ``docs/results/learner_pilot/<variant>/`` (not the learner's buffer), and the JSON that
docs/results.md's table renders (``amfea_ros.experiments.diagnostics``) is rebuilt from every committed folder.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "docs" / "results" / "learner_pilot"
PAYLOAD = ROOT / "docs" / "results" / "learner_pilot_laptop.json"

COMMON = ["--preset", "efficient", "--tasks", "push-v3,pick-place-v3,peg-insert-side-v3", "--fitness", "progress",
          "--early-success-bonus", "0", "--generations", "100", "--held-out-episodes", "20", "--held-out-every", "0",
          "--hidden-layers", "64,64", "--activation", "tanh", "--init-weight-scale", "0.1"]
VARIANTS = {
    "es": ([], "the search alone"),
    "td3": (["--learner", "td3"], "TD3, 250 updates a generation, each actor learning on from itself"),
    "td3_sync": (["--learner", "td3", "--learner-sync", "centre"],
                 "TD3, 250 updates a generation, an actor that lost restarting from its centre"),
    "td3_fitness": (["--learner", "td3", "--learner-sync", "centre", "--learner-reward", "fitness",
                     "--learner-reward-scale", "1"],
                    "as td3_sync, the critics learning the progress fitness's step shares in place of the env reward"),
    "td3_many": (["--learner", "td3", "--learner-sync", "centre", "--learner-updates", "1000"],
                 "TD3, 1,000 updates a generation, an actor that lost restarting from its centre"),
    "phase": (["--activation", "phase", "--hidden-layers", "none", "--obs-norm", "none", "--input-frame", "world"],
              "the search alone on phase-structured policies (the gated waypoint controller) in place of the network"),
}
"""Each variant's flags beyond :data:`COMMON`, and what it is."""

TRANSITION_BYTES = 4 * (39 + 4 + 1 + 39)
"""Bytes of one env step's transition (float32 observation, action, reward, next observation)."""


def run(variant: str) -> Path:
    out = ROOT / "runs" / "learner_pilot" / variant
    flags, _ = VARIANTS[variant]
    subprocess.run([sys.executable, "-m", "amfea_ros.runner", *COMMON, *flags, "--output-dir", str(out)],
                   cwd=ROOT, check=True)
    keep = COMMITTED / variant
    shutil.rmtree(keep, ignore_errors=True)
    keep.mkdir(parents=True)
    for name in ("summary.json", "config.json", "run_log.jsonl"):
        shutil.copy2(out / name, keep / name)
    shutil.copytree(out / "best", keep / "best")
    return keep


def row(variant: str, folder: Path) -> dict:
    from amfea_ros.core.space import UnifiedSpace
    from amfea_ros.core.tasks import architecture
    from amfea_ros.settings import Settings

    summary = json.loads((folder / "summary.json").read_text())
    settings = Settings.from_dict(json.loads((folder / "config.json").read_text()))
    log = [json.loads(line) for line in (folder / "run_log.jsonl").read_text().splitlines() if line.strip()]
    tasks = settings.run.task_list
    dim = UnifiedSpace([architecture(t, settings.space.hidden) for t in tasks],
                       shared_layers=settings.space.shared_layers).dim
    offers = [r["offered_became_centre"] for r in log if "offered_became_centre" in r]
    return {
        "variant": variant, "what": VARIANTS[variant][1], "tasks": tasks,
        "held_out_success": summary["held_out_success"],
        "held_out_success_per_task": summary["held_out_success_per_task"],
        "env_steps_total": summary["env_steps_total"], "generations": len(log) - 1,
        "wall_s": log[-1]["wall_time"], "learner_s": float(sum(r.get("learner_time", 0.0) for r in log)),
        "eval_s": float(sum(r["eval_time"] for r in log)),
        "learner_updates": log[-1].get("learner_updates_total", 0),
        "offers": int(np.size(offers)), "offers_won": int(np.sum(offers)) if offers else 0,
        "offers_won_per_task": np.sum(offers, axis=0).tolist() if offers else None,
        "transition_bytes_per_generation": float(np.mean([r["env_steps"] for r in log[1:]])) * TRANSITION_BYTES,
        "genotype_bytes_per_generation": float(np.mean([r["evaluations"] for r in log[1:]])) * dim * 4,
    }


def collect() -> dict:
    rows = [row(v, COMMITTED / v) for v in VARIANTS if (COMMITTED / v / "summary.json").exists()]
    payload = {"command": "python -m benchmarks.learner_pilot", "common_flags": COMMON, "rows": rows}
    PAYLOAD.write_text(json.dumps(payload, indent=1) + "\n")
    return payload


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run", choices=sorted(VARIANTS), action="append", default=[], help="variants to run, in order")
    p.add_argument("--collect", action="store_true", help="only rebuild the JSON from the committed folders")
    args = p.parse_args(argv)
    for variant in args.run:
        print(f"{variant}: {run(variant)}", flush=True)
    payload = collect()
    for r in payload["rows"]:
        print(f"{r['variant']:10s} held-out {r['held_out_success']:.3f} {r['held_out_success_per_task']}  "
              f"wall {r['wall_s']:.0f} s, learner {r['learner_s']:.0f} s, offers won {r['offers_won']}/{r['offers']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
