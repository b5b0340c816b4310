"""What a lease is on both sides, without ROS: the evolver's record of one, the checks of a lease an evaluator
receives and of a reply the evolver receives.

A lease carries a host's individuals of a generation, of any tasks, grouped by task (GenotypeBatch: a group is a
task, its architecture and a run of consecutive individuals; the parameters are one flat array); or one held-out
policy. Its individuals are answered in one reply or several (each FitnessBatch names those it answers), each
exactly once: a reply that names one already answered, or one the lease does not hold, changes nothing. Messages are
read by their fields only (any object with the fields of ``amfea_msgs``' GenotypeBatch / FitnessBatch will do).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..core.tasks import mlp_shape_problem
from ..envs.held_out import SUITES, HeldOutJob
from ..policy.mlp import param_count
from ..settings import BONUS_FORMS, FITNESSES, GOAL_MODES, RANDOMIZED_GOALS, SPECS
from ..transport.convert import from_field
from .policyfile import policy_problem

Problem = tuple[str, str]
"""``(reason, explanation)`` of a rejected input; the reason is a counter name on /diagnostics."""


@dataclass
class Lease:
    """The evolver's record of a lease: who holds it, which individuals, which of them are answered."""

    lease_id: int
    evaluator_id: str
    individual_ids: list[int]
    """In the lease's order: grouped by task (the groups of its GenotypeBatch)."""
    sent_at: float
    generation: int = 0
    held_out: HeldOutJob | None = None
    """A held-out evaluation of one task's best policy (``individual_ids`` is then ``[job.key]``)."""
    active_at: float = 0.0
    """The last time this lease's evaluator said it was working on one of our leases, or answered some of this one
    (or ``sent_at``): the lease timeout runs from here, so it follows the work however long an evaluation takes."""
    told: set[int] = field(default_factory=set)
    """The individuals answered so far (a lease is done when every one is)."""

    @property
    def outstanding(self) -> int:
        """Individuals not answered yet."""
        return len(self.individual_ids) - len(self.told)


class Group(NamedTuple):
    """One task's run of individuals in a lease: rows ``first`` to ``first + size`` of its ids, their parameters
    ``offset`` to ``offset + size * param_count(architecture)`` of its flat array."""

    task_index: int
    task: str
    architecture: tuple[int, ...]
    first: int
    size: int
    offset: int


def lease_groups(msg) -> list[Group] | Problem:
    """The groups of a GenotypeBatch, or why its group fields do not describe its individuals and parameters (a
    lease whose groups are consistent may still be refused by :func:`validate_lease`). Never raises."""
    counts = (len(msg.task_indices), len(msg.tasks), len(msg.group_sizes), len(msg.layers))
    sizes = [int(n) for n in from_field(msg.group_sizes, np.uint32)]
    layers = [int(n) for n in from_field(msg.layers, np.uint32)]
    if not counts[0] or len(set(counts)) != 1 or sum(sizes) != len(msg.individual_ids):
        return "wrong_length", (f"{counts[0]} task indices, {counts[1]} tasks, {counts[2]} group sizes, {counts[3]} "
                                f"layer counts for {sum(sizes)} of {len(msg.individual_ids)} individuals")
    if sum(layers) != len(msg.architectures):
        return "bad_architecture", f"layer counts {layers[:10]} for {len(msg.architectures)} architecture widths"
    architectures = from_field(msg.architectures, np.uint32)
    task_indices = from_field(msg.task_indices, np.uint32)
    groups, first, offset, start = [], 0, 0, 0
    for g, (size, depth) in enumerate(zip(sizes, layers)):
        arch = tuple(int(a) for a in architectures[start:start + depth])
        start += depth
        groups.append(Group(int(task_indices[g]), msg.tasks[g], arch, first, size, offset))
        first += size
        offset += size * param_count(arch) if mlp_shape_problem(arch) is None else 0
    return groups


