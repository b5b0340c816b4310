"""Only the run's own nodes change the run (real processes): a node without the run key cannot put a number into
the run log nor a policy into the server, a wrong-key evaluator is refused and told so, a resumed run keeps its key;
and the MAC itself (sign, verify, a flipped bit)."""

from __future__ import annotations

import os
import re
import signal
import stat
import subprocess

import numpy as np
import pytest
from ros_helpers import PY, ROOT, Procs, read_json, require_ros, ros_env, wait_for

from amfea_ros.orchestration import auth
from amfea_ros.orchestration.rundir import READY
from amfea_ros.runlog import DEPLOYMENT_KEYS, read_records

SETTINGS = dict(tasks="reach-v3,window-close-v3", pop_per_task=4, generations=20, steps=60, seed=3,
                held_out_episodes=0)


@pytest.fixture(autouse=True)
def _ros():
    require_ros()


def strip(records):
    return [{k: v for k, v in r.items() if k not in DEPLOYMENT_KEYS} for r in records]


def test_sign_and_verify(tmp_path):
    from amfea_ros.transport.messages import import_messages

    msgs, _ = import_messages()
    key = auth.load_key(auth.create_key(tmp_path / "k"))
    assert stat.S_IMODE(os.stat(tmp_path / "k").st_mode) == 0o600
    r = msgs.FitnessBatch()
    r.run_id, r.lease_id, r.evaluator_id = "run#1", 7, "e0"
    r.fitness = [1.5, 2.5]
    auth.sign(r, key)
    assert auth.verify(r, key) and not auth.verify(r, auth.new_key())
    r.fitness = [1.5, np.nextafter(2.5, 3.0)]  # one bit of one fitness
    assert not auth.verify(r, key)
    r.fitness, r.lease_id = [1.5, 2.5], 8  # the lease id is inside what is signed
    assert not auth.verify(r, key)
    unsigned = msgs.FitnessBatch()
    assert not auth.verify(unsigned, key)
    text = auth.sign_json({"run_id": "x", "start": 1}, key)
    import json

    assert auth.verify_json(json.loads(text), key) and not auth.verify_json(json.loads(text), auth.new_key())


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    from amfea_ros.runner import run
    from amfea_ros.settings import Settings

    out = tmp_path_factory.mktemp("reference") / "run"
    run(Settings.from_flat(dict(output_dir=str(out), workers=2, **SETTINGS)))
    return read_records(out / "run_log.jsonl")


def test_a_node_without_the_key_cannot_change_the_run_or_the_served_policy(tmp_path, reference):
    out = tmp_path / "run"
    procs = Procs(ros_env(101, tmp_path), tmp_path / "logs")
    try:
        procs.start("forge", ["tests/ros_probe.py", "forge", str(tmp_path / "forge.json"), "240"])
        wait_for(lambda: "ready" in procs.log("forge"), 60, "the forger", procs)
        procs.node("e0", "evaluator", evaluator_id="e0", workers=0)
        procs.node("e1", "evaluator", evaluator_id="e1", workers=0)
        procs.node("policy_server", "policy_server")
        wait_for(lambda: all(f"watching {e}" in procs.log("forge") for e in ("e0", "e1")), 120,
                 "the forger to hear both evaluators", procs)  # else a short run on a loaded machine can end unheard
        # a loaded machine may match the forger's writers only after the last generation: what the evolver refuses
        # while it lingers goes into the summary too
        evolver = procs.node("evolver", "evolver", output_dir=str(out), lease_size=2, linger_s=6.0, **SETTINGS)
        assert evolver.wait(timeout=300) == 0, procs.log("evolver")
        wait_for(lambda: "task 0 (reach-v3): policy of generation" in procs.log("policy_server"), 30,
                 "the genuine policy", procs)
    finally:
        procs.stop_all()
    sent = read_json(tmp_path / "forge.json")
    assert all(sent[k] > 0 for k in ("results", "leases", "heartbeats", "policies", "replays", "flipped")), sent
    assert strip(read_records(out / "run_log.jsonl")) == strip(reference), "a forged number entered the run"
    rejected = read_json(out / "summary.json")["rejected"]
    assert rejected.get("bad_mac", 0) > 0 and rejected.get("duplicate", 0) + rejected.get("unknown_lease", 0) > 0, \
        rejected  # forged results, heartbeats and flipped bits; replayed genuine results
    log = procs.log("evolver")
    # the first rejections are logged with the evaluator they claim; one host may hold a whole generation (16
    # individuals a worker), so the forger may have answered and replayed only e1's leases by then
    assert "rejected (bad_mac" in log and re.search(r"claiming evaluator 'e[01]'", log), log[-3000:]
    for evaluator in ("e0", "e1"):
        assert "rejected (bad_mac" in procs.log(evaluator), procs.log(evaluator)[-2000:]
    server = procs.log("policy_server")
    assert "rejected (bad_mac" in server and "generation 999" not in server


def test_an_evaluator_with_a_wrong_key_gets_no_work_and_says_so(tmp_path):
    procs = Procs(ros_env(102, tmp_path), tmp_path / "logs")
    wrong = auth.create_key(tmp_path / "wrong.key")
    try:
        procs.node("evolver", "evolver", output_dir=str(tmp_path / "run"), tasks="reach-v3", generations=100,
                   pop_per_task=4, steps=30)
        wait_for(lambda: READY in procs.log("evolver"), 60, "the evolver", procs)
        procs.node("outsider", "evaluator", evaluator_id="outsider", key_file=str(wrong))
        wait_for(lambda: "does not verify with this node's run key" in procs.log("outsider"), 60,
                 "the evaluator to say its key is wrong", procs)
        wait_for(lambda: "rejected (bad_mac" in procs.log("evolver"), 30, "the evolver to refuse it", procs)
    finally:
        procs.stop_all()
    assert "lease" not in procs.log("outsider").split("ready", 1)[-1].replace("rejected", "")
    missing = subprocess.run([PY, "-m", "amfea_ros.nodes.evaluator"], cwd=ROOT, capture_output=True, text=True,
                             timeout=60, env={k: v for k, v in procs.env.items() if k != auth.KEY_ENV})
    assert missing.returncode == 2 and "no run key" in missing.stderr, missing.stderr


def test_a_run_keeps_its_key_across_a_resume(tmp_path):
    env = {k: v for k, v in ros_env(103, tmp_path).items() if k != auth.KEY_ENV}  # the run makes its own key
    procs = Procs(env, tmp_path / "logs")
    out = tmp_path / "run"
    try:
        first = procs.node("first", "evolver", output_dir=str(out), tasks="reach-v3", generations=100,
                           pop_per_task=4, steps=30)
        wait_for(lambda: READY in procs.log("first"), 60, "the evolver", procs)
        key = (out / "run.key").read_bytes()
        assert stat.S_IMODE(os.stat(out / "run.key").st_mode) == 0o600
        assert key.decode().strip() not in procs.log("first")
        first.send_signal(signal.SIGINT)
        first.wait(timeout=30)
        procs.node("second", "evolver", output_dir=str(out), resume=True)
        wait_for(lambda: READY in procs.log("second"), 60, "the resumed evolver", procs)
        procs.node("e0", "evaluator", evaluator_id="e0", key_file=str(out / "run.key"))
        wait_for(lambda: "at work for run" in procs.log("e0").split("ready", 1)[-1], 60, "work for the run's key",
                 procs)
    finally:
        procs.stop_all()
    assert (out / "run.key").read_bytes() == key
