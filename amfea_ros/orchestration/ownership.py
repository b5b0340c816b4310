"""One owner per ROS namespace: the evolver's claim, the tie-break between two claims, and the run id on the wire.

On one host a lock per (domain, namespace) decides at once (:func:`.locks.namespace_lock`). Across hosts the
evolver publishes a :class:`Claim` on ``amfea/claim`` (latched, DDS liveliness with a lease, and republished
every second); two evolvers that both hear each other's claims agree on the owner by :meth:`Claim.beats`, whatever
order the claims arrived in, and the other one stops. Evaluators follow the claim of their run.

A run keeps its run id for its whole life; each start of it (a resume) gets a new start number. Messages carry both
as ``<run_id>#<start>``, so that a reply to a lease of an earlier start can never be taken for a lease of this one.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class Claim:
    """An evolver's claim on its namespace."""

    run_id: str
    start: int
    claimed_at: float
    """Wall-clock time of the claim (seconds since the epoch); the earlier claim owns the namespace."""
    host: str
    pid: int
    token: str
    """Random, per evolver process: tells two claims apart, and breaks a tie of equal times."""
    tasks: tuple[str, ...] = ()
    """The run's task list (the order of every task index), signed with the claim."""

    def beats(self, other: Claim) -> bool:
        """Whether this claim owns the namespace against ``other``: the earlier claim, then the smaller token (both
        evolvers compute the same answer)."""
        return (self.claimed_at, self.token) < (other.claimed_at, other.token)

    def to_json(self, key: bytes) -> str:
        """The claim as JSON, signed with the run key (amfea_ros.orchestration.auth.sign_json)."""
        from .auth import sign_json

        return sign_json({**asdict(self), "tasks": list(self.tasks)}, key)

    @classmethod
    def from_json(cls, text: str, key: bytes) -> Claim:
        """A claim from its JSON; ValueError for anything else, :class:`BadMac` for a claim that does not verify
        with ``key`` (another key: another run, or a wrong key file)."""
        from .auth import verify_json

        try:
            data = json.loads(text)
            claim = cls(run_id=str(data["run_id"]), start=int(data["start"]), claimed_at=float(data["claimed_at"]),
                        host=str(data["host"]), pid=int(data["pid"]), token=str(data["token"]),
                        tasks=tuple(str(t) for t in data.get("tasks", ())))
        except (ValueError, TypeError, KeyError, AttributeError) as exc:
            raise ValueError(f"not a claim: {text[:120]!r}") from exc
        if not verify_json(data, key):
            raise BadMac(claim)
        return claim

    @property
    def wire_run_id(self) -> str:
        return wire_run_id(self.run_id, self.start)

    def describe(self) -> str:
        when = time.strftime("%H:%M:%S", time.localtime(self.claimed_at))
        return f"run {self.run_id} (start {self.start}) of pid {self.pid} on {self.host}, claimed at {when}"


class BadMac(ValueError):
    """A claim whose MAC does not verify with this node's key; ``claim`` is what it says (unverified)."""

    def __init__(self, claim: Claim) -> None:
        super().__init__(f"a claim that does not verify with this key: {claim.describe()}")
        self.claim = claim


def wire_run_id(run_id: str, start: int) -> str:
    return f"{run_id}#{start}"


def run_of(wire: str) -> str:
    """The run id of a message's ``run_id`` field (``<run_id>#<start>``)."""
    return wire.rsplit("#", 1)[0]


class Claims:
    """The claims heard on the namespace, each alive while it was heard within ``lease_s``."""

    def __init__(self, lease_s: float, clock=time.monotonic) -> None:
        self.lease_s = lease_s
        self.clock = clock
        self.heard: dict[str, tuple[Claim, float]] = {}

    def hear(self, claim: Claim) -> None:
        self.heard[claim.token] = (claim, self.clock())

    def alive(self) -> list[Claim]:
        now = self.clock()
        return [c for c, t in self.heard.values() if now - t <= self.lease_s]

    def rivals(self, own: Claim) -> list[Claim]:
        """Live claims of other evolvers that own the namespace against ``own``."""
        return [c for c in self.alive() if c.token != own.token and c.beats(own)]

    def owner(self) -> Claim | None:
        """The live claim that beats every other live one."""
        alive = self.alive()
        for c in alive:
            if all(c is d or c.beats(d) for d in alive):
                return c
        return None
