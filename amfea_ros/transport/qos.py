"""QoS profiles of the suite, chosen per topic (see docs/ros_api.md)."""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

# Work and results must all arrive: reliable, keep everything until acknowledged.
WORK = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.VOLATILE)
# Latched state: a late subscriber gets the last sample (RMP, task list, stats, each task's best policy).
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Subscriber side of the per-task best-policy writers: deep enough to take every writer's latched sample.
LATCHED_MANY = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Heartbeats: reliable, shallow; only the latest matters.
STATUS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
# The evolver's reader of every host's heartbeats (one topic, a writer a host): deep enough to keep each host's
# heartbeats over a long turn of its loop (100 hosts at 2 a second for 5 s). At STATUS's depth of 10, 50 hosts'
# heartbeats over a turn of a few tenths of a second pushed one another out, and a host heard from every 0.5 s was
# read seconds apart.
HEARTBEATS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
# Control streams (observation -> action): reliable, shallow, lowest latency.
STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)


def quiet() -> PublisherEventCallbacks:
    """A publisher's event callbacks without rclpy's default handlers (a warning where a reader's QoS or type does
    not match), for the suite's own traffic whose reader keeps its own default handlers and so still warns: the two
    handlers are waitables in every wait of the node's loop, which rclpy builds again in Python each time. The
    evolver's work topics, one a host, use it; on the evaluator's two publishers it made no measurable difference to
    the evaluator's CPU in an MT10 run (benchmarks.cpu_window), so they keep the defaults."""
    return PublisherEventCallbacks(use_default_callbacks=False)


def claim(lease_s: float) -> QoSProfile:
    """The namespace claim: latched (a starting evolver or evaluator hears it at once), with DDS liveliness
    (automatic, ``lease_s``), so a claim dies with its evolver's participant."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL, liveliness=LivelinessPolicy.AUTOMATIC,
                      liveliness_lease_duration=Duration(seconds=lease_s))


# Peers' QoS that a suite subscription also takes: a best-effort (sensor-data) publisher of a stream, a volatile
# (default) publisher of a latched topic.
BEST_EFFORT_STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
                                durability=DurabilityPolicy.VOLATILE)
RELIABLE_VOLATILE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.VOLATILE)


def subscribe_any(node, msg_type, topic: str, callback, profiles: tuple[QoSProfile, ...]) -> list:
    """One logical subscription that matches publishers of any of ``profiles`` (a reader of each), each sample
    delivered once: a publisher matching several readers sends a sample to each, and the copies carry the same
    source timestamp and publication sequence number, by which the later copies are dropped."""
    seen: dict[tuple, None] = {}

    def deliver(msg, info) -> None:
        key = (info.get("source_timestamp"), info.get("publication_sequence_number"))
        if key in seen:
            return
        seen[key] = None
        if len(seen) > 256:
            del seen[next(iter(seen))]
        callback(msg)

    # A publisher matches only some of the readers by design: no "incompatible QoS" warning for the others.
    quiet = SubscriptionEventCallbacks(incompatible_qos=lambda event: None)
    return [node.create_subscription(msg_type, topic, deliver, profile, event_callbacks=quiet)
            for profile in profiles]
