"""The node suite with real ROS 2 processes: bringup end to end, evaluators sharing work, arm <-> policy server."""

import re

import numpy as np
import pytest
from ros_helpers import Procs, log_generations, read_json, require_ros, ros_env, wait_for

from amfea_ros.envs import EvalSettings, HeldOutJob, TaskEvaluator
from amfea_ros.runlog import DEPLOYMENT_KEYS, read_records


@pytest.fixture(autouse=True)
def _ros():
    require_ros()


def test_bringup_end_to_end_with_independent_subscriber(tmp_path):
    env = ros_env(61, tmp_path)
    procs = Procs(env, tmp_path / "logs")
    tasks = ["reach-v3", "drawer-close-v3", "button-press-topdown-v3"]
    try:
        procs.start("probe", ["tests/ros_probe.py", "listen", str(tmp_path), "3", "120"])
        wait_for(lambda: "ready" in procs.log("probe"), 60, "the probe to subscribe", procs)
        bringup = procs.start("bringup", [
            "launch_scripts/bringup.py", "--tasks", ",".join(tasks), "--pop-per-task", "6", "--generations", "3",
            "--steps", "60", "--evaluators", "2", "--domain-id", "61", "--output-dir", str(tmp_path / "run"),
            "--linger-s", "15",  # a run this short can end before discovery has matched the probe to every writer
            "--held-out-episodes", "2", "--held-out-every", "2",
        ])
        assert bringup.wait(timeout=180) == 0, procs.log("bringup")
        (tmp_path / "run_ended").touch()  # the latched final bests have reached the probe while bringup lingered
        wait_for(lambda: procs.procs["probe"].poll() is not None, 60, "the probe to finish", procs)
    finally:
        procs.stop_all()
    out = procs.log("bringup")
    assert "gen    3" in out and "summary" in out
    probe = read_json(tmp_path / "probe.json")
    assert probe["tasks"] == ",".join(tasks)
    dims = probe["rmp"]["dims"]
    assert [d[1] for d in dims] == [3, 3, 6] and [d[0] for d in dims] == ["task", "mate_task", "layer"]
    rmp = np.array(probe["rmp"]["data"]).reshape(3, 3, 6)
    assert np.all((rmp >= 0) & (rmp <= 1)) and np.all(rmp[0, 0, :4] == 1)
    assert np.all(rmp[0, 1, 4:] == 0)  # reach has 4 layers
    assert sorted(int(k) for k in probe["best"]) == [0, 1, 2]
    for k, task in enumerate(tasks):
        best = probe["best"][str(k)]
        data = np.load(tmp_path / f"best_{k}.npz")
        ev = TaskEvaluator(EvalSettings(steps=60, seed=0))
        res = ev.evaluate(task, tuple(int(a) for a in data["architecture"]), data["params"])
        assert res.fitness == pytest.approx(best["fitness"], rel=1e-9), task
    log = read_records(tmp_path / "run" / "run_log.jsonl")
    assert [r["generation"] for r in log] == [0, 1, 2, 3]
    # held-out success, measured by the evaluator nodes, on the run's cadence and at the end, as a replay measures it
    assert [r.get("held_out_episodes") for r in log] == [2, None, 2, 2]
    summary = read_json(tmp_path / "run" / "summary.json")
    for k, path in enumerate(sorted((tmp_path / "run" / "best").glob("*.npz"))):
        best = np.load(path)
        replay = HeldOutJob.of(k, tasks, k, 1, best["architecture"], best["params"], str(best["activation"]), 2).run()
        assert replay.success == summary["held_out_success_per_task"][k] == log[-1]["held_out_success_per_task"][k]
    assert "held-out success" in out
    # the RMP image is drawn during a run only while something subscribes (the probe did; the evolver below, alone)
    evolver_log = (tmp_path / "run" / "logs" / "evolver.log").read_text()
    drawn = re.search(r"amfea/rmp_image: (\d+) drawn during the run", evolver_log)
    assert drawn and int(drawn[1]) >= 1, procs.log("bringup")
    for name in ("transfer_bubbles.png", "rmp_final.png", "rmp_generations.png", "success.png"):
        assert (tmp_path / "run" / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    # every node logs its process's CPU time as it ends (what benchmarks/system_throughput.py reads)
    from benchmarks.system_throughput import node_cpu

    cpu = node_cpu(tmp_path / "run")
    assert sorted(cpu) == ["evaluator", "evolver", "policy_server", "recorder"] and all(s > 0 for s in cpu.values())
    assert_bag_reads(tmp_path / "run" / "bag", tasks, log)


def assert_bag_reads(bag, tasks, log):
    """The run's bag, read by an independent reader (rosbags, from metadata.yaml and the MCAP files): every logged
    generation's stats, the RMP, the task list and every task's best policy, decoded from their definitions."""
    rosbags = pytest.importorskip("rosbags.highlevel")
    with rosbags.AnyReader([bag]) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics["/amfea/generation_stats"] == "amfea_msgs/msg/GenerationStats"
        assert topics["/diagnostics"] == "diagnostic_msgs/msg/DiagnosticArray"
        got = {}
        for connection, _, raw in reader.messages():
            got.setdefault(connection.topic, []).append(reader.deserialize(raw, connection.msgtype))
    assert [m.generation for m in got["/amfea/generation_stats"]] == [r["generation"] for r in log]
    assert got["/amfea/tasks"][-1].data == ",".join(tasks)
    rmp = got["/amfea/rmp"][-1]
    assert len(rmp.data) == len(tasks) ** 2 * 6 and rmp.layout.dim[0].label.startswith("task")
    assert sorted({m.task for m in got["/amfea/best_policy"]}) == sorted(tasks)
    assert any(s.name == "amfea/evolver" for m in got["/diagnostics"] for s in m.status)
    assert not any(t.endswith("genotypes") or t.endswith("fitness") for t in topics)  # the work stays out


def test_per_episode_goals_and_validation_over_ros_give_the_runners_run(tmp_path):
    # the evaluator nodes draw each individual's goals from the lease's seeds and its id, as the runner's pool does,
    # and the evolver deploys by validation over leases what the runner deploys with its pool
    from amfea_ros.runner import run
    from amfea_ros.settings import Settings

    common = dict(tasks="reach-v3,window-close-v3", pop_per_task=4, generations=3, steps=40, seed=2,
                  goals="per_episode", episodes=2, held_out_episodes=1, validation_candidates=2,
                  validation_episodes=1)
    run(Settings.from_flat(dict(common, workers=0, output_dir=str(tmp_path / "runner"))))
    procs = Procs(ros_env(86, tmp_path), tmp_path / "logs")
    try:
        procs.node("e0", "evaluator", evaluator_id="e0")
        evolver = procs.node("evolver", "evolver", output_dir=str(tmp_path / "ros"), **common)
        assert evolver.wait(timeout=180) == 0, procs.log("evolver")
    finally:
        procs.stop_all()
    assert "amfea/rmp_image: 0 drawn during the run" in procs.log("evolver")  # no subscriber: no drawing
    runner, ros = (read_records(tmp_path / name / "run_log.jsonl") for name in ("runner", "ros"))
    assert len(ros) == 4 and strip(ros) == strip(runner)
    assert len(ros[-1]["validation_rank"]) == 2 and ros[-1]["validation_env_steps"] > 0
    for key in ("pop_genes", "pop_fitness", "rmp"):
        np.testing.assert_array_equal(np.load(tmp_path / "ros" / "checkpoint.npz")[key],
                                      np.load(tmp_path / "runner" / "checkpoint.npz")[key])
    deployed = [read_json(tmp_path / name / "checkpoint.json")["deployed"] for name in ("runner", "ros")]
    assert deployed[0] == deployed[1] and len(deployed[0]) == 2


def test_evolver_resuming_a_run_stopped_during_its_final_evaluations_does_them(tmp_path, monkeypatch):
    # a runner's run stopped once its final validation is in, resumed by the evolver: its evaluators do the held-out
    # evaluation of the deployed policies, and the run is the uninterrupted one
    from amfea_ros import runner
    from amfea_ros.orchestration import jobs
    from amfea_ros.settings import Settings

    flat = dict(tasks="reach-v3,window-close-v3", pop_per_task=4, generations=2, steps=30, workers=0,
                held_out_episodes=2, held_out_every=0, validation_candidates=2, validation_episodes=1)
    whole = runner.run(Settings.from_flat(dict(flat, output_dir=str(tmp_path / "whole"))))
    real = jobs.add_held_out

    def stop_at_the_end(record, engine, *args):
        if engine.done:
            raise KeyboardInterrupt
        return real(record, engine, *args)

    monkeypatch.setattr(jobs, "add_held_out", stop_at_the_end)
    with pytest.raises(KeyboardInterrupt):
        runner.run(Settings.from_flat(dict(flat, output_dir=str(tmp_path / "cut"))))
    procs = Procs(ros_env(87, tmp_path), tmp_path / "logs")
    try:
        procs.node("e0", "evaluator", evaluator_id="e0")
        evolver = procs.node("evolver", "evolver", output_dir=str(tmp_path / "cut"), resume=True)
        assert evolver.wait(timeout=180) == 0, procs.log("evolver")
    finally:
        procs.stop_all()
    summary = read_json(tmp_path / "cut" / "summary.json")
    assert summary["complete"] is True and summary["starts"] == 2
    assert summary["held_out_success_per_task"] == whole["held_out_success_per_task"]
    runs = (read_records(tmp_path / name / "run_log.jsonl") for name in ("whole", "cut"))
    assert strip(next(runs)) == strip(next(runs))


def strip(records):
    return [{k: v for k, v in r.items() if k not in DEPLOYMENT_KEYS} for r in records]


def test_evaluators_share_work_late_joiner_gets_work_and_result_is_deterministic(tmp_path):
    # long enough that an evaluator started after generation 1 still finds work on a fast machine
    common = dict(tasks="reach-v3,push-v3", pop_per_task=6, generations=30, steps=150, seed=4, lease_size=2,
                  held_out_episodes=2, held_out_every=10)
    runs = {}
    for name, domain, evaluators in (("many", 62, 2), ("one", 63, 1)):
        out = tmp_path / name
        procs = Procs(ros_env(domain, tmp_path / name), tmp_path / name / "logs")
        try:
            for i in range(evaluators):
                procs.node(f"e{i}", "evaluator", evaluator_id=f"e{i}", workers=0)
            evolver = procs.node("evolver", "evolver", output_dir=str(out), **common)
            if name == "many":
                wait_for(lambda log=out / "run_log.jsonl": log_generations(log) >= 2, 120, "generation 1", procs)
                procs.node("e2", "evaluator", evaluator_id="e2", workers=0)
            assert evolver.wait(timeout=240) == 0, procs.log("evolver")
        finally:
            procs.stop_all()
        runs[name] = (read_records(out / "run_log.jsonl"), np.load(out / "checkpoint.npz"),
                      read_json(out / "summary.json"))
    by_eval = runs["many"][2]["evaluations_by_evaluator"]
    assert set(by_eval) == {"e0", "e1", "e2"} and all(n > 0 for n in by_eval.values()), by_eval
    assert sum(by_eval.values()) == 12 * 31  # every individual evaluated exactly once
    assert strip(runs["many"][0]) == strip(runs["one"][0])
    for key in ("pop_genes", "pop_ids", "pop_fitness", "rmp"):
        np.testing.assert_array_equal(runs["many"][1][key], runs["one"][1][key])


def test_arm_succeeds_with_evolved_reach_policy_over_topics(tmp_path):
    from amfea_ros.runner import run
    from amfea_ros.settings import Settings

    run(Settings.from_flat(dict(tasks="reach-v3", pop_per_task=16, generations=20, steps=120, seed=0, workers=2,
                                held_out_episodes=0, init_weight_scale=0.1,  # solves reach at this budget
                                output_dir=str(tmp_path / "evolve"))))
    policy = next((tmp_path / "evolve" / "best").glob("*.npz"))
    assert float(np.load(policy)["success"]) == 1.0
    procs = Procs(ros_env(64, tmp_path), tmp_path / "logs")
    try:
        procs.start("probe", ["tests/ros_probe.py", "arm", str(tmp_path / "arm.json"), "90"])
        procs.start("serve", ["tests/ros_probe.py", "serve", str(policy), "120"])
        procs.node("policy_server", "policy_server")
        # the episode can end before the probe has matched the arm: the arm stays up linger_s after its last one
        arm = procs.node("arm", "arm_sim", task="reach-v3", seed=0, steps=120, max_episodes=1, linger_s=15.0)
        wait_for(lambda: procs.procs["probe"].poll() is not None, 120, "an arm episode", procs)
        # while it lingers a new goal is refused: max_episodes episodes run, no more
        procs.start("goal", ["tests/ros_probe.py", "goal", "60"])
        wait_for(lambda: "rejected (finished" in procs.log("arm"), 30, "a goal refused while the arm lingers", procs)
        assert arm.wait(timeout=60) == 0, procs.log("arm")  # then exits by itself
    finally:
        procs.stop_all()
    assert read_json(tmp_path / "arm.json")["success"] == [True], procs.log("arm")
    assert "episode 0: success True" in procs.log("arm") and "episode 1" not in procs.log("arm")


def test_goals_commanded_over_ros_succeed_as_often_as_metaworld_evaluation_says(tmp_path):
    """Metaworld's scripted reach expert drives the arm over its topics; 10 random goals are commanded on
    /amfea/arm/goal. Each new episode shows its goal in the observation, bad goals are refused and counted, and the
    success rate over topics matches the held-out evaluation of the same policy by Metaworld's own protocol."""
    procs = Procs(ros_env(69, tmp_path), tmp_path / "logs")
    try:
        procs.node("arm", "arm_sim", task="reach-v3", seed=0, steps=500)
        probe = procs.start("probe", ["tests/ros_probe.py", "goals", "reach-v3", "10", "7", str(tmp_path / "g.json"),
                                      "150"])
        wait_for(lambda: probe.poll() is not None, 170, "the goal probe", procs)
    finally:
        procs.stop_all()
    result = read_json(tmp_path / "g.json")
    assert len(result["episodes"]) == 10 and all(result["shown"]), (result, procs.log("arm")[-2000:])
    assert result["rejected"] == {"goal_out_of_space": 1, "goal_frame": 1}
    log = procs.log("arm")
    assert "rejected (goal_out_of_space, #1)" in log and "keeping the goal" in log
    over_ros = np.mean([e["success"] for e in result["episodes"]])
    offline = HeldOutJob.of(0, ["reach-v3"], 0, 1, (), None, "tanh", 10).run().success  # the scripted expert
    assert abs(over_ros - offline) <= 0.3, (over_ros, offline)  # 10 episodes each: within binomial noise


def worker_pids(parent: int) -> list[int]:
    """The worker processes an evaluator started (its spawned children, found from its own PID)."""
    from pathlib import Path

    pids = []
    for task in Path(f"/proc/{parent}/task").glob("*"):
        for child in (task / "children").read_text().split():
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
            if b"spawn_main" in cmdline:
                pids.append(int(child))
    return pids


def running(pid: int) -> bool:
    """Whether the process is on a CPU or waiting for one (state R): a worker in an episode, not one waiting for
    a job."""
    from pathlib import Path

    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "R"
    except (FileNotFoundError, IndexError):
        return False


def test_one_evaluator_on_two_workers_gives_the_in_process_run_and_survives_a_worker_killed_mid_episode(tmp_path):
    import os
    import signal

    from amfea_ros.runner import run
    from amfea_ros.settings import Settings

    common = dict(tasks="reach-v3,window-close-v3", pop_per_task=6, generations=5, steps=150, seed=5,
                  held_out_episodes=2, held_out_every=2)
    run(Settings.from_flat(dict(common, workers=0, output_dir=str(tmp_path / "runner"))))
    procs = Procs(ros_env(113, tmp_path), tmp_path / "logs")
    try:
        evaluator = procs.node("e0", "evaluator", evaluator_id="e0", workers=2)
        wait_for(lambda: "2 worker processes" in procs.log("e0"), 60, "the evaluator's workers", procs)
        evolver = procs.node("evolver", "evolver", output_dir=str(tmp_path / "ros"), **common)
        wait_for(lambda: log_generations(tmp_path / "ros" / "run_log.jsonl") >= 2, 120, "generation 1", procs)
        workers = wait_for(lambda: len(worker_pids(evaluator.pid)) == 2 and worker_pids(evaluator.pid), 10,
                           "two worker processes", procs)
        victim = wait_for(lambda: next((p for p in workers if running(p)), None), 30, "a worker in an episode",
                          procs)
        os.kill(victim, signal.SIGKILL)
        assert evolver.wait(timeout=180) == 0, procs.log("evolver")
        assert evaluator.poll() is None and victim not in worker_pids(evaluator.pid)
        assert len(worker_pids(evaluator.pid)) == 2  # replaced
    finally:
        procs.stop_all()
    log = procs.log("e0")
    assert "a worker died evaluating lease" in log and "its episodes run again" in log, log[-3000:]
    runner, ros = (read_records(tmp_path / name / "run_log.jsonl") for name in ("runner", "ros"))
    assert len(ros) == 6 and strip(ros) == strip(runner)
    summary = read_json(tmp_path / "ros" / "summary.json")
    assert summary["evaluations_by_evaluator"] == {"e0": 12 * 6}  # every individual answered exactly once


def test_a_resumed_runs_second_bag_file_joins_the_first_in_one_bag(tmp_path):
    """Each start of a run records its own MCAP file into <run>/bag; metadata.yaml, rebuilt from every file,
    makes them one bag for a reader, and a file cut short (a killed recorder) keeps what came before its end."""
    from mcap.writer import Writer

    from amfea_ros.nodes.recorder import message_definition, write_metadata

    rosbags = pytest.importorskip("rosbags.highlevel")
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    String = store.types["std_msgs/msg/String"]
    bag = tmp_path / "bag"
    bag.mkdir()
    for start, words in ((1, ["a", "b"]), (2, ["c"])):
        with (bag / f"start_{start}.mcap").open("wb") as f:
            writer = Writer(f)
            writer.start(profile="ros2", library="test")
            schema = writer.register_schema("std_msgs/msg/String", "ros2msg",
                                            message_definition("std_msgs/msg/String").encode())
            channel = writer.register_channel("/amfea/tasks", "cdr", schema, {"type": "std_msgs/msg/String"})
            for i, word in enumerate(words):
                data = store.serialize_cdr(String(data=word), "std_msgs/msg/String")
                writer.add_message(channel, log_time=(start * 10 + i) * 10**9, data=data, publish_time=0)
            writer.finish()
    cut = (bag / "start_2.mcap").read_bytes()
    assert write_metadata(bag) == {"/amfea/tasks": 3}
    with rosbags.AnyReader([bag]) as reader:
        words = [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages()]
    assert words == ["a", "b", "c"]
    (bag / "start_2.mcap").write_bytes(cut[: len(cut) // 2])  # no summary, no footer
    assert write_metadata(bag)["/amfea/tasks"] >= 2


def test_bringup_with_preset_efficient_gives_the_runners_phase_run_and_an_outside_node_gets_its_policies(tmp_path):
    """``--preset efficient`` through bringup, at a tiny budget: the run the runner makes with the same flags (its
    phase-structured policies, the evolution strategies, the progress fitness and the validation over leases), and
    an outside subscriber's /amfea/best_policy messages carry those policies, activation included."""
    require_ros()
    from amfea_ros.policy import make_policy
    from amfea_ros.runner import main as runner_main

    tiny = ["--tasks", "reach-v3,push-v3", "--generations", "2", "--steps", "40", "--pop-per-task", "2",
            "--es-directions", "2", "--es-top", "2", "--es-migrants", "1", "--validation-candidates", "2",
            "--validation-episodes", "1", "--held-out-episodes", "2", "--seed", "3"]
    assert runner_main(["--preset", "efficient", *tiny, "--workers", "0",
                        "--output-dir", str(tmp_path / "runner")]) == 0
    procs = Procs(ros_env(124, tmp_path), tmp_path / "logs")
    try:
        procs.start("probe", ["tests/ros_probe.py", "listen", str(tmp_path), "2", "120"])
        wait_for(lambda: "ready" in procs.log("probe"), 60, "the probe to subscribe", procs)
        bringup = procs.start("bringup", ["launch_scripts/bringup.py", "--preset", "efficient", *tiny,
                                          "--domain-id", "124", "--output-dir", str(tmp_path / "ros"),
                                          "--linger-s", "15"])
        assert bringup.wait(timeout=240) == 0, procs.log("bringup")
        (tmp_path / "run_ended").touch()
        wait_for(lambda: procs.procs["probe"].poll() is not None, 60, "the probe to finish", procs)
    finally:
        procs.stop_all()
    runner, ros = (read_records(tmp_path / name / "run_log.jsonl") for name in ("runner", "ros"))
    assert len(ros) == 3 and strip(ros) == strip(runner)
    probe = read_json(tmp_path / "probe.json")
    obs = np.random.default_rng(0).uniform(-0.3, 0.8, (5, 39))
    for k, path in enumerate(sorted((tmp_path / "ros" / "best").glob("*.npz"))):
        best, sent = np.load(path), np.load(tmp_path / f"best_{k}.npz")
        assert probe["best"][str(k)]["activation"] == str(best["activation"]) == "phase"
        arch = tuple(int(a) for a in sent["architecture"])
        np.testing.assert_array_equal(make_policy(arch, sent["params"], "phase")(obs),
                                      make_policy(arch, best["params"], "phase")(obs))