def validate_lease(msg, max_parameters: int) -> Problem | None:
    """Why a GenotypeBatch cannot be evaluated, or None. Never raises."""
    episodes, steps = SPECS["episodes"], SPECS["steps"]
    if len(msg.parameters) > max_parameters:
        return "oversized", f"{len(msg.parameters)} parameters (limit {max_parameters})"
    groups = lease_groups(msg)
    if isinstance(groups, tuple):
        return groups
    params = from_field(msg.parameters, np.float32)
    for group in groups:
        end = group.offset + group.size * param_count(group.architecture) if mlp_shape_problem(
            group.architecture) is None else len(params)
        problem = policy_problem(group.task, group.architecture, params[group.offset:end], msg.activation, group.size)
        if problem is not None:  # an unknown activation is a setting of the lease
            return ("bad_settings" if problem[0] == "bad_activation" else problem[0]), problem[1]
    used = groups[-1].offset + groups[-1].size * param_count(groups[-1].architecture)
    if used != len(params):
        return "wrong_length", f"{len(params)} parameters, the groups' architectures need {used}"
    if msg.held_out_protocol:
        if len(msg.individual_ids) != 1:  # held-out work: one policy, its job's key as its id
            return "bad_settings", f"a held-out lease of {len(msg.individual_ids)} policies (one per lease)"
        if msg.held_out_protocol not in (*SUITES, "custom") or not 1 <= msg.episodes <= episodes.high \
                or msg.seed < 1:
            return "bad_settings", (f"held-out protocol {msg.held_out_protocol[:20]!r}, episodes {msg.episodes}, "
                                    f"seed {msg.seed}")
        return None
    if (not (episodes.low <= msg.episodes <= episodes.high and steps.low <= msg.steps <= steps.high)
            or msg.goals not in GOAL_MODES):
        return "bad_settings", f"episodes {msg.episodes}, steps {msg.steps}, goals {msg.goals[:20]!r}"
    if msg.goals in RANDOMIZED_GOALS and len(msg.episode_seeds) != msg.episodes:
        return "bad_settings", f"{len(msg.episode_seeds)} episode seeds for {msg.episodes} episodes"
    if not (math.isfinite(msg.early_success_bonus) and msg.early_success_bonus >= 0):
        return "bad_settings", f"early-success bonus {msg.early_success_bonus} (must be finite and >= 0)"
    if msg.early_success_bonus_form not in BONUS_FORMS:
        return "bad_settings", f"early-success bonus form {msg.early_success_bonus_form[:20]!r}"
    if msg.fitness not in FITNESSES or (msg.fitness == "progress" and msg.early_success_bonus > 0):
        return "bad_settings", f"fitness {msg.fitness[:20]!r} with early-success bonus {msg.early_success_bonus}"
    return None


def check_reply(msg, run_id: str, leases: dict[int, Lease], evaluators, finished) -> Problem | None:
    """Why a FitnessBatch cannot be taken, or None. A reply answers some of its lease's individuals (at least one,
    each at most once, none answered before). Never raises; a rejected reply changes nothing (its lease stays out
    until answered properly, timed out or its evaluator vanishes)."""
    if msg.run_id != run_id:
        return "foreign_run", f"result for run {msg.run_id[:80]!r} ignored"
    if msg.lease_id in finished:
        return "duplicate", f"second reply for lease {msg.lease_id} (from {msg.evaluator_id[:80]!r}) ignored"
    lease = leases.get(msg.lease_id)
    if lease is None:
        return "unknown_lease", f"result for unknown or withdrawn lease {msg.lease_id} ignored"
    if msg.evaluator_id != lease.evaluator_id:
        if msg.evaluator_id not in evaluators:
            return "unknown_evaluator", (f"lease {msg.lease_id}: reply from unknown evaluator "
                                         f"{msg.evaluator_id[:80]!r}")
        return "wrong_evaluator", f"lease {msg.lease_id} belongs to {lease.evaluator_id}, not {msg.evaluator_id}"
    if msg.generation != lease.generation:
        return "stale_generation", (f"lease {msg.lease_id}: reply for generation {msg.generation}, "
                                    f"leased in {lease.generation}")
    n = len(msg.individual_ids)
    lengths = (n, len(msg.fitness), len(msg.success), len(msg.steps), len(msg.errors))
    if not n or any(length != n for length in lengths):
        return "wrong_length", f"lease {msg.lease_id}: lengths {lengths} for {n} individuals"
    ids = set(from_field(msg.individual_ids, np.uint64).astype(np.int64).tolist())
    if len(ids) != n or not ids <= set(lease.individual_ids):
        return "wrong_ids", f"lease {msg.lease_id}: ids {sorted(ids)[:10]} are not the leased ones"
    if ids & lease.told:
        return "duplicate", f"lease {msg.lease_id}: ids {sorted(ids & lease.told)[:10]} were answered already"
    if not np.all(np.isfinite(from_field(msg.fitness, np.float64))):
        return "non_finite", f"lease {msg.lease_id}: NaN/Inf fitness"
    success = from_field(msg.success, np.float32)
    if not np.all((success >= 0) & (success <= 1)):
        return "bad_success", f"lease {msg.lease_id}: success outside [0, 1]: {success.tolist()[:10]}"
    return None
