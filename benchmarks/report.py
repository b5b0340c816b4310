"""The tables of docs/performance.md that come from committed benchmark results (docs/results/bench_*.json).

    python -m benchmarks.report          # rewrite the generated blocks of docs/performance.md
    python -m benchmarks.report --check  # exit 1 if a block differs from what the JSON files give

A block is ``<!-- bench:<name> -->`` ... ``<!-- /bench -->``; ``<name>`` is a JSON file's name without ``bench_``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path

from amfea_ros.tools import docblocks

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
DOC = ROOT / "docs" / "performance.md"


@dataclass(frozen=True)
class Target:
    """A benchmark's target, written once: the threshold, how a measurement meets it, and its text."""

    value: float
    op: str  # ">=", "<=" or "<"
    unit: str = ""

    def met(self, measured: float) -> bool:
        return {">=": measured >= self.value, "<=": measured <= self.value, "<": measured < self.value}[self.op]

    @property
    def text(self) -> str:
        return f"{ {'>=': '≥', '<=': '≤', '<': '<'}[self.op]} {self.value:g}{self.unit}"


TARGETS = {
    "env_step": Target(3, ">=", "×"),  # fast over stock, MT10 mean
    "system_throughput": Target(0.95, ">="),  # ROS over bare, eval phase
    "demo_wall": Target(300, "<=", " s"),  # the demo, bringup start to exit, 2 cores
    "evolver_overhead": Target(1, "<=", " %"),  # train/eval at the default budget
    "policy_latency": Target(2, "<=", " ms"),  # observation -> action over topics, p99
    "mac_cost": Target(1, "<", " %"),  # MAC CPU over episode CPU
    "mac_reject": Target(0.1, "<", " ms"),  # rejecting a forged reply or heartbeat
    "fleet": Target(0.95, ">="),  # busy worker-seconds over available ones, 1,000 workers, the paper's budget
}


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


def lease_receive(d: dict) -> str:
    rows = [(f"{r['mb']:g}", "kept" if r["retain"] else "handed back (glibc's default)",
             f"{r['cpu_ms_per_message']:.2f}", f"{r['faults_per_message']:.0f}", f"{r['max_rss_mb']:.0f}",
             f"{r['publish_cpu_ms']:.2f}") for r in d["rows"]]
    out = [_table(["MB a message", "freed heap memory", "subscriber CPU ms a message", "minor page faults a message",
                   "subscriber peak RSS MB", "publish CPU ms"], rows)]
    by = {(r["mb"], r["retain"]): r for r in d["rows"]}
    for mb in sorted({r["mb"] for r in d["rows"]}):
        if (mb, True) in by and (mb, False) in by:
            out.append(f"- {mb:g} MB: receiving a message costs the subscriber "
                       f"{by[(mb, True)]['cpu_ms_per_message'] / by[(mb, False)]['cpu_ms_per_message']:.2f}× the "
                       "CPU with its freed memory kept.")
    out.append(_machine(d, f"; {d['messages']} messages a run, the first {d['warmup']} left out, medians of "
                           f"{d['repeats']} runs of each"))
    return "\n".join(out)


def system_throughput(d: dict) -> str:
    sides = ("bare", "ros", "ros_before") if "ros_before" in d["rates"] else ("bare", "ros")
    rows = [(name if name != "ros_before" else f"ros, the code at {d['before']}", len(d["rates"][name]),
             f"{d['median_rate'][name]:.0f}", f"{min(d['rates'][name]):.0f}") for name in sides]
    cpu = []
    if "median_cpu_s" in d:
        nodes = ", ".join(f"{role} {seconds:.1f} s" for role, seconds in d["median_node_cpu_s"].items())
        cpu = [f"\nCPU per run (median, every process): bare {d['median_cpu_s']['bare']:.1f} s, ROS "
               f"{d['median_cpu_s']['ros']:.1f} s; on the ROS side by node: {nodes}."]
    before = []
    if "ros_before" in d["rates"]:
        before = [f"\nSide by side in the same repeats, the code at {d['before']}: ROS / bare "
                  f"{d['ratio_before_eval_phase']:.3f} (eval phase), {d['ratio_before_incl_train']:.3f} (including "
                  f"train time); this code over it: {d['median_rate']['ros'] / d['median_rate']['ros_before']:.3f}."]
    per = len(d["rates"]["ros"]) // d["repeats"]
    repeats = [statistics.median(d["rates"]["ros"][i:i + per]) / statistics.median(d["rates"]["bare"][i:i + per])
               for i in range(0, per * d["repeats"], per)]
    return "\n".join([
        _table(["system", "generations measured", "median env steps/s (eval phase)", "min"], rows),
        f"\nROS / bare: **{d['ratio_eval_phase']:.3f}** (eval phase), {d['ratio_incl_train']:.3f} (including the "
        f"evolver's train time); target {TARGETS['system_throughput'].text} "
        f"{_verdict(TARGETS['system_throughput'].met(d['ratio_eval_phase']))}. Each repeat's own (its runs' medians): "
        + ", ".join(f"{r:.2f}" for r in repeats) + ".", *cpu, *before,
        _machine(d, f"; {d['tasks']}, P_k = {d['pop_per_task']}, S = {d['steps']}, "
                    + (f"one evaluator on {d['evaluators']} workers (bringup's default)" if d.get("layout") == "pool"
                       else f"{d['evaluators']} evaluator processes") + ", "
                    f"generations 1–{d['generations']}, {d['repeats']} repeats")])


