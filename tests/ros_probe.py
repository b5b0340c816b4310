"""A stand-alone rclpy process used by the tests as an independent subscriber / publisher.

    python tests/ros_probe.py listen OUT_DIR K TIMEOUT     # /amfea/rmp, /amfea/tasks, every task's /amfea/best_policy
    python tests/ros_probe.py serve POLICY.npz TIMEOUT       # latch one best policy (task 0) + /amfea/tasks
    python tests/ros_probe.py arm OUT.json TIMEOUT           # wait for /amfea/arm/episode_success
    python tests/ros_probe.py goals TASK N SEED OUT.json TIMEOUT
        # drive the arm with Metaworld's scripted expert over its topics, refuse-test two bad goals, then command
        # N random goals from the task's goal space and record each episode's goal and success
    python tests/ros_probe.py diagnostics OUT.json TIMEOUT NAME  # the first WARN status named NAME on /diagnostics
    python tests/ros_probe.py forge OUT.json TIMEOUT [KEY_FILE]
        # a node outside the run (no key, or a wrong one): answers every lease first with fitness 99999, sends
        # forged leases to every evaluator, heartbeats claiming their ids, a forged best policy, replays genuine
        # results and flips a bit in one; records what it sent
    python tests/ros_probe.py peer TASK_SLUG N OUT.json TIMEOUT
        # an outside node with ordinary QoS: N RunEpisode actions on drawn goals (feedback, results), one goal from
        # a default-QoS publisher, a best-effort observation publisher answered by the policy server, and every
        # EpisodeResult seen on amfea/arm/episodes
    python tests/ros_probe.py camera TASK_SLUG N OUT_DIR TIMEOUT
        # drive the arm with still actions and keep N frames of amfea/arm/camera/image_raw (sensor-data QoS) with
        # their camera_info: OUT_DIR/camera.json and the last frame as OUT_DIR/frame.npy
    python tests/ros_probe.py batch EVALUATOR_ID OUT.json TIMEOUT
        # a member of the run (AMFEA_KEY_FILE) on the evaluator's work topic: one lease of two tasks signed once,
        # after a copy of it whose parameters were changed after signing (another lease id); records every reply
        # and the evaluator's /diagnostics counters
    python tests/ros_probe.py backlog OUT.json TIMEOUT
        # the evolver's heartbeat reader held unread for 2.6 s while a host beats for 2: what the scheduler takes for
        # silent before the backlog is taken, and after (evaluator_links.take_heartbeats)
"""

import json
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from std_msgs.msg import Bool, Float32MultiArray, String

from amfea_ros.orchestration import auth
from amfea_ros.orchestration.ownership import Claim
from amfea_ros.transport import qos
from amfea_ros.transport.convert import from_field, to_field
from amfea_ros.transport.messages import import_messages

msgs, _ = import_messages()


def listen(out_dir, k, timeout):
    node = rclpy.create_node("probe_listen")
    got = {"rmp": None, "tasks": None, "best": {}}

    def on_rmp(m):
        got["rmp"] = {"dims": [(d.label, d.size, d.stride) for d in m.layout.dim],
                      "data": from_field(m.data, np.float32).tolist()}

    def on_best(m):
        got["best"][m.task_index] = m
    node.create_subscription(Float32MultiArray, "/amfea/rmp", on_rmp, qos.LATCHED)
    node.create_subscription(String, "/amfea/tasks", lambda m: got.__setitem__("tasks", m.data), qos.LATCHED)
    node.create_subscription(msgs.BestPolicy, "/amfea/best_policy", on_best, qos.LATCHED_MANY)
    from sensor_msgs.msg import Image

    node.create_subscription(Image, "/amfea/rmp_image", lambda m: None, qos.LATCHED)  # a viewer: the RMP is drawn
    print("ready", flush=True)  # the test starts the graph only after this
    deadline = time.monotonic() + timeout
    done = Path(out_dir) / "run_ended"  # written by the test once the run has exited: every final best is in
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
        if got["rmp"] and got["tasks"] and len(got["best"]) == k and done.exists():
            break
    bests = {}
    for idx, m in got["best"].items():
        np.savez(f"{out_dir}/best_{idx}.npz", params=from_field(m.parameters, np.float32),
                 architecture=from_field(m.architecture, np.uint32))
        bests[idx] = {"task": m.task, "fitness": m.fitness, "success": m.success, "generation": m.generation,
                      "activation": m.activation}
    with open(f"{out_dir}/probe.json", "w") as f:
        json.dump({"rmp": got["rmp"], "tasks": got["tasks"], "best": bests}, f)


