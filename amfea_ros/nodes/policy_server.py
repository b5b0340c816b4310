"""The policy server: keeps the current best policy of every task and turns observations into actions.

Per task: ``/amfea/policy/<task>/observation`` in (std_msgs/Float32MultiArray, 39 values) and
``/amfea/policy/<task>/action`` out (std_msgs/Float32MultiArray, 4 values), where <task> is the task name with
``-`` as ``_`` (e.g. ``reach_v3``; twin tasks get a ``_<index>`` suffix). Service ``/amfea/get_action``
(amfea_msgs/srv/GetAction) for one-shot queries.
"""

from __future__ import annotations

import numpy as np
from std_msgs.msg import Float32MultiArray, String

from ..core.tasks import ACT_DIM, COMPLEXITY, OBS_DIM
from ..orchestration import auth
from ..orchestration.locks import Locked, namespace_lock
from ..orchestration.policyfile import load_policies, policy_problem
from ..policy import Policy, make_policy
from ..runlog import RunPaths, read_records
from ..transport import messages, names, qos
from ..transport.convert import from_field, to_field
from ..transport.messages import import_messages
from ..transport.names import domain_id, find_task, task_slug
from .claims import ClaimListener
from .common import Health, SuiteNode, declare_settings, run_node
from .rmp_image import RmpImage

msg_types, srv_types = import_messages()

MAX_TASKS = 1000
"""Bound on a task list (a forged one cannot exhaust memory; the architecture's: core.tasks.mlp_shape_problem)."""