CPU_WINDOWS = {"bare loop": "cpu_window_bare", "ROS, before the pool's queue": "cpu_window_before_queue",
               "ROS, its queue and slots": "cpu_window_queue_and_slots", "ROS at 259de77": "cpu_window_before_heap",
               "ROS, freed heap memory kept": "cpu_window_heap_kept"}
"""The runs of ``benchmarks.cpu_window`` in docs/results/system_throughput_layouts/ that the cpu_window block
sets side by side (column -> file)."""


def cpu_windows(_: None = None) -> str:
    runs = {column: json.loads((RESULTS / "system_throughput_layouts" / f"{name}.json").read_text())
            for column, name in CPU_WINDOWS.items()}
    roles = ["runner", "evolver", "evaluator", "policy_server", "recorder", "worker"]

    def summed(run: dict, role: str, key: str) -> float | None:
        """``key`` summed over the run's processes of ``role``; None where none has it (faults: older runs)."""
        found = [p[key] for p in run["processes"] if p["role"] == role and key in p]
        return sum(found) if found else None

    def cores(run: dict, role: str) -> str:
        value = summed(run, role, "cores")
        return "—" if value is None else f"{value:.3f}"

    def busiest(run: dict) -> str:
        [evaluator] = [p for p in run["processes"] if p["role"] == "evaluator"] or [None]
        return "—" if evaluator is None else ", ".join(f"{t['cores']:.3f}" for t in evaluator["threads"][:2])

    def faults(run: dict, role: str) -> str:
        value = summed(run, role, "minor_faults_per_s")
        return "—" if value is None else f"{value:.0f}"

    def per_generation(run: dict, role: str) -> str:  # CPU seconds over the generations the window spanned
        value, spanned = summed(run, role, "cores"), run["generations"][1] - run["generations"][0]
        return "—" if value is None or spanned <= 0 else f"{value * run['window_s'] / spanned:.3f}"

    rows = [(role if role != "worker" else "workers (all)", *(cores(run, role) for run in runs.values()))
            for role in roles]
    rows.append(("evaluator's two busiest threads", *(busiest(run) for run in runs.values())))
    rows += [(f"{role}'s minor page faults a second", *(faults(run, role) for run in runs.values()))
             for role in ("evaluator", "evolver")]
    rows.append(("every process", *(f"{run['total_cores']:.2f}" for run in runs.values())))
    rows.append(("generations logged in the window", *(f"{r['generations'][0]}–{r['generations'][1]}"
                                                       for r in runs.values())))
    rows += [(f"{role}'s CPU s a generation", *(per_generation(run, role) for run in runs.values()))
             for role in ("evaluator", "evolver")]
    first = next(iter(runs.values()))
    windows = "; ".join(f"`{name}.json` {runs[column]['window_s']:g} s, "
                        + ", ".join(f"{x:.2f}" for x in runs[column]["loadavg"])
                        for column, name in CPU_WINDOWS.items())
    return "\n".join([
        _table(["cores over the window", *runs], rows),
        f"\nMachine: {first['machine']}; MT10, P_k = 10, S = 150, 2 workers, each run's window from generation "
        f"{first['generations'][0]}; each file's window and the load average at its run's end (1, 5, 15 min): "
        f"{windows}."])


def idle_cpu(d: dict) -> str:
    default = str(d["default"])
    rows = [(node, wait, f"{100 * share:.2f} %", f"{share / by[default]:.1f}×")
            for node, by in d["median"].items() for wait, share in by.items()]
    return "\n".join([
        _table(["node", "idle_wait_s", "CPU while idle (median, share of one core)", "against the default"], rows),
        _machine(d, f"; a {d['window_s']:g} s window per measurement, median of {d['repeats']} repeats")])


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


def _g(v: float) -> str:
    return f"{v:.3g}"


def _machine(d: dict, extra: str = "") -> str:
    load = d.get("loadavg")
    load = f"; load average at the end (1, 5, 15 min): {', '.join(f'{x:.2f}' for x in load)}" if load else ""
    return f"\nMachine: {d['machine']}{extra}{load}."