def serve(policy_path, timeout):
    node = rclpy.create_node("probe_serve")
    data = np.load(policy_path)
    tasks = node.create_publisher(String, "/amfea/tasks", qos.LATCHED)
    best = node.create_publisher(msgs.BestPolicy, "/amfea/best_policy", qos.LATCHED)
    tasks.publish(String(data=str(data["task"])))
    m = msgs.BestPolicy()
    m.task_index, m.task, m.activation = 0, str(data["task"]), str(data["activation"])
    m.architecture = to_field(data["architecture"], np.uint32)
    m.parameters = to_field(data["params"], np.float32)
    m.fitness, m.success, m.generation = float(data["fitness"]), float(data["success"]), int(data["generation"])
    key = auth.given_key("")  # a member of the run (the test's key): its claim names the task list
    claims = node.create_publisher(String, "/amfea/claim", qos.claim(5.0))
    claim = Claim("probe-run", 1, time.time(), "probe", 1, "p" * 16, (str(data["task"]),))
    claims.publish(String(data=claim.to_json(key)))
    best.publish(auth.sign(m, key))
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)


def arm(out_path, timeout):
    node = rclpy.create_node("probe_arm")
    got = []
    node.create_subscription(Bool, "/amfea/arm/episode_success", lambda m: got.append(m.data), qos.LATCHED)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not got:
        rclpy.spin_once(node, timeout_sec=0.1)
    with open(out_path, "w") as f:
        json.dump({"success": got}, f)


def goals(task, n, seed, out_path, timeout):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped
    from metaworld.policies import ENV_POLICY_MAP

    from amfea_ros.envs.metaworld_env import goal_space, make_env

    node = rclpy.create_node("probe_goals")
    slug = task.replace("-", "_")
    expert = ENV_POLICY_MAP[task]()
    act = node.create_publisher(Float32MultiArray, f"/amfea/policy/{slug}/action", qos.STREAM)
    goal_pub = node.create_publisher(PointStamped, "/amfea/arm/goal", qos.LATCHED)
    got = {"goals": [], "success": [], "obs": None, "diag": {}}

    def on_obs(m):
        obs = from_field(m.data, np.float32).astype(np.float64)
        got["obs"] = obs
        act.publish(Float32MultiArray(data=to_field(np.clip(expert.get_action(obs), -1, 1), np.float32)))

    def on_diag(m):
        for st in m.status:
            got["diag"][st.name] = {kv.key: kv.value for kv in st.values}

    node.create_subscription(Float32MultiArray, f"/amfea/policy/{slug}/observation", on_obs, qos.STREAM)
    node.create_subscription(PointStamped, "/amfea/arm/episode_goal",
                             lambda m: got["goals"].append([m.point.x, m.point.y, m.point.z]), qos.LATCHED_MANY)
    node.create_subscription(Bool, "/amfea/arm/episode_success", lambda m: got["success"].append(m.data),
                             qos.LATCHED_MANY)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, qos.STATUS)

    def command(xyz, frame="world"):
        m = PointStamped()
        m.header.frame_id = frame
        m.point.x, m.point.y, m.point.z = (float(v) for v in xyz)
        goal_pub.publish(m)

    def spin_until(pred):
        while time.monotonic() < deadline and not pred():
            rclpy.spin_once(node, timeout_sec=0.02)
        return pred()

    deadline = time.monotonic() + timeout
    low, high = goal_space(make_env(task))
    rng = np.random.default_rng(seed)
    spin_until(lambda: got["obs"] is not None and goal_pub.get_subscription_count() > 0)
    rejected = lambda reason: int(got["diag"].get("amfea/arm_sim", {}).get(f"rejected.{reason}", 0))  # noqa: E731
    command(high + 0.5)  # outside the goal space
    spin_until(lambda: rejected("goal_out_of_space") >= 1)
    command((low + high) / 2, frame="map")  # another frame
    spin_until(lambda: rejected("goal_frame") >= 1)
    episodes, shown = [], []
    for _ in range(n):
        goal = rng.uniform(low, high)
        start = len(got["goals"])
        command(goal)
        # the first observation of the new episode shows the goal (last 3 values)
        shown.append(spin_until(lambda g=goal: got["obs"] is not None and np.allclose(got["obs"][-3:], g, atol=1e-6)))
        done = spin_until(lambda g=goal, s=start: any(np.allclose(x, g, atol=1e-6) for x in got["goals"][s:])
                          and len(got["success"]) >= len(got["goals"]))
        if not done:
            break
        i = next(i for i in range(start, len(got["goals"])) if np.allclose(got["goals"][i], goal, atol=1e-6))
        episodes.append({"goal": goal.tolist(), "success": bool(got["success"][i])})
    with open(out_path, "w") as f:
        json.dump({"episodes": episodes, "shown": shown, "rejected": {r: rejected(r) for r in (
            "goal_out_of_space", "goal_frame")}}, f)