class PolicyServerNode(SuiteNode):
    def work_in_hand(self) -> bool:
        """Nothing a stop could lose: a signal ends this node cleanly (exit 0)."""
        return False

    def __init__(self) -> None:
        super().__init__("policy_server")
        settings = declare_settings(self, "policy_server")
        self.prefix = settings.policy_server.topic_prefix.rstrip("/")
        self.policies: dict[int, tuple[Policy, object]] = {}
        self.tasks: list[str] = []
        self.streams: dict[int, tuple] = {}
        self.health = Health(self, "policy_server")
        self.serving = settings.policy_server.policies
        self.settings = settings

    def configure(self) -> None:
        """A finished run's files served (after listening for a live evolver), or the live run's policies
        subscribed to."""
        settings = self.settings
        if self.serving:
            self.serve_files(self.serving, settings.transport, settings.evaluator.key_file)
        else:
            # The live run's policies only: signed best policies, and the task list of the run's signed claim.
            self.key = auth.given_key(settings.evaluator.key_file)
            self.create_subscription(msg_types.BestPolicy, names.BEST_POLICY, self.on_best, qos.LATCHED_MANY)
            self.run_claims = ClaimListener(self, settings.transport.claim_lease_s, self.key, self.health,
                                            on_claim=self.on_claim)
        self.create_service(srv_types.GetAction, names.GET_ACTION, self.on_get_action)

    def on_claim(self, claim) -> None:
        if claim.tasks:
            self.on_tasks(String(data=",".join(claim.tasks)))

    def serve_files(self, path: str, transport, key_file: str) -> None:
        """Serve a finished run's policies (every file checked first), as the run published them: the task list and
        each task's best policy on the latched topics. Refused (ValueError: exit 2) where an evolver is live in the
        namespace, which would be a second writer of those topics; the namespace's lock is then held while serving,
        so that no evolver starts in it on this host."""
        served = load_policies(path)
        domain = domain_id()
        way_out = ("serve in another namespace (bringup.py --serve RUN --namespace /served) or stop that run")
        try:
            self.namespace_lock = namespace_lock(domain, self.get_namespace()).acquire(role="policy_server")
        except Locked as exc:
            raise ValueError(f"{exc}: an evolver is live there; {way_out}") from None
        # Signed with the run's key where there is one (consumers can check what they get), else a key of its own.
        self.key = auth.run_key(key_file, served.run_dir)
        listener = ClaimListener(self, transport.claim_lease_s, self.key)

        def live_evolver() -> str | None:
            alive = listener.claims.alive() + listener.unverified.alive()
            return (f"an evolver is live in namespace {self.get_namespace()} ({alive[0].describe()}); {way_out}"
                    if alive else None)

        listener.settle(transport.peer_check_s, live_evolver)  # (an evolver listed but not heard: a lease longer)
        self.destroy_subscription(listener.sub)
        self.publish_run(served)
        self.publish_final_rmp(served)
        self.get_logger().info(f"serving {len(served.policies)} policies of {path}: "
                               + ", ".join(f"{p.index}:{p.task} (generation {p.generation})" for p in served.policies))

    def publish_final_rmp(self, served) -> None:
        """A served run's last RMP, as during the run: the tensor on amfea/rmp and its picture on amfea/rmp_image."""
        log = RunPaths(served.run_dir).log if served.run_dir is not None else None
        records = read_records(log) if log is not None and log.exists() else []
        if not records:
            return
        rmp = np.asarray(records[-1]["rmp"], dtype=np.float32)
        self.pub_rmp = self.create_publisher(Float32MultiArray, names.RMP, qos.LATCHED)
        self.pub_rmp.publish(messages.rmp_array(rmp))
        self.rmp_image = RmpImage(self, served.tasks, 0.0)
        self.rmp_image.final(rmp, records[-1]["generation"])

    def publish_run(self, served) -> None:
        tasks = served.tasks
        self.pub_tasks = self.create_publisher(String, names.TASKS, qos.LATCHED)
        self.pub_tasks.publish(String(data=",".join(tasks)))
        self.set_tasks(tasks)
        self.pub_best = []
        for p in served.policies:
            msg = auth.sign(messages.best_policy_of_file(msg_types, p), self.key)
            for topic in (names.BEST_POLICY, names.best_policy(p.task, p.index, tasks.count(p.task) > 1)):
                pub = self.create_publisher(msg_types.BestPolicy, topic, qos.LATCHED)
                pub.publish(msg)
                self.pub_best.append(pub)
            self.policies[p.index] = (p.policy(), msg)

    def on_tasks(self, msg) -> None:
        tasks = [t for t in msg.data.split(",") if t]
        unknown = [t for t in tasks if t not in COMPLEXITY]
        if not tasks or unknown or len(tasks) > MAX_TASKS:
            return self.health.reject("bad_tasks", f"task list {msg.data[:200]!r}: unknown {unknown[:5]} or empty")
        self.set_tasks(tasks)

    def set_tasks(self, tasks: list[str]) -> None:
        if tasks == self.tasks:
            return
        if self.tasks and tasks[: len(self.tasks)] != self.tasks:
            # a new run with other tasks: policies of the old task indices no longer apply
            self.get_logger().info("the task list changed: dropping the policies of the previous run")
            self.policies.clear()
        self.tasks = tasks
        for k, task in enumerate(tasks):
            if k in self.streams:
                continue
            slug = task_slug(task, k, tasks.count(task) > 1)
            pub = self.create_publisher(Float32MultiArray, f"{self.prefix}/{slug}/action", qos.STREAM)
            # observations from the suite's arm (reliable) or any best-effort (sensor-data QoS) publisher
            sub = qos.subscribe_any(self, Float32MultiArray, f"{self.prefix}/{slug}/observation",
                                    lambda m, k=k: self.on_observation(k, m), (qos.STREAM, qos.BEST_EFFORT_STREAM))
            self.streams[k] = (pub, sub)
        self.get_logger().info(f"serving {len(tasks)} tasks under {self.prefix}/<task>/{{observation,action}}")

    def on_best(self, msg) -> None:
        where = f"best policy for task {msg.task_index} ({msg.task[:80]!r})"
        if not auth.verify(msg, self.key):
            return self.health.reject("bad_mac", f"{where} claiming run {msg.run_id[:80]!r}")
        arch = tuple(int(a) for a in from_field(msg.architecture, np.uint32))
        if self.tasks and (msg.task_index >= len(self.tasks) or self.tasks[msg.task_index] != msg.task):
            return self.health.reject("unknown_task", f"{where}: not in the task list {self.tasks}")
        params = from_field(msg.parameters, np.float32)
        problem = policy_problem(msg.task, arch, params, msg.activation)
        if problem is not None:  # a wrong count or activation: the parameters do not make the policy
            reason = "bad_parameters" if problem[0] in ("wrong_length", "bad_activation") else problem[0]
            return self.health.reject(reason, f"{where}: {problem[1]}")
        policy = make_policy(arch, params, msg.activation)
        old = self.policies.get(msg.task_index)
        if old is not None and old[1].generation > msg.generation:  # replayed, or an older one arriving late
            return self.health.reject("replayed", f"{where}: generation {msg.generation}, older than the held "
                                                  f"{old[1].generation}")
        self.policies[msg.task_index] = (policy, msg)
        self.get_logger().info(f"task {msg.task_index} ({msg.task}): policy of generation {msg.generation}, "
                               f"fitness {msg.fitness:.1f}, success {msg.success:.2f}")

    def act(self, task_index: int, obs: np.ndarray) -> np.ndarray:
        policy, _ = self.policies[task_index]
        return policy(obs)

    def on_observation(self, task_index: int, msg) -> None:
        obs = from_field(msg.data, np.float32)
        if task_index not in self.policies:
            return self.health.reject("no_policy", f"observation for task {task_index} before any policy arrived")
        if obs.shape != (OBS_DIM,) or not np.all(np.isfinite(obs)):
            return self.health.reject("bad_observation", f"task {task_index}: observation must be {OBS_DIM} "
                                                         f"finite values, got {obs.size}")
        self.health.count("actions")
        self.streams[task_index][0].publish(messages.labelled(self.act(task_index, obs), messages.ACTION_LAYOUT))

    def on_get_action(self, request, response):
        """The task by its Metaworld name, its topic slug or its index (a twin by its index or slug)."""
        obs = from_field(request.observation, np.float32)
        try:
            k = find_task(self.tasks, request.task[:200])
        except ValueError as exc:
            k, problem = None, str(exc)
        if k is not None and k not in self.policies:
            problem = f"no policy for task {k} ({self.tasks[k]}) yet"
        if k is None or k not in self.policies:
            response.ok, response.message = False, problem
            self.health.reject("no_policy", response.message)
        elif obs.shape != (OBS_DIM,) or not np.all(np.isfinite(obs)):
            response.ok, response.message = False, f"observation must be {OBS_DIM} finite values, got {obs.size}"
            self.health.reject("bad_observation", response.message)
        else:
            self.health.count("service_calls")
            action = self.act(k, obs)
            assert action.shape == (ACT_DIM,)
            response.ok, response.message = True, ""
            response.action = to_field(action, np.float32)
            response.generation = self.policies[k][1].generation
        return response


def main(argv: list[str] | None = None) -> int:
    return run_node(PolicyServerNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