def _verdict(met: bool) -> str:
    return "met" if met else "missed"


def env_step(d: dict) -> str:
    rows = [(r["task"], _g(r["stock_ms"]), _g(r["fast_ms"]), f"{r['speedup']:.2f}", _g(r["floor_ms"]))
            for r in d["rows"]]
    m = d["mean"]
    rows.append((f"**{d['suite']} mean**", _g(m["stock_ms"]), _g(m["fast_ms"]), f"**{m['speedup']:.2f}**",
                 _g(m["floor_ms"])))
    gains = sorted(r["speedup"] for r in d["rows"])
    target = TARGETS["env_step"]
    need = m["stock_ms"] / target.value
    out = [_table(["task", "stock ms/step", "fast ms/step", "speed-up", "MuJoCo floor ms/step"], rows),
           f"\n{d['suite']} mean speed-up (ratio of the mean step times): **{m['speedup']:.2f}×**, target "
           f"{target.text} {_verdict(target.met(m['speedup']))}"
           + (f" by {100 * (1 - m['speedup'] / target.value):.0f} % (the mean fast step would have to drop from "
              f"{m['fast_ms']:.3f} to {need:.3f} ms)" if not target.met(m["speedup"]) else "")
           + f". The mean fast step is {m['fast_ms'] / m['floor_ms']:.2f}× the MuJoCo floor "
             f"({m['floor_ms']:.3f} ms), {1e3 * (m['fast_ms'] - m['floor_ms']):.0f} µs of Python per step above it. "
             f"Per task the speed-up ranges from {gains[0]:.2f}× to {gains[-1]:.2f}×.",
           _machine(d, f"; S = {d['steps']}, {d['episodes']} episodes per timing, median of {d['repeats']} "
                       "repeats")]
    return "\n".join(out)


def env_build(d: dict) -> str:
    rows = [(r["task"], _g(r["stock_ms"]), _g(r["fast_ms"]), f"{r['env_speedup']:.1f}", _g(r["held_out_drawn_ms"]),
             _g(r["held_out_kept_ms"]), f"{r['held_out_speedup']:.0f}") for r in d["rows"]]
    m = d["mean"]
    rows.append((f"**{d['suite']} mean**", _g(m["stock_ms"]), _g(m["fast_ms"]), f"**{m['env_speedup']:.1f}**",
                 _g(m["held_out_drawn_ms"]), _g(m["held_out_kept_ms"]), f"**{m['held_out_speedup']:.0f}**"))
    return "\n".join([
        _table(["task", "stock env ms", "fast env ms", "speed-up", "held-out env, goals drawn ms",
                "held-out env, goals kept ms", "speed-up"], rows),
        _machine(d, f"; median of {d['repeats']} repeats, sides alternating")])


def evolver_overhead(d: dict) -> str:
    rows = [(r["suite"], r["population"], r["budget"], _g(r["train_s"]),
             f"{r['eval_s']:,.0f}" if r["eval_s"] >= 100 else _g(r["eval_s"]),
             f"{r['train_eval_pct']:.2g}") for r in d["rows"]]
    by = {(r["suite"], r["budget"].split(" ")[0]): r for r in d["rows"]}
    suites = list(dict.fromkeys(r["suite"] for r in d["rows"]))
    out = [_table(["suite", "population", "budget", "train_time s", "eval_time s", "train/eval %"], rows), ""]
    target = TARGETS["evolver_overhead"]
    for s in suites:
        default, paper, table7 = by[(s, "default")], by[(s, "paper")], by[(s, "paper's")]
        out.append(f"- {s}: the evolver is {default['train_eval_pct']:.2g} % of a generation at the default budget "
                   f"and {paper['train_eval_pct']:.2g} % at the paper's (its Table VII: "
                   f"{table7['train_eval_pct']:.2g} %); target {target.text} "
                   f"{_verdict(target.met(default['train_eval_pct']))} at the default budget, "
                   f"{_verdict(target.met(paper['train_eval_pct']))} at the paper's.")
    out.append(_machine(d, f"; P_k = {d['pop_per_task']}, train_time median of {d['generations']} generations, "
                           f"eval_time for {d['cores']} cores"))
    return "\n".join(out)


def policy_latency(d: dict) -> str:
    rows = [(r["path"], r["samples"], f"{r['p50_ms']:.3g}", f"{r['p99_ms']:.3g}", f"{r['max_ms']:.3g}", r["lost"])
            for r in d["rows"]]
    topic = d["rows"][0]
    return "\n".join([_table(["path", "samples", "p50 ms", "p99 ms", "max ms", "lost"], rows),
                      f"\nTopics: p99 **{topic['p99_ms']:.3g} ms**, target {TARGETS['policy_latency'].text} "
                      f"{_verdict(TARGETS['policy_latency'].met(topic['p99_ms']))}.", _machine(d)])