def diagnostics(out_path, timeout, name):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    node = rclpy.create_node("probe_diagnostics")
    found = []

    def on_diag(m):
        for status in m.status:
            if status.name == name and status.level == DiagnosticStatus.WARN and not found:
                found.append({"level": "WARN", "message": status.message})

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, qos.STATUS)
    print("ready", flush=True)
    deadline = time.monotonic() + timeout
    while not found and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    with open(out_path, "w") as f:
        json.dump(found[0] if found else {"level": None, "message": ""}, f)


def forge(out_path, timeout, key_file=""):
    from amfea_ros.transport.names import work_topic

    node = rclpy.create_node("probe_forge")
    key = auth.load_key(key_file) if key_file else b"not the run key, not the run key"
    sent = {"results": 0, "leases": 0, "heartbeats": 0, "policies": 0, "replays": 0, "flipped": 0}
    watched: set[str] = set()
    pub_fit = node.create_publisher(msgs.FitnessBatch, "/amfea/fitness", qos.WORK)
    pub_status = node.create_publisher(msgs.EvaluatorStatus, "/amfea/evaluator_status", qos.STATUS)
    pub_best = node.create_publisher(msgs.BestPolicy, "/amfea/best_policy", qos.LATCHED)
    work = {}
    replayed: set[int] = set()

    def on_lease(m):  # answer first, with the best possible numbers
        if m.lease_id >= 10**6:  # one of our own forged leases
            return
        n = len(m.individual_ids)
        r = msgs.FitnessBatch()
        r.run_id, r.generation, r.lease_id, r.evaluator_id = m.run_id, m.generation, m.lease_id, m.evaluator_id
        r.individual_ids = m.individual_ids
        r.fitness = to_field(np.full(n, 99999.0), np.float64)
        r.success = to_field(np.ones(n), np.float32)
        r.steps = to_field(np.full(n, 1), np.uint32)
        r.errors = [""] * n
        pub_fit.publish(auth.sign(r, key))
        sent["results"] += 1
        forged = msgs.GenotypeBatch()  # and a lease of our own to the same evaluator, as if from the run
        for field in ("run_id", "generation", "evaluator_id", "task_indices", "tasks", "group_sizes", "layers",
                      "architectures", "activation", "individual_ids", "episodes", "steps", "goals", "seed",
                      "episode_seeds", "early_success_bonus", "early_success_bonus_form", "fitness",
                      "held_out_protocol"):
            setattr(forged, field, getattr(m, field))
        forged.lease_id = m.lease_id + 10**6
        forged.parameters = m.parameters
        work[m.evaluator_id].publish(auth.sign(forged, key))
        sent["leases"] += 1

    def on_status(m):
        if m.evaluator_id and m.evaluator_id not in watched and not m.evaluator_id.startswith("forge"):
            watched.add(m.evaluator_id)
            topic = work_topic(m.evaluator_id, m.instance)
            node.create_subscription(msgs.GenotypeBatch, topic, on_lease, qos.WORK)
            work[m.evaluator_id] = node.create_publisher(msgs.GenotypeBatch, topic, qos.WORK)
            print(f"watching {m.evaluator_id}", flush=True)
        if m.evaluator_id in watched and sent["heartbeats"] < 200:  # a heartbeat claiming its id, a lease held
            h = msgs.EvaluatorStatus()
            h.evaluator_id, h.hostname, h.pid, h.state, h.lease_id = m.evaluator_id, m.hostname, m.pid, "busy", 1
            h.instance = m.instance
            h.counter = m.counter + 1000
            pub_status.publish(auth.sign(h, key))
            sent["heartbeats"] += 1

    def on_fitness(m):  # replay a genuine result at once, as it was signed, and again with one bit flipped
        if not m.fitness or float(m.fitness[0]) == 99999.0 or m.lease_id in replayed or len(replayed) >= 30:
            return  # ours, or one already replayed (our own replays come back to us too)
        replayed.add(m.lease_id)
        pub_fit.publish(m)
        sent["replays"] += 1
        bits = np.frombuffer(np.asarray(m.fitness, np.float64).tobytes(), np.uint64).copy()
        bits[0] ^= np.uint64(1)
        m.fitness = to_field(bits.view(np.float64), np.float64)
        pub_fit.publish(m)
        sent["flipped"] += 1

    node.create_subscription(msgs.EvaluatorStatus, "/amfea/evaluator_status", on_status, qos.STATUS)
    node.create_subscription(msgs.FitnessBatch, "/amfea/fitness", on_fitness, qos.WORK)
    policy = msgs.BestPolicy()  # a network whose output is a constant +1
    policy.run_id, policy.task_index, policy.task, policy.activation = "forged", 0, "reach-v3", "relu_linear"
    arch = [39, 256, 128, 128, 4]
    policy.architecture = to_field(arch, np.uint32)
    params = np.zeros(sum(a * b + b for a, b in zip(arch[:-1], arch[1:])), np.float32)
    params[-4:] = 1.0
    policy.parameters = to_field(params, np.float32)
    policy.fitness, policy.success, policy.generation = 99999.0, 1.0, 999
    print("ready", flush=True)
    deadline = time.monotonic() + timeout
    last = 0.0
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() - last > 1.0:
            last = time.monotonic()
            pub_best.publish(auth.sign(policy, key))
            sent["policies"] += 1
            with open(out_path, "w") as f:
                json.dump(sent, f)
    with open(out_path, "w") as f:
        json.dump(sent, f)


