"""A hostile participant on the graph, for the bad-input test: it sends malformed or misdirected messages to every
topic and service the suite subscribes to or serves, and records what the nodes report on /diagnostics.

    python tests/ros_fuzz.py OUT.json TIMEOUT

It poses as evaluator "mallory": the evolver leases it work, and it answers that lease only with invalid replies,
then goes silent so the evolver takes the lease back. It also replays a real evaluator's reply (a duplicate).
It holds the run key (AMFEA_KEY_FILE) and signs what it sends: a member of the run with bad input, which the
validators behind the MAC check must stop (non-members are tests/test_auth.py's).
"""

import json
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float32MultiArray, String

from amfea_ros.orchestration import auth
from amfea_ros.orchestration.ownership import Claim
from amfea_ros.transport import qos
from amfea_ros.transport.convert import to_field
from amfea_ros.transport.messages import import_messages
from amfea_ros.transport.names import work_topic

msgs, srvs = import_messages()


MALLORY = "i" + "a" * 16
"""The instance token of the fuzzer's own evaluators (mallory, mallory2)."""


class Signed:
    """A publisher whose messages carry a valid MAC (and, for heartbeats, a growing counter)."""

    def __init__(self, pub, key: bytes) -> None:
        self.pub, self.key, self.counter = pub, key, 0

    def get_subscription_count(self) -> int:
        return self.pub.get_subscription_count()

    def publish(self, msg) -> None:
        if hasattr(msg, "counter"):
            self.counter += 1
            msg.counter = self.counter
        self.pub.publish(auth.sign(msg, self.key))