def growth(d: dict) -> str:
    rows = [(r["suite"], r["tasks"], r["population"], _g(r["eval_s"]), _g(r["train_s"]),
             f"{r['eval_us_per_unit']:.0f}") for r in d["rows"]]
    small, big = d["rows"][0], d["rows"][-1]
    work = big["population"] / small["population"]
    mem = d["rss_mb"]
    return "\n".join([
        _table(["suite", "K", "population", "eval_time s/gen", "train_time s/gen", "eval µs per (K·P_k·S)"], rows),
        f"\n{big['suite']} costs {big['eval_s'] / small['eval_s']:.2f}× {small['suite']} per generation for "
        f"{work:.0f}× the work ({big['eval_us_per_unit'] / small['eval_us_per_unit']:.2f} per unit); train_time "
        f"grows {big['train_s'] / small['train_s']:.1f}×.\n",
        _table(["evaluator process", "RSS MB"], [
            ("after Python start", f"{mem['start']:.0f}"), ("+ rclpy, interfaces, amfea_ros", f"{mem['imports']:.0f}"),
            ("+ all 10 MT10 envs built and run", f"{mem['MT10']:,.0f}"),
            ("+ all 50 MT50 envs (60 in all)", f"{mem['MT50']:,.0f}")]),
        f"\nAbout {(mem['MT50'] - mem['MT10']) / 50:.0f} MB per cached env once MuJoCo and Metaworld are loaded.",
        _machine(d, f"; P_k = {d['pop_per_task']}, S = {d['steps']}, E = 1, {d['workers']} workers, median over "
                    f"generations 1–{d['generations'] - 1}")])


def summary(load) -> str:
    """The table of targets at the top of the page, from every benchmark's JSON."""
    mt10, mt50 = load("env_step_mt10")["mean"], load("env_step_mt50")["mean"]
    sys_ = load("system_throughput")
    over = {(r["suite"], r["budget"].split(" ")[0]): r["train_eval_pct"] for r in load("evolver_overhead")["rows"]}
    delivery = [r for r in load("genotype_delivery")["rows"]
                if r["design"] == "per-evaluator topic" and r["transport"] == "default transports"]
    flat = delivery[-1]["received_mb"] / delivery[0]["received_mb"]
    topic = load("policy_latency")["rows"][0]
    g = load("growth")["rows"]
    demo = load("demo_wall")
    fleet_data = load("fleet")
    fleet_1000 = (fleet_1000_rows(fleet_data)
                  or (fleet_rows(fleet_data, "per-host") or fleet_rows(fleet_data, None))[-1:])
    growth = fleet_growth(fleet_data)
    unit = g[-1]["eval_us_per_unit"] / g[0]["eval_us_per_unit"]
    step, system, evolver, latency = (TARGETS[n] for n in ("env_step", "system_throughput", "evolver_overhead",
                                                           "policy_latency"))
    default_met, paper_met = evolver.met(over[("MT10", "default")]), evolver.met(over[("MT10", "paper")])
    rows = [
        ("a) env step, fast vs stock, MT10 mean", step.text,
         f"**{mt10['speedup']:.2f}×** (MT50: {mt50['speedup']:.2f}×)", _verdict(step.met(mt10["speedup"]))),
        ("b) whole system vs bare multiprocess loop", system.text,
         f"**{sys_['ratio_eval_phase']:.2f}** (eval phase)", _verdict(system.met(sys_["ratio_eval_phase"]))),
        ("c) evolver / evaluation time per generation", evolver.text,
         f"{over[('MT10', 'default')]:.2g} % (MT10) / {over[('MT50', 'default')]:.2g} % (MT50) at E = 1, S = 150; "
         f"**{over[('MT10', 'paper')]:.2g} % / {over[('MT50', 'paper')]:.2g} %** at the paper's E = 300, S = 200",
         "met at the paper's budget only" if paper_met and not default_met else _verdict(default_met)),
        ("d) one MT10 generation of genotypes to 1, 2, 4 evaluators", "bytes flat in N",
         f"{flat:.2f}× the bytes at N = {delivery[-1]['evaluators']} against N = {delivery[0]['evaluators']}",
         "flat" if abs(flat - 1) < 0.05 else "grows"),
        ("e) policy server observation → action, p99", latency.text,
         f"**{topic['p99_ms']:.2f} ms** (p50 {topic['p50_ms']:.2f} ms)", _verdict(latency.met(topic["p99_ms"]))),
        ("f) cost MT10 → MT50", "≈ linear in K·P·S",
         f"{g[-1]['eval_s'] / g[0]['eval_s']:.2f}× for {g[-1]['population'] / g[0]['population']:.0f}× the work "
         f"({unit:.2f} per unit)", "linear" if abs(unit - 1) < 0.2 else "not linear"),
        ("g) the demo, bringup start to exit (2 cores)", TARGETS["demo_wall"].text,
         ", ".join(f"{side} {m['wall_s']:.0f} s" for side, m in demo["median"].items()),
         "; ".join(f"{side} {_verdict(TARGETS['demo_wall'].met(m['wall_s']))}" for side, m in demo["median"].items())),
        ("h) fleet utilisation, 1000 simulated workers, the paper's budget", TARGETS["fleet"].text,
         ", ".join(f"**{r['utilisation']:.2f}** ({r['hosts']} hosts)" for r in fleet_1000)
         + f", leases of {FLEET_DELIVERY[fleet_1000[0].get('delivery')]}, all on 2 cores",
         "; ".join(f"{r['hosts']} hosts {_verdict(TARGETS['fleet'].met(r['utilisation']))}" for r in fleet_1000)),
        ("h) evolver CPU per generation, 10,000 against 1,000 workers on 50 hosts", "< 10× (less than linear)",
         "not measured yet" if growth is None else f"**{growth:.2f}×**", "–" if growth is None else
         _verdict(growth < 10)),
    ]
    return _table(["", "target", "measured", ""], rows)