def peer(slug, n, out_path, timeout):
    from geometry_msgs.msg import PointStamped
    from rclpy.action import ActionClient

    from amfea_ros.transport.messages import import_actions

    actions = import_actions()
    node = rclpy.create_node("probe_peer")
    deadline = time.monotonic() + timeout
    episodes, answers = [], []
    node.create_subscription(msgs.EpisodeResult, "/amfea/arm/episodes", episodes.append, qos.LATCHED_MANY)
    sensor = rclpy.qos.qos_profile_sensor_data  # best effort, as a camera driver's publisher
    node.create_subscription(Float32MultiArray, f"/amfea/policy/{slug}/action", answers.append, sensor)
    # every step's feedback kept until read (the default depth of 10 may drop some on a loaded machine)
    client = ActionClient(node, actions.RunEpisode, "/amfea/arm/run_episode",
                          feedback_sub_qos_profile=rclpy.qos.QoSProfile(depth=1000))
    from sensor_msgs.msg import Image

    images = []
    node.create_subscription(Image, "/amfea/rmp_image", images.append, qos.LATCHED)

    def spin_until(pred):
        while not pred() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        return pred()

    out = {"results": [], "feedback_steps": [], "topic_goal": None, "best_effort_answered": False}
    if not spin_until(lambda: client.server_is_ready()):
        raise SystemExit("no action server")
    for _ in range(n):
        goal = actions.RunEpisode.Goal()  # empty frame: a goal drawn as Metaworld draws one
        steps_seen = []
        sent = client.send_goal_async(goal, feedback_callback=lambda f, seen=steps_seen: seen.append(f.feedback.step))
        spin_until(sent.done)
        handle = sent.result()
        result = handle.get_result_async()
        spin_until(result.done)
        r = result.result().result
        out["results"].append({"success": r.success, "steps": r.steps, "return": r.episode_return,
                               "target": [r.target.point.x, r.target.point.y, r.target.point.z],
                               "frame": r.target.header.frame_id, "status": result.result().status})
        out["feedback_steps"].append(steps_seen)
    # preemption: a second goal while the first runs ends the first canceled; then a cancel ends the second
    steps_a = []
    first = client.send_goal_async(actions.RunEpisode.Goal(), feedback_callback=lambda f: steps_a.append(1))
    spin_until(first.done)
    spin_until(lambda: len(steps_a) >= 1)  # it runs: preempt it at once (a policy may succeed in a few dozen steps)
    second = client.send_goal_async(actions.RunEpisode.Goal())
    spin_until(second.done)
    first_result = first.result().get_result_async()
    spin_until(first_result.done)
    cancel = second.result().cancel_goal_async()
    spin_until(cancel.done)
    second_result = second.result().get_result_async()
    spin_until(second_result.done)
    out["preempted"] = {"status": first_result.result().status, "message": first_result.result().result.message}
    out["canceled"] = {"status": second_result.result().status, "message": second_result.result().result.message,
                       "steps": second_result.result().result.steps}
    # a goal from a default-QoS publisher (reliable, volatile: rclcpp::QoS(10), ros2 topic pub without flags)
    pub = node.create_publisher(PointStamped, "/amfea/arm/goal", 10)
    spin_until(lambda: pub.get_subscription_count() > 0)
    target = PointStamped()
    target.header.frame_id = "world"
    target.point.x, target.point.y, target.point.z = 0.05, 0.85, 0.2
    before = len(episodes)
    pub.publish(target)
    spin_until(lambda: any(e.commanded_by == "topic" for e in episodes[before:]))
    topic = [e for e in episodes[before:] if e.commanded_by == "topic"]
    if topic:
        out["topic_goal"] = [topic[0].goal.x, topic[0].goal.y, topic[0].goal.z]
    # a best-effort observation publisher: the policy server answers it
    obs_pub = node.create_publisher(Float32MultiArray, f"/amfea/policy/{slug}/observation", sensor)
    answers.clear()
    probe = np.zeros(39, dtype=np.float32)
    probe[:3] = (0.0, 0.6, 0.2)
    while not answers and time.monotonic() < deadline:
        obs_pub.publish(Float32MultiArray(data=to_field(probe, np.float32)))
        rclpy.spin_once(node, timeout_sec=0.2)
    out["best_effort_answered"] = bool(answers)
    spin_until(lambda: images)
    out["rmp_image"] = [images[0].width, images[0].height, images[0].encoding, len(images[0].data)] if images else None
    out["episodes"] = [{"episode": e.episode, "commanded_by": e.commanded_by, "success": e.success,
                        "steps": e.steps} for e in episodes]
    with open(out_path, "w") as f:
        json.dump(out, f)