def main(out_path: str, timeout: float) -> None:
    rclpy.init()
    node = rclpy.create_node("fuzzer")
    key = auth.given_key("")
    pub_fit = Signed(node.create_publisher(msgs.FitnessBatch, "/amfea/fitness", qos.WORK), key)
    pub_status = Signed(node.create_publisher(msgs.EvaluatorStatus, "/amfea/evaluator_status", qos.STATUS), key)
    # several messages in a burst: a depth-1 writer may replace one not yet delivered
    pub_best = Signed(node.create_publisher(msgs.BestPolicy, "/amfea/best_policy", qos.LATCHED_MANY), key)
    pub_claim = node.create_publisher(String, "/amfea/claim", qos.claim(5.0))
    pub_obs = node.create_publisher(Float32MultiArray, "/amfea/policy/reach_v3/observation", qos.STREAM)
    pub_act = node.create_publisher(Float32MultiArray, "/amfea/policy/reach_v3/action", qos.STREAM)
    cli = node.create_client(srvs.GetAction, "/amfea/get_action")
    state = {"mallory_lease": None, "replayed": False, "diag": {}, "sent": [], "answers": [], "e0_leases": set(),
             "e0_work": None}

    def on_lease(m):
        if m.evaluator_id == "mallory" and state["mallory_lease"] is None:
            state["mallory_lease"] = m
        if m.evaluator_id == "e0" and m.run_id != "fuzz-run":
            state["e0_leases"].add(m.lease_id)

    def on_fitness(m):
        # a genuine reply of e0 (not one of our own forgeries, which we hear too)
        if m.evaluator_id == "e0" and m.lease_id in state["e0_leases"] and not state["replayed"]:
            state["replayed"] = True
            pub_fit.pub.publish(m)  # the same reply a second time, as it was signed
            state["sent"].append("duplicate")

    def on_diag(m):
        for s in m.status:
            state["diag"][s.name] = {kv.key: kv.value for kv in s.values}

    def on_status(m):  # the real evaluator e0's work topic, named by its instance: listen to it, and publish on it
        if m.evaluator_id == "e0" and state["e0_work"] is None:
            topic = work_topic("e0", m.instance)
            node.create_subscription(msgs.GenotypeBatch, topic, on_lease, qos.WORK)
            state["e0_work"] = Signed(node.create_publisher(msgs.GenotypeBatch, topic, qos.WORK), key)

    node.create_subscription(msgs.GenotypeBatch, work_topic("mallory", MALLORY), on_lease, qos.WORK)  # ours
    node.create_subscription(msgs.EvaluatorStatus, "/amfea/evaluator_status", on_status, qos.STATUS)
    node.create_subscription(msgs.FitnessBatch, "/amfea/fitness", on_fitness, qos.WORK)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, qos.STATUS)

    def heartbeat(evaluator_id="mallory"):
        h = msgs.EvaluatorStatus()
        h.evaluator_id, h.hostname, h.pid, h.state = evaluator_id, "fuzz", 1, "idle"
        h.instance = MALLORY
        pub_status.publish(h)

    def reply(lease, **change):
        n = len(lease.individual_ids)
        r = msgs.FitnessBatch()
        r.run_id, r.generation, r.lease_id, r.evaluator_id = lease.run_id, lease.generation, lease.lease_id, "mallory"
        r.individual_ids = lease.individual_ids
        r.fitness = to_field(np.ones(n), np.float64)
        r.success = to_field(np.zeros(n), np.float32)
        r.steps = to_field(np.full(n, 10), np.uint32)
        r.errors = [""] * n
        for key, value in change.items():
            setattr(r, key, value)
        pub_fit.publish(r)

    def attack_evolver(lease):
        n = len(lease.individual_ids)
        reply(lease, run_id="someone-else")                                              # foreign_run
        reply(lease, lease_id=lease.lease_id + 10**9)                                    # unknown_lease
        reply(lease, evaluator_id="nobody")                                              # unknown_evaluator
        reply(lease, evaluator_id="mallory2")                                            # wrong_evaluator
        reply(lease, generation=lease.generation + 7)                                    # stale_generation
        reply(lease, fitness=to_field(np.ones(n + 1), np.float64))                       # wrong_length
        reply(lease, individual_ids=to_field(np.arange(10**6, 10**6 + n), np.uint64))    # wrong_ids
        reply(lease, fitness=to_field(np.full(n, np.nan), np.float64))                   # non_finite
        reply(lease, fitness=to_field(np.full(n, np.inf), np.float64))                   # non_finite
        reply(lease, success=to_field(np.full(n, 2.0), np.float32))                      # bad_success
        heartbeat("")                                                                    # bad_heartbeat
        state["sent"].append("evolver")

    def lease_for_e0(**change):
        g = msgs.GenotypeBatch()
        g.run_id, g.generation, g.lease_id, g.evaluator_id = "fuzz-run", 1, 10**9, "e0"
        g.activation, g.episodes, g.steps, g.goals = "tanh", 1, 10, "fixed"
        g.early_success_bonus_form, g.fitness = "per_step", "return"
        arch = [39, 8, 4]
        g.task_indices, g.tasks, g.group_sizes = to_field([0], np.uint32), ["reach-v3"], to_field([1], np.uint32)
        g.layers, g.architectures = to_field([len(arch)], np.uint32), to_field(arch, np.uint32)
        g.individual_ids = to_field([1], np.uint64)
        g.parameters = to_field(np.zeros(39 * 8 + 8 + 8 * 4 + 4), np.float32)
        for key, value in change.items():
            setattr(g, key, value)
        state["e0_work"].publish(g)

    def attack_evaluator():
        lease_for_e0(tasks=["no-such-task-v3"])                                          # unknown_task
        lease_for_e0(architectures=to_field([39, 8], np.uint32), layers=to_field([2], np.uint32))  # bad_architecture
        lease_for_e0(parameters=to_field(np.zeros(7), np.float32))                       # wrong_length
        lease_for_e0(parameters=to_field(np.full(39 * 8 + 8 + 8 * 4 + 4, np.nan), np.float32))  # non_finite
        lease_for_e0(episodes=0)                                                         # bad_settings
        lease_for_e0(goals="sideways")                                                   # bad_settings
        lease_for_e0(parameters=to_field(np.zeros(300_000), np.float32))                 # oversized (limit in test)
        lease_for_e0(evaluator_id="e1")                                                  # not_addressed_here
        state["sent"].append("evaluator")

    def attack_policy_server():
        # a claim (a late one: it owns nothing) announcing a task list that is not one    # bad_tasks
        pub_claim.publish(String(data=Claim("fuzz-run", 1, time.time() + 10**6, "fuzz", 1, "f" * 16,
                                            ("not-a-task",)).to_json(key)))
        b = msgs.BestPolicy()
        b.task_index, b.task, b.activation = 99, "reach-v3", "tanh"                      # unknown_task
        b.architecture = to_field([39, 8, 4], np.uint32)
        b.parameters = to_field(np.zeros(39 * 8 + 8 + 36), np.float32)
        pub_best.publish(b)
        b.task_index, b.architecture = 0, to_field([39, 10**6, 4], np.uint32)            # bad_architecture
        pub_best.publish(b)
        b.architecture = to_field([39, 8, 4], np.uint32)
        b.parameters = to_field(np.full(39 * 8 + 8 + 36, np.inf), np.float32)           # non_finite
        pub_best.publish(b)
        b.parameters = to_field(np.zeros(5), np.float32)                                 # bad_parameters
        pub_best.publish(b)
        pub_obs.publish(Float32MultiArray(data=to_field(np.zeros(5), np.float32)))       # bad_observation / no_policy
        pub_obs.publish(Float32MultiArray(data=to_field(np.full(39, np.nan), np.float32)))
        pub_act.publish(Float32MultiArray(data=to_field(np.zeros(9), np.float32)))       # arm: bad_action
        pub_act.publish(Float32MultiArray(data=to_field(np.full(4, np.nan), np.float32)))
        if cli.wait_for_service(timeout_sec=5):
            for task, obs in (("nope", np.zeros(39)), ("reach", np.zeros(3)), ("reach", np.full(39, np.nan))):
                req = srvs.GetAction.Request()
                req.task, req.observation = task, to_field(obs, np.float32)
                future = cli.call_async(req)
                rclpy.spin_until_future_complete(node, future, timeout_sec=5)
                if future.done():
                    state["answers"].append([future.result().ok, future.result().message])
        state["sent"].append("policy_server")

    print("ready", flush=True)  # the test starts the evolver only after this
    deadline = time.monotonic() + timeout
    last_beat, attacked_evolver, attacked_others = 0.0, False, False

    def counted(diag):
        def total(name):
            return int(diag.get(name, {}).get("rejected.total", 0))

        # the replay is counted apart: other rejections (e0's late replies on a loaded machine) can make the total
        duplicate = int(diag.get("amfea/evolver", {}).get("rejected.duplicate", 0)) >= 1
        return (total("amfea/evolver") >= 12 and duplicate and total("amfea/evaluator/e0") >= 8
                and total("amfea/policy_server") >= 5 and total("amfea/arm_sim") >= 2)
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        now = time.monotonic()
        evolver_counted = int(state["diag"].get("amfea/evolver", {}).get("rejected.total", 0)) >= 10
        if not evolver_counted and now - last_beat > 0.3:
            # mallory (and mallory2) stay alive until the evolver has counted the attack, then go silent
            heartbeat()
            heartbeat("mallory2")
            last_beat = now
        # The evolver is attacked as soon as mallory holds a lease (before the evolver, seeing no heartbeat, takes
        # it back); the other nodes once all their subscriptions have matched.
        if state["mallory_lease"] is not None and not attacked_evolver and pub_fit.get_subscription_count() > 0:
            attacked_evolver = True
            attack_evolver(state["mallory_lease"])
        matched = state["e0_work"] is not None and all(
            p.get_subscription_count() > 0 for p in (state["e0_work"], pub_obs, pub_act, pub_best))
        if attacked_evolver and not attacked_others and matched:
            attacked_others = True
            attack_evaluator()
            attack_policy_server()
        if attacked_others and state["replayed"] and counted(state["diag"]):
            break  # every node has published counters that include the attacks
    with open(out_path, "w") as f:
        json.dump({"sent": state["sent"], "diag": state["diag"], "answers": state["answers"]}, f)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]))