def mac_cost(d: dict) -> str:
    rows = [(r["step"], f"{r['median_ms']:.3g}", r["count"], f"{r['seconds'] * 1e3:.1f}") for r in d["rows"]]
    s = d["settings"]
    cost, reject = TARGETS["mac_cost"], TARGETS["mac_reject"]
    slowest = max(d["reject_forged_reply_ms"], d["reject_forged_heartbeat_ms"])
    return "\n".join([
        _table(["step", "median ms", "per generation", "ms per generation"], rows),
        f"\nMT10, P_k {s['pop_per_task']}, lease size {s['lease_size']}, S {s['steps']}, E 1: the MACs cost "
        f"{d['mac_cpu_seconds_per_generation'] * 1e3:.0f} ms of CPU per generation against "
        f"{d['evaluation_cpu_seconds_per_generation']:.1f} s of CPU for its episodes: **{100 * d['ratio']:.2f} %** "
        f"(target {cost.text} {_verdict(cost.met(100 * d['ratio']))}); at Table II's E 300, S 200 "
        f"**{100 * d['ratio_table_ii']:.4f} %** {_verdict(cost.met(100 * d['ratio_table_ii']))}. Rejecting a forged "
        f"reply costs {d['reject_forged_reply_ms']:.3f} ms, a forged heartbeat {d['reject_forged_heartbeat_ms']:.3f} "
        f"ms (target {reject.text} {_verdict(reject.met(slowest))}), a "
        f"forged {d['lease_megabytes']:.1f} MB lease {d['reject_forged_lease_ms']:.2f} ms (hashing it).",
        _machine(d)])


def demo_wall(d: dict) -> str:
    target = TARGETS["demo_wall"]
    ratio = d["median"]["efficient_demo"]["wall_s"] / d["median"]["defaults"]["wall_s"]
    rows = [(side, " ".join(d["flags"][side]) or "(none)", f"{m['wall_s']:.0f}", f"{100 * m['held_out_success']:.1f} %",
             f"{m['env_steps_total']:,.0f}", f"{m['held_out_env_steps_total']:,.0f}",
             _verdict(target.met(m["wall_s"])))
            for side, m in d["median"].items()]
    return "\n".join([
        _table(["bringup", "flags", "wall s (median)", "held-out success", "env steps (training, validation)",
                "env steps (held-out)", f"wall {target.text}"], rows),
        f"\n`efficient_demo` / defaults, wall-clock time: **{ratio:.2f}×**.",
        _machine(d, f"; seed {d['seed']}, {d['repeats']} repeat(s), sides alternating")])


FLEET_DELIVERY = {"per-host": "a host's share", None: "one task, up to 8"}
"""What a fleet row's leases carried: a host's share of a generation in one lease, or (rows measured before) a
lease of one task of up to 8 individuals at a time."""


def _cell(row: dict, key: str, spec: str, scale: float = 1.0) -> str:
    """A fleet row's figure, or a dash where the row has none (rows measured before the column)."""
    value = row.get(key)
    return "–" if value is None else format(value * scale if scale != 1.0 else value, spec)


FLEET_TRANSPORT = "shared memory and UDPv4"
"""The transport of the fleet rows the summary and the growth read: Fast DDS's built-in ones (rows without a
``transport`` were measured so); rows of UDPv4 only are in the tables beside them."""


def fleet_transport(row: dict) -> str:
    """A fleet row's transport (:data:`FLEET_TRANSPORT` for rows measured before the field)."""
    return row.get("transport", FLEET_TRANSPORT)