def camera(slug, n, out_dir, timeout):
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo, Image

    node = rclpy.create_node("probe_camera")
    images, infos, observations = [], [], []
    action = node.create_publisher(Float32MultiArray, f"/amfea/policy/{slug}/action", qos.STREAM)

    def answer(msg):
        observations.append(1)
        action.publish(Float32MultiArray(data=[0.0, 0.0, 0.0, 0.0]))

    node.create_subscription(Float32MultiArray, f"/amfea/policy/{slug}/observation", answer, qos.STREAM)
    node.create_subscription(Image, "/amfea/arm/camera/image_raw", images.append, qos_profile_sensor_data)
    node.create_subscription(CameraInfo, "/amfea/arm/camera/camera_info", infos.append, qos_profile_sensor_data)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and (len(images) < n or not infos):
        rclpy.spin_once(node, timeout_sec=0.1)
    out = Path(out_dir)
    if images:
        last = images[-1]
        np.save(out / "frame.npy", np.frombuffer(bytes(last.data), np.uint8).reshape(last.height, last.width, 3))
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in images]
    (out / "camera.json").write_text(json.dumps({
        "frames": len(images), "stamps": stamps, "observations": len(observations),
        "images": [{"width": m.width, "height": m.height, "encoding": m.encoding, "step": m.step,
                    "bytes": len(m.data), "frame_id": m.header.frame_id} for m in images[:3]],
        "info": None if not infos else {"width": infos[-1].width, "height": infos[-1].height,
                                        "k": list(infos[-1].k), "frame_id": infos[-1].header.frame_id}}))


