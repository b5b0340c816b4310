"""The namespace claim on the graph (amfea_ros.orchestration.ownership): the evolver publishes and defends it;
evaluators follow it."""

from __future__ import annotations

import os
import secrets
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import rclpy
from std_msgs.msg import String

from ..learn.guide import check_learner
from ..orchestration import auth
from ..orchestration.locks import Locked, namespace_lock
from ..orchestration.ownership import BadMac, Claim, Claims
from ..orchestration.rundir import RunDirectory, new_run_id, peek_identity, recorded_settings
from ..orchestration.rundir import claim as claim_folder
from ..settings import NODE_SETTINGS
from ..transport import names, qos


def given_parameters(node, role: str) -> frozenset[str]:
    """The settings given to the node (``-p``, a parameter file, a launch file), as opposed to left at their
    defaults: what a resumed run compares with its recording."""
    overrides = getattr(node, "_parameter_overrides", {})  # rclpy keeps no public list of them
    return frozenset(name for name in overrides if name in NODE_SETTINGS[role])


WAY_OUT = ("give this run its own namespace (bringup.py --namespace /run2, or --ros-args -r __ns:=/run2 for every "
           "node) or its own domain (--domain-id N)")
"""What a refused second evolver is told to do, whichever mechanism refused it."""


def refusal(node, rival: Claim) -> str:
    return (f"another evolver holds namespace {node.get_namespace()} on ROS_DOMAIN_ID="
            f"{names.domain_id()}: {rival.describe()}; {WAY_OUT}")


class ClaimListener:
    """Every claim heard on the namespace (a node's subscription to ``amfea/claim``) that verifies with the run key.
    A claim that does not verify is counted (``rejected.bad_mac``) and, the first time, logged: with a claim of
    another run around, this node's key may be the wrong file."""

    def __init__(self, node, lease_s: float, key: bytes, health=None, on_claim=None) -> None:
        self.node = node
        self.key = key
        self.health = health
        self.on_verified = on_claim
        self.claims = Claims(lease_s)
        self.unverified = Claims(lease_s)
        """Claims of other keys: they never bind an evaluator, but still own a namespace (a foreign claim can make a
        new run refuse to start, never join it)."""
        self.foreign: list[Claim] = []
        self.sub = node.create_subscription(String, names.CLAIM, self.on_claim, qos.claim(lease_s))

    def on_claim(self, msg) -> None:
        try:
            claim = Claim.from_json(msg.data, self.key)
            self.claims.hear(claim)
            if self.on_verified is not None:
                self.on_verified(claim)
        except BadMac as exc:
            self.unverified.hear(exc.claim)
            if not any(c.token == exc.claim.token for c in self.foreign):
                self.foreign.append(exc.claim)
                self.node.get_logger().warning(
                    f"the claim of {exc.claim.describe()} on namespace {self.node.get_namespace()} does not verify "
                    f"with this node's run key: if that is the run to join, this node has the wrong key file")
            if self.health is not None:
                self.health.reject("bad_mac", f"claim of run {exc.claim.run_id[:80]}")
        except ValueError:
            if self.health is not None:
                self.health.reject("bad_claim", msg.data[:120])

    def settle(self, watch_s: float, refused: Callable[[], str | None], own_token: str = "") -> None:
        """Spin until the namespace's claims are known: at least ``watch_s``, and up to a lease longer while the
        graph lists more evolvers in the namespace than claims were heard (another host's claim may be on its way;
        ``own_token``: this node's own claim, not counted). ValueError with ``refused()``'s text as soon as it
        names one (a claim this node may not live beside)."""
        node, started = self.node, time.monotonic()
        while True:
            rclpy.spin_once(node, timeout_sec=0.05)
            why = refused()
            if why is not None:
                raise ValueError(why)
            waited = time.monotonic() - started
            if waited < watch_s:
                continue
            evolver = node.get_name() if own_token else "evolver"  # (an evolver counts its own name's nodes)
            listed = sum(1 for n, ns in node.get_node_names_and_namespaces()
                         if n == evolver and ns == node.get_namespace()) - (1 if own_token else 0)
            heard = sum(1 for c in self.claims.alive() + self.unverified.alive() if c.token != own_token)
            if listed > heard and waited < watch_s + self.claims.lease_s:
                continue
            return