def fleet_rows(d: dict, delivery: str | None, transport: str = FLEET_TRANSPORT) -> list[dict]:
    """The fleet rows of one delivery and transport on Table II's budget, by workers, then hosts."""
    return sorted((r for r in d["rows"] if r.get("delivery") == delivery and r["budget"] == "paper"
                   and fleet_transport(r) == transport), key=lambda r: (r["workers"], r["hosts"]))


def fleet_1000_rows(d: dict) -> list[dict]:
    """The rows of 1,000 workers, a host's share a lease (else those of one task a lease, measured before)."""
    return next((rows for rows in ([r for r in fleet_rows(d, delivery) if r["workers"] == 1000]
                                   for delivery in ("per-host", None)) if rows), [])


def fleet_pairs(d: dict, delivery: str | None) -> list[tuple[dict, dict]]:
    """Rows of the same hosts and budget, fewest and most workers: what the workers alone change."""
    by_hosts: dict[int, list[dict]] = {}
    for row in fleet_rows(d, delivery):
        by_hosts.setdefault(row["hosts"], []).append(row)
    return [(rows[0], rows[-1]) for _, rows in sorted(by_hosts.items()) if rows[-1]["workers"] > rows[0]["workers"]]


def fleet_growth(d: dict) -> float | None:
    """Evolver CPU per generation at 10,000 workers over that at 1,000, on the same hosts, a host's share a lease
    (None: not measured)."""
    for a, b in fleet_pairs(d, "per-host"):
        if (a["workers"], b["workers"]) == (1000, 10000):
            return b["evolver_cpu_s_per_generation"] / a["evolver_cpu_s_per_generation"]
    return None


def fleet(d: dict) -> str:
    target = TARGETS["fleet"]
    rows = sorted(d["rows"], key=lambda r: (r.get("delivery") is None, fleet_transport(r) != FLEET_TRANSPORT,
                                            r["budget"], r["workers"], r["hosts"]))
    work = [(FLEET_DELIVERY[r.get("delivery")], fleet_transport(r), r["budget"], r["hosts"],
             r["hosts_joined"], r["workers"],
             r["episodes"], f"{r['episode_s'] * 1e3:.1f}", f"{r['utilisation']:.3f}",
             _verdict(target.met(r["utilisation"])), _cell(r, "join_s", ".1f"), _cell(r, "generation_s", ".1f"),
             _cell(r, "lease_latency_s", ".2f"), _cell(r, "leases_per_generation", ".0f"),
             _cell(r, "lease_bytes_per_generation", ".0f", 1e-6)) for r in rows]
    evolver = [(FLEET_DELIVERY[r.get("delivery")], fleet_transport(r), r["hosts"], r["workers"],
                _cell(r, "evolver_cpu_s_per_generation", ".1f"),
                _cell(r, "evolver_cpu_s_per_generation_per_1000_workers", ".2f"),
                _cell(r, "train_s_per_generation", ".2f"), _cell(r, "transport_s_per_generation", ".2f"),
                _cell(r, "evolver_cores", ".2f"), _cell(r, "hosts_cores", ".2f"),
                _cell(r, "heartbeats_read_per_s", ".0f"), _cell(r, "heartbeat_gap_p99_s", ".2f"),
                _cell(r, "heartbeat_gap_max_s", ".2f"), _cell(r, "heartbeat_sent_gap_max_s", ".2f"),
                _cell(r, "evolver_turn_max_s", ".2f"), _cell(r, "heartbeat_read_lag_max_s", ".2f"),
                f"{r['evaluator_timeout_s']:g}", _cell(r, "vanished", "d"))
               for r in rows]
    out = [_table(["leases", "transport", "budget", "hosts", "joined", "workers", "episodes", "episode ms (simulated)",
                   "utilisation", f"utilisation {target.text}", "join s (slowest)", "generation s (mean)",
                   "lease latency s (median)", "leases per generation", "MB of leases per generation"], work),
           "",
           _table(["leases", "transport", "hosts", "workers", "evolver CPU s per generation", "per 1,000 workers",
                   "engine s per generation (ask, tell)", "transport s per generation", "evolver's cores",
                   "hosts' cores (together)", "heartbeats read a second",
                   "heartbeat gap s, p99 (as read)", "largest (as read)", "largest (as sent)",
                   "evolver's longest turn s", "a heartbeat's wait to be read s, largest", "evaluator_timeout_s",
                   "hosts taken for gone"], evolver)]
    for delivery in ("per-host", None):
        for a, b in fleet_pairs(d, delivery):
            out.append(f"\nEvolver CPU per generation, {b['hosts']} hosts, leases of {FLEET_DELIVERY[delivery]}: "
                       f"{b['workers']} workers against {a['workers']}: "
                       f"{b['evolver_cpu_s_per_generation'] / a['evolver_cpu_s_per_generation']:.2f}× for "
                       f"{b['workers'] / a['workers']:.0f}× the workers.")
    if not fleet_rows(d, "per-host"):
        out.append("\n**Not measured yet**: the rows of a host's share in one lease, at 1,000 workers (10 and 50 "
                   "hosts) and 10,000 (50 and 100 hosts), come from the two commands above.")
    big = next(iter(fleet_1000_rows(d)), None)
    if big:
        per_generation = (big["evaluations"] - big["individuals_per_generation"]) / big["generations"]  # after gen 0
        busy_h = 1000 * per_generation * big["episodes"] * big["episode_s"] / big["workers"] / 3600
        out.append(f"\nTable II's whole budget (1,000 generations) on {big['workers']} workers ({big['hosts']} hosts, "
                   f"leases of {FLEET_DELIVERY[big.get('delivery')]}): its episodes alone, every worker busy, "
                   f"{busy_h:.1f} h; at the row's utilisation, **{busy_h / big['utilisation']:.1f} h**.")
    out.append(_machine(d, f"; each episode a wait of the time one {d['rows'][0]['steps']}-step MT10 episode took "
                           "here at the row's start"))
    return "\n".join(out)