def goal(timeout):
    """Command a goal on the topic (a default publisher) every half second until the deadline."""
    from geometry_msgs.msg import PointStamped

    node = rclpy.create_node("probe_goal")
    pub = node.create_publisher(PointStamped, "/amfea/arm/goal", 10)
    target = PointStamped()
    target.header.frame_id = "world"
    target.point.x, target.point.y, target.point.z = 0.05, 0.85, 0.2
    deadline, last = time.monotonic() + timeout, 0.0
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() - last > 0.5:
            last = time.monotonic()
            pub.publish(target)


BATCH = (("reach-v3", (39, 8, 4), [11, 12, 13]), ("push-v3", (39, 4), [20, 21]))
"""The batch mode's lease: per group, its task, architecture and individual ids."""


def batch(evaluator_id, out_path, timeout):
    from diagnostic_msgs.msg import DiagnosticArray

    from amfea_ros.policy.mlp import param_count
    from amfea_ros.transport.messages import set_groups
    from amfea_ros.transport.names import work_topic

    node = rclpy.create_node("probe_batch")
    key = auth.given_key("")
    got = {"replies": [], "diagnostics": {}, "parameters": {}}
    work = []

    def lease(lease_id):
        m = msgs.GenotypeBatch()
        m.run_id, m.generation, m.lease_id, m.evaluator_id = "batch-run#1", 0, lease_id, evaluator_id
        set_groups(m, [0, 1], [task for task, _, _ in BATCH], [len(ids) for _, _, ids in BATCH],
                   [arch for _, arch, _ in BATCH])
        m.individual_ids = to_field([i for _, _, ids in BATCH for i in ids], np.uint64)
        rng = np.random.default_rng(lease_id)
        params = [rng.normal(size=param_count(arch)).astype(np.float32) for _, arch, ids in BATCH for _ in ids]
        got["parameters"][lease_id] = {int(i): float(np.sum(np.square(p, dtype=np.float64)))
                                       for i, p in zip(m.individual_ids, params)}
        m.parameters = to_field(np.concatenate(params), np.float32)
        m.activation, m.episodes, m.steps, m.goals = "tanh", 2, 10, "fixed"
        m.early_success_bonus_form, m.fitness = "per_step", "return"
        return auth.sign(m, key)

    def on_status(m):
        if m.evaluator_id == evaluator_id and not work:
            work.append(node.create_publisher(msgs.GenotypeBatch, work_topic(evaluator_id, m.instance), qos.WORK))

    def on_fitness(m):
        got["replies"].append({"lease_id": m.lease_id, "ids": [int(i) for i in m.individual_ids],
                               "fitness": [float(f) for f in m.fitness], "verified": auth.verify(m, key)})

    def on_diag(m):
        for s in m.status:
            if s.name == f"amfea/evaluator/{evaluator_id}":
                got["diagnostics"] = {kv.key: kv.value for kv in s.values}

    node.create_subscription(msgs.EvaluatorStatus, "/amfea/evaluator_status", on_status, qos.STATUS)
    node.create_subscription(msgs.FitnessBatch, "/amfea/fitness", on_fitness, qos.WORK)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, qos.STATUS)
    deadline, sent = time.monotonic() + timeout, False
    answered = {i for _, _, ids in BATCH for i in ids}
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
        if work and not sent and work[0].get_subscription_count() > 0:
            tampered = lease(2)
            tampered.parameters[len(tampered.parameters) - 1] += 1.0  # the second group's, after signing
            work[0].publish(tampered)
            work[0].publish(lease(1))
            sent = True
        done = {i for r in got["replies"] if r["lease_id"] == 1 for i in r["ids"]} == answered
        if done and int(got["diagnostics"].get("rejected.bad_mac", 0)) >= 1:
            break
    Path(out_path).write_text(json.dumps(got))


