"""The evolver's side of its evaluators: their heartbeats checked (MAC, replays, the scheduler's view), a work topic
per evaluator process, readiness before a lease is sent, and the warning while work waits with no one to do it."""

from __future__ import annotations

import time

import numpy as np

from ..orchestration import auth
from ..orchestration.jobs import training_seeds
from ..orchestration.scheduler import STALE
from ..orchestration.timing import Stopwatch
from ..transport import messages, names, qos
from .common import LIVENESS_LINE

msg_types, _ = messages.import_messages()

IMPLAUSIBLE_WAIT_S = 600.0
"""A heartbeat's wait to be read above this is not believed: its arrival time is on another clock."""


class EvaluatorLinks:
    """Heartbeats in, leases out, for one evolver node (``node``: create/destroy publishers, the logger)."""

    def __init__(self, node, scheduler, health, key: bytes, transport: Stopwatch | None = None) -> None:
        self.node, self.scheduler, self.health, self.key = node, scheduler, health, key
        self.transport = transport or Stopwatch()  # the time leases out and results in take (their MACs included)
        # evaluator id -> the instance token of its process and the publisher of that process's work topic
        self.work: dict[str, tuple[str, object]] = {}
        self.made: dict[str, tuple[str, float]] = {}  # id -> (instance, when its work topic was made), until matched
        self.matched: set = set()  # the work topics' publishers that have matched their evaluator
        # (evaluator id, instance) -> the last counter; kept for departed processes too, so that a replay of an old
        # process's heartbeat is refused instead of being taken for a restart
        self.counters: dict[tuple[str, str], int] = {}
        self.last_seen, self.last_warning = time.monotonic(), 0.0
        self.told_clock = False  # a heartbeat's arrival time not on this process's clock was said in the log
        self.sub_status = node.create_subscription(msg_types.EvaluatorStatus, names.EVALUATOR_STATUS, self.on_status,
                                                   qos.HEARTBEATS)

    def turn(self) -> None:
        """Each turn of the evolver's loop: every heartbeat waiting taken (:meth:`take_heartbeats`), then the
        scheduler's turn (its own stalls, then the silences and the leases' timeouts)."""
        self.take_heartbeats()
        self.scheduler.turn()

    def take_heartbeats(self, most: int = 10_000) -> int:
        """The heartbeats that wait unread, taken now (up to ``most``; how many): called before the scheduler counts
        silences, so that an evaluator is never taken for gone while its heartbeats wait in this process (a turn of
        the loop takes callbacks for a bounded time, and a burst, such as 50 hosts joining, outlasts it)."""
        sub, taken = self.sub_status, 0
        while taken < most:
            with sub.handle:
                sample = sub.handle.take_message(sub.msg_type, sub.raw)
            if sample is None:
                return taken
            self.on_status(*sample)  # (message, message info), as rclpy's executor passes them
            taken += 1
        return taken

    def on_status(self, msg, info: dict | None) -> None:
        """A heartbeat, with rclpy's message info (two parameters, so rclpy passes it): its ``received_timestamp``
        (this process's system clock, set by DDS as the sample arrived) tells the scheduler when the evaluator was
        heard, however long the sample then waited to be read."""
        if not auth.verify(msg, self.key):
            return self.health.reject("bad_mac", f"heartbeat claiming evaluator {msg.evaluator_id[:80]!r} "
                                                 f"(pid {msg.pid} on {msg.hostname[:80]!r})")
        try:
            topic = names.work_topic(msg.evaluator_id, msg.instance)
        except ValueError as exc:
            return self.health.reject("bad_heartbeat", str(exc))
        last = self.counters.get((msg.evaluator_id, msg.instance))
        if last is not None and msg.counter <= last:
            return self.health.reject("replayed", f"heartbeat {msg.counter} of {msg.evaluator_id[:80]!r} after "
                                                  f"{last}")
        self.counters[(msg.evaluator_id, msg.instance)] = msg.counter
        problem = self.scheduler.heartbeat(msg.evaluator_id, msg.hostname, msg.pid, int(msg.lease_id), msg.instance,
                                           int(msg.workers), received=self.received(info))
        if problem and problem[0] == STALE:  # no fault of anyone's (a start-up, a backlog): counted, not rejected
            if (n := self.health.tally("stale_heartbeats")) is not None:
                self.node.get_logger().info(f"{problem[1]} (#{n})")
            return None
        if problem:
            return self.health.reject(*problem)
        known = self.work.get(msg.evaluator_id)
        if known is None or known[0] != msg.instance:  # a new evaluator, or a restart: the new process's topic
            if known is not None:
                self.matched.discard(known[1])
                self.node.destroy_publisher(known[1])
            # without rclpy's default event handlers (qos.quiet): otherwise two waitables a host in every wait
            self.work[msg.evaluator_id] = (msg.instance, self.node.create_publisher(
                msg_types.GenotypeBatch, topic, qos.WORK, event_callbacks=qos.quiet()))
            self.made[msg.evaluator_id] = (msg.instance, time.monotonic())

    def received(self, info: dict | None) -> float | None:
        """When a sample arrived, on the scheduler's clock, from its message info: None (read as it is read) where
        DDS gave no time, or one more than :data:`IMPLAUSIBLE_WAIT_S` ago (a stamp on some other clock; said once
        in the log)."""
        stamp = (info or {}).get("received_timestamp") or 0
        if stamp <= 0:
            return None
        waited = max(0.0, (time.time_ns() - stamp) / 1e9)  # a clock stepped back reads as no wait
        if waited > IMPLAUSIBLE_WAIT_S:
            if not self.told_clock:
                self.told_clock = True
                self.node.get_logger().warning(
                    f"a heartbeat's arrival time reads {waited:.0f} s ago: not this process's system clock, so "
                    "heartbeats are counted from when they are read")
            return None
        return self.scheduler.clock() - waited

    def ready(self, evaluator_id: str) -> bool:
        """An evaluator gets leases once the work topic of its process has matched its subscription (a lease sent
        before would be lost: work topics are volatile); a match is kept until the topic is replaced."""
        known = self.work.get(evaluator_id)
        if known is None:
            return False
        if known[1] not in self.matched:
            if known[1].get_subscription_count() == 0:
                return False
            self.matched.add(known[1])
        return True

    def build(self, lease, engine, settings, run_id: str):
        """A lease's message, signed: training work with its genotypes, or held-out work (validation included) with
        the policy to judge."""
        with self.transport:
            if lease.held_out is not None:
                msg = messages.held_out_batch(msg_types, lease, run_id)
            else:
                seeds = training_seeds(settings, lease.generation) or ()
                msg = messages.genotype_batch(msg_types, lease, engine, settings, run_id, list(seeds))
            return auth.sign(msg, self.key)

    def publish(self, lease, msg) -> bool:
        """A built lease on the work topic of its evaluator's process, unless that evaluator is gone; whether it
        went out."""
        known = self.work.get(lease.evaluator_id)
        if known is None:
            return False
        with self.transport:
            known[1].publish(msg)
        return True

    def verified(self, msg) -> bool:
        """Whether a result's MAC is the run key's (checking it is transport time too)."""
        with self.transport:
            return auth.verify(msg, self.key)

    def upkeep(self, limit: float, work_waits: bool) -> None:
        """Each turn of the evolver's loop: the departed evaluators' work topics destroyed, and the warnings of
        :meth:`unmatched` and :meth:`watch` (``limit``: no_evaluator_warning_s)."""
        self.forget_departed()
        self.unmatched(limit)
        self.watch(limit, work_waits)

    def forget_departed(self) -> None:
        for evaluator_id in [e for e in self.work if e not in self.scheduler.evaluators]:
            publisher = self.work.pop(evaluator_id)[1]
            self.matched.discard(publisher)
            self.node.destroy_publisher(publisher)
            self.made.pop(evaluator_id, None)

    def unmatched(self, limit: float) -> None:
        """A warning, once per evaluator process, for one that beats but has not subscribed to its work topic
        ``limit`` seconds after it joined: it gets no work (an evaluator of another version reads another work
        topic)."""
        now = time.monotonic()
        for evaluator_id, (_, since) in list(self.made.items()):
            if now - since < limit:
                continue
            del self.made[evaluator_id]
            publisher = self.work[evaluator_id][1]
            if publisher.get_subscription_count() == 0:
                self.node.get_logger().warning(
                    f"evaluator {evaluator_id} beats but has not subscribed to its work topic "
                    f"{publisher.topic_name} after {limit:.0f} s, so it gets no work: an evaluator of another "
                    f"amfea_ros version reads another work topic (leases of task groups go on "
                    f".../{names.WORK_TOPIC})")

    def liveness_line(self) -> str:
        """The heartbeats' and the loop's intervals, for the log (:data:`amfea_ros.nodes.common.LIVENESS_LINE`)."""
        beats, turns = self.scheduler.heartbeat_gaps.summary(), self.scheduler.turn_gaps.summary()
        lag = np.asarray(self.scheduler.read_lag or [0.0])
        return LIVENESS_LINE.format(heartbeats=beats["events"], evaluators=len({e for e, _ in self.counters}),
                                    gap_p50=beats["p50"], gap_p99=beats["p99"], gap_max=beats["max"],
                                    turn_p99=turns["p99"], turn_max=turns["max"],
                                    lag_p99=float(np.percentile(lag, 99)), lag_max=self.scheduler.read_lag_max)

    def watch(self, limit: float, work_waits: bool) -> None:
        """A warning, in the log every ``limit`` seconds and as a standing WARN on /diagnostics, while work waits
        and no evaluator is there to do it."""
        now = time.monotonic()
        if self.scheduler.evaluators or not work_waits:
            self.last_seen, self.health.warning = now, None
            return
        silent = now - self.last_seen
        if silent >= limit:
            self.health.warning = f"no evaluator for {silent:.0f} s: work is waiting"
            if now - self.last_warning >= limit:
                self.last_warning = now
                self.node.get_logger().warning(
                    f"no evaluator has been seen for {silent:.0f} s; work is waiting. Start one with "
                    f"ROS_DOMAIN_ID={names.domain_id()} python -m amfea_ros.nodes.evaluator")