FLEET_SIDES = ("fleet_heartbeats_side_by_side", {"this code": "this_code", "the code at 3f47c4f": "code_at_3f47c4f"})
"""The folder of docs/results/ with the 50-host row run alternately on two checkouts, and each side's file prefix
(``<prefix>_<n>.json``, one row each; ``this_code`` was measured at ea6afd0)."""


def fleet_sides(_: None = None) -> str:
    folder, sides = FLEET_SIDES

    def number(path: Path) -> int:  # <prefix>_<n>.json, in the order of n
        return int(path.stem.rsplit("_", 1)[1])

    runs = {side: [json.loads(f.read_text())["rows"][0]
                   for f in sorted((RESULTS / folder).glob(f"{prefix}_[0-9]*.json"), key=number)]
            for side, prefix in sides.items()}

    def busy(r: dict) -> str:  # a run stopped by hand mid-stall has no utilisation: what it had done by then
        return (f"stalled: {r['records_written']} of {r['generations']} records in {r['stopped_s_after_ready']:.0f} s"
                if r.get("stalled") else f"{r['utilisation']:.3f}")

    rows = [(side, i + 1, busy(r), _cell(r, "generation_s", ".1f"), _cell(r, "heartbeat_gap_p99_s", ".2f"),
             _cell(r, "heartbeat_gap_max_s", ".2f"), _cell(r, "heartbeat_read_lag_max_s", ".2f"),
             _cell(r, "evolver_turn_max_s", ".2f"), _cell(r, "vanished", "d"),
             "–" if "loadavg_after" not in r else f"{r['loadavg_after'][0]:.2f}")
            for side, rs in runs.items() for i, r in enumerate(rs)]

    def median(rs: list[dict]) -> str:
        done = [r["utilisation"] for r in rs if not r.get("stalled")]
        return f"{statistics.median(done):.3f} ({len(done)} of {len(rs)} runs)" if done else f"none of {len(rs)} runs"

    medians = ", ".join(f"{side} {median(rs)}" for side, rs in runs.items())
    first = next(iter(runs.values()))[0]
    return "\n".join([
        _table(["code", "run", "utilisation", "generation s (mean)", "heartbeat gap s, p99 (as read)",
                "largest (as read)", "a heartbeat's wait to be read s, largest", "evolver's longest turn s",
                "hosts taken for gone", "load average (1 min) at the end"], rows),
        f"\nUtilisation, median of each side's runs that completed: {medians}.",
        f"\n{first['hosts']} hosts of {first['workers_per_host']} simulated workers, Table II's budget, "
        f"{first['generations']} generations, each episode a wait of {first['episode_s'] * 1e3:.0f} ms, the sides "
        "alternating, one command at a time."])


def workers(d: dict) -> str:
    rows = [(side, " ".join(d["sides"][side]), f"{wall:.1f}", ", ".join(f"{w:.1f}" for w in d["walls"][side]))
            for side, wall in d["median_wall_s"].items()]
    return "\n".join([
        _table(["side", "bringup flags", "wall s (median)", "wall s (each repeat)"], rows),
        f"\nRun logs identical: **{d['run_logs_identical']}**; wall time, one evaluator on 2 workers over two "
        f"in-process evaluators: **{d['ratio']:.2f}×**.",
        _machine(d, f"; {d['repeats']} repeats, sides alternating")])


def discovery_restart(d: dict) -> str:
    profiles = {"fast_dds_default": "Fast DDS's own (20 s lease)", "suite": "the suite's (3 s lease)"}
    rows = [(profiles[r["profile"]], f"{r['down_s']:g}", "yes" if r["joined"] else f"no, within {r['waited_s']:.0f} s",
             "–" if r["joined_after_restart_s"] is None else f"{r['joined_after_restart_s']:.1f}") for r in d["rows"]]
    return "\n".join([_table(["server profile", "server down s", "late participant found the publisher",
                              "s after the restart"], rows), _machine(d)])