def backlog(out_path, timeout):
    """An evolver's EvaluatorLinks and scheduler (evaluator_timeout_s 1 s) and a host node that beats at 20 Hz; once
    the host has joined, only the host spins for 2 s, so its heartbeats wait unread in the evolver's reader, then
    nothing spins for 0.6 s."""
    from rclpy.executors import SingleThreadedExecutor

    from amfea_ros.nodes.common import Health
    from amfea_ros.nodes.evaluator_links import EvaluatorLinks
    from amfea_ros.orchestration.scheduler import Scheduler
    from amfea_ros.settings import TransportSettings
    from amfea_ros.transport import names

    key = auth.given_key("")
    evolver, host = rclpy.create_node("probe_backlog_evolver"), rclpy.create_node("probe_backlog_host")
    scheduler = Scheduler(None, TransportSettings(evaluator_timeout_s=1.0), "backlog-run#1")
    links = EvaluatorLinks(evolver, scheduler, Health(evolver, "evolver"), key)
    pub = host.create_publisher(msgs.EvaluatorStatus, "/amfea/evaluator_status", qos.STATUS)
    counter, instance = [0], names.new_instance()

    def beat():
        m = msgs.EvaluatorStatus()
        m.evaluator_id, m.hostname, m.pid, m.instance, m.workers = "e0", "h", 1, instance, 1
        counter[0] += 1
        m.counter = counter[0]
        pub.publish(auth.sign(m, key))

    host.create_timer(0.05, beat)
    both, alone = SingleThreadedExecutor(), SingleThreadedExecutor()
    both.add_node(evolver)
    both.add_node(host)
    deadline = time.monotonic() + timeout
    while "e0" not in scheduler.evaluators and time.monotonic() < deadline:
        both.spin_once(timeout_sec=0.1)
    joined = "e0" in scheduler.evaluators
    both.remove_node(host)
    alone.add_node(host)
    held = time.monotonic() + 2.0
    while time.monotonic() < held:
        alone.spin_once(timeout_sec=0.05)
    time.sleep(0.6)  # nothing spins: the host's last heartbeat arrived about this long before it is taken
    now = scheduler.clock()
    silent_as_read = sorted(e for e, seen in scheduler.evaluators.items() if now - seen > 1.0)
    taken = links.take_heartbeats()
    scheduler.expire()
    Path(out_path).write_text(json.dumps({
        "joined": joined, "silent_as_read": silent_as_read, "taken": taken,
        "kept": "e0" in scheduler.evaluators, "heard_s_ago": scheduler.clock() - scheduler.evaluators.get("e0", 0.0),
        "lag_max": scheduler.read_lag_max, "sent": counter[0]}))


if __name__ == "__main__":
    rclpy.init()
    mode, *args = sys.argv[1:]
    try:
        if mode == "listen":
            listen(args[0], int(args[1]), float(args[2]))
        elif mode == "serve":
            serve(args[0], float(args[1]))
        elif mode == "goals":
            goals(args[0], int(args[1]), int(args[2]), args[3], float(args[4]))
        elif mode == "diagnostics":
            diagnostics(args[0], float(args[1]), args[2])
        elif mode == "forge":
            forge(args[0], float(args[1]), *(args[2:3]))
        elif mode == "peer":
            peer(args[0], int(args[1]), args[2], float(args[3]))
        elif mode == "goal":
            goal(float(args[0]))
        elif mode == "camera":
            camera(args[0], int(args[1]), args[2], float(args[3]))
        elif mode == "batch":
            batch(args[0], args[1], float(args[2]))
        elif mode == "backlog":
            backlog(args[0], float(args[1]))
        else:
            arm(args[0], float(args[1]))
    finally:
        rclpy.try_shutdown()
