"""The cost of authentication: the MACs of one MT10 generation at P_k = 60 against that generation's evaluation time,
and the cost of rejecting a forged message (what a flood costs the run).

One generation: 600 individuals in leases of 8 (``--lease-size``; a lease's MAC costs by its bytes, so a host's
share in one lease costs the same per generation), each lease signed by the evolver and
checked by its evaluator, each reply signed by the evaluator and checked by the evolver, and the heartbeats of 2
evaluators (2 a second) over the generation. Its evaluation is measured here too: the same 600 individuals'
episodes (S steps, E = 1) on the fast env. Both as CPU seconds (the MACs run in the evolver and the evaluators,
beside the episodes); at Table II's E = 300, S = 200 the evaluation is 400 times that of E = 1, S = 150.

    python -m benchmarks.mac_cost --json docs/results/bench_mac_cost.json
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from amfea_ros.core.tasks import MT10, architecture
from amfea_ros.orchestration import auth
from amfea_ros.policy.mlp import param_count
from amfea_ros.settings import add_setting_flags
from amfea_ros.transport.convert import to_field
from amfea_ros.transport.messages import import_messages, set_groups

from .common import median, table, write_json

msgs, _ = import_messages()


def lease(task: str, k: int, n: int, lease_id: int):
    arch = architecture(task)
    m = msgs.GenotypeBatch()
    m.run_id, m.generation, m.lease_id, m.evaluator_id = "host-s0-20261215-abcdef#1", 3, lease_id, "host-1-0"
    set_groups(m, [k], [task], [n], [arch])
    m.activation = "relu_linear"
    m.individual_ids = to_field(np.arange(n) + lease_id * n, np.uint64)
    m.parameters = to_field(np.random.default_rng(lease_id).uniform(-1, 1, n * param_count(arch)), np.float32)
    m.episodes, m.steps, m.goals, m.seed = 1, 150, "fixed", 0
    return m


def reply(m):
    n = len(m.individual_ids)
    r = msgs.FitnessBatch()
    r.run_id, r.generation, r.lease_id, r.evaluator_id = m.run_id, m.generation, m.lease_id, m.evaluator_id
    r.individual_ids = m.individual_ids
    r.fitness = to_field(np.random.default_rng(1).uniform(0, 500, n), np.float64)
    r.success = to_field(np.zeros(n), np.float32)
    r.steps = to_field(np.full(n, 150), np.uint32)
    r.episodes = 1
    r.episode_returns = to_field(np.zeros(n), np.float64)
    r.errors = [""] * n
    return r


def heartbeat(counter: int):
    h = msgs.EvaluatorStatus()
    h.evaluator_id, h.hostname, h.pid, h.state, h.lease_id, h.counter = "host-1-0", "host", 1234, "busy", 9, counter
    h.instance = "i" + "0" * 16
    return h


def timed_each(fn, items) -> list[float]:
    out = []
    for item in items:
        t = time.perf_counter()
        fn(item)
        out.append(time.perf_counter() - t)
    return out


def evaluation_seconds(steps: int, individuals: int, sample: int) -> float:
    """The generation's evaluation, CPU seconds: ``sample`` individuals' episodes measured on one core, scaled."""
    from amfea_ros.envs import EvalSettings, TaskEvaluator

    ev = TaskEvaluator(EvalSettings(steps=steps, seed=0, activation="relu_linear"), fast=True)
    rng = np.random.default_rng(0)
    per = []
    for i in range(sample):
        task = MT10[i % len(MT10)]
        arch = architecture(task)
        params = rng.uniform(-0.1, 0.1, param_count(arch))
        ev.evaluate(task, arch, params)  # the env built once, outside the timing
        t = time.perf_counter()
        ev.evaluate(task, arch, params)
        per.append(time.perf_counter() - t)
    return float(np.mean(per)) * individuals


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_setting_flags(p, {"pop_per_task": 60, "lease_size": 8, "steps": 150, "workers": 2})
    p.add_argument("--sample", type=int, default=20, help="evaluations measured for the evaluation time")
    p.add_argument("--json", default="")
    a = p.parse_args(argv)
    key = auth.new_key()
    wrong = auth.new_key()
    individuals = a.pop_per_task * len(MT10)
    leases = [lease(MT10[i % len(MT10)], i % len(MT10), a.lease_size, i)
              for i in range(individuals // a.lease_size)]
    replies = [reply(m) for m in leases]
    sign_lease = timed_each(lambda m: auth.sign(m, key), leases)
    check_lease = timed_each(lambda m: auth.verify(m, key), leases)
    sign_reply = timed_each(lambda r: auth.sign(r, key), replies)
    check_reply = timed_each(lambda r: auth.verify(r, key), replies)
    eval_s = evaluation_seconds(a.steps, individuals, a.sample)
    wall_s = eval_s / a.workers
    beats = [auth.sign(heartbeat(i), key) for i in range(int(2 * 2 * wall_s) + 1)]
    beat_s = sum(timed_each(lambda h: auth.verify(h, key), beats)) * 2  # sign and check, about the same
    mac_s = sum(sign_lease) + sum(check_lease) + sum(sign_reply) + sum(check_reply) + beat_s
    # rejecting forgeries: a forged reply and heartbeat (the MAC of another key), checked and refused
    forged_replies = [auth.sign(reply(m), wrong) for m in leases[:200]]
    forged_beats = [auth.sign(heartbeat(i), wrong) for i in range(500)]
    reject_reply = timed_each(lambda r: auth.verify(r, key), forged_replies)
    reject_beat = timed_each(lambda h: auth.verify(h, key), forged_beats)
    reject_lease = timed_each(lambda m: auth.verify(m, wrong), leases)
    rows = [
        ["sign a lease (evolver)", median(sign_lease) * 1e3, len(leases), sum(sign_lease)],
        ["check a lease (evaluator)", median(check_lease) * 1e3, len(leases), sum(check_lease)],
        ["sign a reply (evaluator)", median(sign_reply) * 1e3, len(replies), sum(sign_reply)],
        ["check a reply (evolver)", median(check_reply) * 1e3, len(replies), sum(check_reply)],
        ["heartbeats, signed and checked", median(timed_each(lambda h: auth.verify(h, key), beats)) * 2e3,
         len(beats), beat_s],
    ]
    print(table(["step", "median ms", "per generation", "seconds per generation"], rows))
    ratio = mac_s / eval_s
    paper = mac_s / (eval_s * 300 * 200 / a.steps)
    print(f"\nMT10, P_k {a.pop_per_task}, lease size {a.lease_size}, S {a.steps}, E 1: MACs {mac_s * 1e3:.1f} ms CPU "
          f"per generation, evaluation {eval_s:.1f} s CPU ({wall_s:.1f} s on {a.workers} workers): "
          f"{100 * ratio:.2f} % of it; at Table II's E 300, S 200: {100 * paper:.4f} %")
    print(f"rejecting a forged reply {median(reject_reply) * 1e3:.3f} ms, a forged heartbeat "
          f"{median(reject_beat) * 1e3:.3f} ms (median), a forged lease of {len(leases[0].parameters) * 4 / 1e6:.1f} "
          f"MB {median(reject_lease) * 1e3:.2f} ms")
    write_json(a.json, {
        "settings": vars(a), "individuals": individuals, "leases": len(leases),
        "rows": [{"step": r[0], "median_ms": r[1], "count": r[2], "seconds": r[3]} for r in rows],
        "mac_cpu_seconds_per_generation": mac_s, "evaluation_cpu_seconds_per_generation": eval_s, "ratio": ratio,
        "ratio_table_ii": paper,
        "reject_forged_reply_ms": median(reject_reply) * 1e3, "reject_forged_heartbeat_ms": median(reject_beat) * 1e3,
        "reject_forged_lease_ms": median(reject_lease) * 1e3,
        "lease_megabytes": len(leases[0].parameters) * 4 / 1e6,
        "command": "python -m benchmarks.mac_cost --json docs/results/bench_mac_cost.json"})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