RUN_PHASES_ALWAYS = ("start-up", "training episodes", "breeding and tell", "transport", "writing", "figures", "other")
"""The rows of every run profile; the others only where the run had them (validation, held-out, a learner)."""


def _seconds(value: float | None, form: str = "") -> str:
    """A number of seconds (or a share, by ``form``); a dash for what the run's path does not have."""
    if value is None:
        return "–"
    return form.format(value) if form else f"{value:.1f}" if abs(value) >= 10 else f"{value:.3g}"


def run_profile(d: dict) -> str:
    """A whole run's wall time by phase (benchmarks/run_profile.py), with the core-seconds of its episodes."""
    wall, cores, total = d["wall_s"], d["cores"], d["episode_core_s"]

    def row(name: str, seconds: float | None, core_s: float | None) -> tuple:
        share = None if seconds is None else 100 * seconds / wall
        stepping = core_s / seconds if core_s is not None and seconds else None
        return name, _seconds(seconds), _seconds(share, "{:.1f} %"), _seconds(core_s), _seconds(stepping, "{:.2f}")

    rows = [row(p["phase"], p["wall_s"], p["episode_core_s"]) for p in d["phases"]
            if p["wall_s"] or p["phase"] in RUN_PHASES_ALWAYS]
    rows.append(row("**whole run**", wall, total))
    r = d["run"]
    path = "bringup" if d["path"] == "bringup" else "the runner"
    what = f"`{d['command']}`" if d["command"] else "A run folder"
    share = "not measured" if d["stepping_share"] is None else f"**{d['stepping_share']:.2f}**"
    marks = ", ".join(f"{name} {_seconds(t)}" for name, t in d["marks_s"].items())
    cpu = "" if d["cpu_s"] is None else (
        f" CPU of every process: {d['cpu_s']:.1f} s, {100 * d['cpu_s'] / (wall * cores):.0f} % of wall time × cores"
        + ("" if not d["node_cpu_s"] else "; by node (an evaluator's own loop, not its workers): "
           + ", ".join(f"{role} {seconds:.1f} s" for role, seconds in d["node_cpu_s"].items())) + ".")
    return "\n".join([
        f"{what} through {path} ({r['tasks']}, preset {r['preset']}, search {r['search']}, "
        f"P_k {r['pop_per_task']}, {r['generations']} generations, S {r['steps']}, E {r['episodes']}, "
        f"{r['held_out_episodes']} held-out episodes per task):\n",
        _table(["phase", "wall s", "share of wall", "episode core-s", "cores stepping"], rows),
        f"\nEpisode time over wall time × cores: {share} ({_seconds(total)} core-s of episodes in {_seconds(wall)} s "
        f"× {cores} cores).",
        f"\nSeconds from the start: {marks}.{cpu}",
        _machine(d, f"; wall time measured from the {'command' if d['measured'] == 'command' else 'run folder'}")])


def pending(name: str) -> str:
    """The block of a run profile not measured yet."""
    return f"Not measured yet: the command above writes `docs/results/bench_{name}.json`."


RENDER = {"discovery_restart": discovery_restart, "fleet": fleet, "workers": workers, "mac_cost": mac_cost,
          "genotype_delivery": genotype_delivery, "lease_receive": lease_receive,
          "system_throughput": system_throughput,
          "paper_budget": paper_budget, "env_step_mt10": env_step, "env_step_mt50": env_step,
          "env_build": env_build,
          "evolver_overhead": evolver_overhead, "policy_latency": policy_latency, "growth": growth,
          "idle_cpu": idle_cpu, "demo_wall": demo_wall,
          "run_profile_demo": run_profile, "run_profile_laptop": run_profile,
          "cpu_window": cpu_windows, "fleet_sides": fleet_sides}
"""Each generated block's renderer, given its JSON file (those of :data:`READS_ITS_OWN`: nothing)."""
READS_ITS_OWN = {"cpu_window", "fleet_sides"}
"""Blocks whose renderer reads files of its own (:data:`CPU_WINDOWS`, :data:`FLEET_SIDES`), not a
``bench_<name>.json``."""


def load(name: str) -> dict:
    return json.loads((RESULTS / f"bench_{name}.json").read_text())


def regenerate(text: str) -> str:
    def block(name: str) -> str:
        if name.startswith("run_profile_") and not (RESULTS / f"bench_{name}.json").exists():
            return pending(name) + "\n"
        if name == "summary":
            return summary(load) + "\n"
        return RENDER[name](None if name in READS_ITS_OWN else load(name)) + "\n"

    return docblocks.rewrite(text, "bench", block)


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
