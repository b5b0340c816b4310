"""The namespace claim on the graph (amfea_ros.ownership): the evolver publishes and defends it; evaluators
follow it."""

from __future__ import annotations

import os
import time

import rclpy
from std_msgs.msg import String

from ..ownership import Claim, Claims
from ..settings import NODE_SETTINGS
from ..transport import names, qos


def given_parameters(node, role: str) -> frozenset[str]:
    """The settings given to the node (``-p``, a parameter file, a launch file), as opposed to left at their
    defaults: what a resumed run compares with its recording."""
    overrides = getattr(node, "_parameter_overrides", {})  # rclpy keeps no public list of them
    return frozenset(name for name in overrides if name in NODE_SETTINGS[role])


def refusal(node, rival: Claim) -> str:
    return (f"another evolver holds namespace {node.get_namespace()} on ROS_DOMAIN_ID="
            f"{os.environ.get('ROS_DOMAIN_ID', '0')}: {rival.describe()}; give this run its own namespace "
            f"(bringup.py --namespace /run2, or --ros-args -r __ns:=/run2 for every node) or its own domain "
            f"(--domain-id N)")


class ClaimListener:
    """Every claim heard on the namespace (a node's subscription to ``amfea/claim``)."""

    def __init__(self, node, lease_s: float) -> None:
        self.node = node
        self.claims = Claims(lease_s)
        self.bad = 0
        self.sub = node.create_subscription(String, names.CLAIM, self.on_claim, qos.claim(lease_s))

    def on_claim(self, msg) -> None:
        try:
            self.claims.hear(Claim.from_json(msg.data))
        except ValueError:
            self.bad += 1


class NamespaceClaim(ClaimListener):
    """The evolver's claim: published at start, republished every second, and defended: :meth:`settle` waits until
    every evolver the graph lists in the namespace has been heard (or its lease ran out) and refuses when one owns
    the namespace; :meth:`rival` tells a running evolver that an earlier claim turned up."""

    def __init__(self, node, own: Claim, lease_s: float) -> None:
        super().__init__(node, lease_s)
        self.own = own
        self.pub = node.create_publisher(String, names.CLAIM, qos.claim(lease_s))
        self.claims.hear(own)
        self.publish()
        node.create_timer(1.0, self.publish)

    def publish(self) -> None:
        self.pub.publish(String(data=self.own.to_json()))

    def rival(self) -> Claim | None:
        rivals = self.claims.rivals(self.own)
        return rivals[0] if rivals else None

    def settle(self, watch_s: float) -> None:
        """Spin until this evolver may own the namespace; ValueError (the refusal, naming the owner) if another
        does. An evolver listed on the graph whose claim has not arrived is waited for, at most a lease."""
        started = time.monotonic()
        node = self.node
        while True:
            rclpy.spin_once(node, timeout_sec=0.05)
            rival = self.rival()
            if rival is not None:
                raise ValueError(refusal(node, rival))
            waited = time.monotonic() - started
            if waited < watch_s:
                continue
            listed = sum(1 for n, ns in node.get_node_names_and_namespaces()
                         if n == node.get_name() and ns == node.get_namespace()) - 1
            heard = sum(1 for c in self.claims.alive() if c.token != self.own.token)
            if listed > heard and waited < watch_s + self.claims.lease_s:
                continue
            return


class RunBinding(ClaimListener):
    """An evaluator's run: the run whose claim owns the namespace. It follows a new start of its run, and another
    run only once its own run's claim is gone (its evolver ended) and the other's owns the namespace."""

    def __init__(self, node, lease_s: float) -> None:
        super().__init__(node, lease_s)
        self.run: str | None = None

    def current(self, lease_run: str) -> str:
        """The run whose leases to take, given a lease of ``lease_run`` (taken as the run when no claim was ever
        heard)."""
        alive = self.claims.alive()
        if self.run is not None and any(c.run_id == self.run for c in alive):
            return self.run
        owner = self.claims.owner()
        if owner is not None:
            self.follow(owner.run_id)
        elif self.run is None and not self.claims.heard:
            self.follow(lease_run)
        return self.run or ""

    def follow(self, run: str) -> None:
        if run != self.run:
            self.node.get_logger().info(f"following run {run}")
            self.run = run