class NamespaceClaim(ClaimListener):
    """The evolver's claim: published at start, republished every second, and defended: :meth:`settle` waits until
    every evolver the graph lists in the namespace has been heard (or its lease ran out) and refuses when one owns
    the namespace; :meth:`rival` tells a running evolver that an earlier claim turned up."""

    def __init__(self, node, own: Claim, lease_s: float, key: bytes) -> None:
        super().__init__(node, lease_s, key)
        self.own = own
        self.text = own.to_json(key)
        self.pub = node.create_publisher(String, names.CLAIM, qos.claim(lease_s))
        self.claims.hear(own)
        self.publish()
        node.create_timer(1.0, self.publish)

    def publish(self) -> None:
        self.pub.publish(String(data=self.text))

    def rival(self) -> Claim | None:
        rivals = self.claims.rivals(self.own) + self.unverified.rivals(self.own)
        return rivals[0] if rivals else None

    def settle(self, watch_s: float) -> None:
        """Spin until this evolver may own the namespace; ValueError (the refusal, naming the owner) if another
        does. An evolver listed on the graph whose claim has not arrived is waited for, at most a lease."""
        super().settle(watch_s, lambda: None if (rival := self.rival()) is None else refusal(self.node, rival),
                       own_token=self.own.token)


class RunBinding(ClaimListener):
    """An evaluator's run: the run whose claim owns the namespace (of the live claims, the one that beats the others:
    a later evolver in the namespace is refused, so a claim heard first is not kept for being first). With no live
    claim it keeps the run it followed (the claims of a run between two starts lapse for a moment)."""

    def __init__(self, node, lease_s: float, key: bytes, health) -> None:
        super().__init__(node, lease_s, key, health)
        self.run: str | None = None

    def current(self, lease_run: str) -> str:
        """The run whose leases to take, given a lease of ``lease_run`` (taken as the run when no claim was ever
        heard)."""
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


@dataclass
class ClaimedRun:
    """What an evolver holds before it writes anything of its run: the host's lock of its (domain, namespace), the
    namespace claim across hosts, the run key and the claimed run folder (its settings as the folder decided)."""

    namespace_lock: object
    claim: NamespaceClaim
    key: bytes
    settings: object
    rundir: RunDirectory


def claim_run(node, settings, given: frozenset[str]) -> ClaimedRun:
    """The host's lock of this (domain, namespace), the claim across hosts, then the run folder: each refusal a
    ValueError (exit 2) before anything of the run is written; a new run's key is written into its folder."""
    check_learner(settings, over_ros=True)
    try:
        lock = namespace_lock(names.domain_id(), node.get_namespace()).acquire(role="evolver")
    except Locked as exc:
        raise ValueError(f"{exc}: another evolver runs in this namespace; {WAY_OUT}") from None
    run, t = settings.run, settings.transport
    out = Path(run.output_dir) if run.output_dir else None
    previous = peek_identity(out) if run.resume and out is not None else None
    run_id = previous["run_id"] if previous else new_run_id(settings)
    start = previous["starts"] + 1 if previous else 1
    tasks = (recorded_settings(out) if previous else settings).run.task_list
    key = auth.run_key(settings.evaluator.key_file, out if previous else None)
    own = Claim(run_id=run_id, start=start, claimed_at=time.time(), host=socket.gethostname(), pid=os.getpid(),
                token=secrets.token_hex(8), tasks=tuple(tasks))
    claim = NamespaceClaim(node, own, t.claim_lease_s, key)
    claim.settle(t.peer_check_s)
    settings, folder_lock = claim_folder(settings, given)
    rundir = RunDirectory(settings, folder_lock)
    if auth.key_path(settings.evaluator.key_file) is None:  # the run's own key, in its folder (0600)
        auth.create_key(rundir.path / auth.KEY_NAME, key)
    return ClaimedRun(lock, claim, key, settings, rundir)
