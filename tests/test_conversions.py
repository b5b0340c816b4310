"""Property-based tests of the message <-> array conversions and of the input validators (hypothesis)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from amfea_ros.transport.convert import TYPECODES, from_field, to_field
from amfea_ros.transport.names import new_instance, slug, task_slug, work_topic

DTYPES = list(TYPECODES)


@given(st.sampled_from(DTYPES).flatmap(lambda dt: hnp.arrays(dt, hnp.array_shapes(max_dims=1, max_side=300))))
def test_to_field_from_field_round_trip_is_exact(values):
    dtype = values.dtype.type
    field = to_field(values, dtype)
    back = from_field(field, dtype)
    assert len(field) == values.size and back.dtype == values.dtype
    assert back.tobytes() == values.tobytes()  # bit for bit: NaN payloads, -0.0, Inf and subnormals included


@given(hnp.arrays(np.float64, hnp.array_shapes(min_dims=2, max_dims=3, max_side=12)))
def test_to_field_flattens_row_major(values):
    with np.errstate(over="ignore"):  # float64 beyond float32's range becomes Inf, in both
        expected = values.astype(np.float32).ravel()
        np.testing.assert_array_equal(from_field(to_field(values, np.float32), np.float32), expected)


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=50))
def test_from_field_accepts_plain_lists(values):
    np.testing.assert_array_equal(from_field(values, np.float64), np.asarray(values, dtype=np.float64))


@given(st.integers(0, 49), st.integers(0, 999), st.booleans())
def test_task_slug_is_a_legal_ros_name_segment(task_index, index, duplicated):
    import re

    from amfea_ros.core import MT50

    slug = task_slug(MT50[task_index], index, duplicated)
    assert re.fullmatch(r"[a-z][a-z0-9_]*", slug) and slug.endswith(f"_{index}") == duplicated or (
        not duplicated and slug == MT50[task_index].replace("-", "_"))


@given(st.text(max_size=40))
def test_any_evaluator_id_gets_a_legal_work_topic(evaluator_id):
    import re

    try:
        token = slug(evaluator_id)
    except ValueError:  # nothing usable in it (the evaluator refuses such an id at start)
        assert not re.search(r"[A-Za-z0-9]", evaluator_id)
        return
    assert re.fullmatch(r"[A-Za-z][A-Za-z0-9]*(_[A-Za-z0-9]+)*", token)  # ROS 2: no "__", no leading digit
    instance = new_instance()
    assert work_topic(evaluator_id, instance) == f"amfea/evaluators/{token}/{instance}/leases"
    with pytest.raises(ValueError, match="instance token"):
        work_topic(evaluator_id, "../x")


# -- validators: any message gives an answer, never an exception -----------------------------------------------------
# They read messages by field only; the messages here are plain objects with the fields of amfea_msgs' GenotypeBatch
# and FitnessBatch (field values as rclpy gives them: array.array for numeric sequences), so no rclpy is needed.


group_fields = st.fixed_dictionaries({
    "task": st.one_of(st.sampled_from(["reach-v3", "push-v3"] * 3), st.text(max_size=20)),
    "architecture": st.one_of(st.sampled_from([[39, 4], [39, 8, 4]]), st.lists(st.integers(0, 2**32 - 1), max_size=6)),
    "size": st.sampled_from([1, 1, 2, 3, 0]),
})
lease_fields = st.fixed_dictionaries({
    "groups": st.lists(group_fields, max_size=3),
    "extra_ids": st.sampled_from([0, 0, 0, -1, 1]),  # individual ids beyond (or short of) the groups' sizes
    "extra_layers": st.sampled_from([0, 0, 0, -1, 1]),  # widths beyond (or short of) the groups' layer counts
    "parameters": st.one_of(st.just("exact"), hnp.arrays(np.float32, st.integers(0, 3000))),
    "activation": st.sampled_from(["tanh", "relu", "", "sigmoid"]),
    "episodes": st.integers(0, 2**32 - 1), "steps": st.integers(0, 2**32 - 1),
    "goals": st.sampled_from(["fixed", "random", "per_episode", "other"]),
    "episode_seeds": st.lists(st.integers(0, 2**64 - 1), max_size=3),
    "early_success_bonus": st.floats(),
    "early_success_bonus_form": st.sampled_from(["per_step", "authors", "", "median"]),
    "fitness": st.sampled_from(["return", "progress", "", "sum"]),
    "held_out_protocol": st.sampled_from(["", "", "", "MT10", "custom", "bogus"]),
    "seed": st.integers(-2, 5),
})


def lease_message(fields):
    """A GenotypeBatch's fields as rclpy gives them, from :data:`lease_fields`."""
    from amfea_ros.core.tasks import mlp_shape_problem
    from amfea_ros.policy.mlp import param_count

    groups = fields["groups"]
    msg = SimpleNamespace(**{k: v for k, v in fields.items() if k not in ("groups", "extra_ids", "extra_layers")})
    msg.task_indices = to_field(list(range(len(groups))), np.uint32)
    msg.tasks = [g["task"] for g in groups]
    msg.group_sizes = to_field([g["size"] for g in groups], np.uint32)
    msg.layers = to_field([len(g["architecture"]) for g in groups], np.uint32)
    widths = [w for g in groups for w in g["architecture"]]
    msg.architectures = to_field(widths + [39] * fields["extra_layers"] if fields["extra_layers"] >= 0
                                 else widths[:-1], np.uint32)
    n = sum(g["size"] for g in groups) + fields["extra_ids"]
    msg.individual_ids = to_field(list(range(max(0, n))), np.uint64)
    if isinstance(fields["parameters"], str):  # as many as the groups need, where that can be said
        need = sum(g["size"] * param_count(g["architecture"]) for g in groups
                   if mlp_shape_problem(g["architecture"]) is None)
        fields = {**fields, "parameters": np.zeros(need, np.float32)}
    msg.parameters = to_field(fields["parameters"], np.float32)
    msg.episode_seeds = to_field(fields["episode_seeds"], np.uint64)
    return msg


@settings(max_examples=400, deadline=None)
@given(fields=lease_fields)
def test_evaluator_validation_never_raises_and_accepts_only_evaluable_leases(fields):
    from amfea_ros.orchestration.leases import validate_lease
    from amfea_ros.policy.mlp import param_count

    msg = lease_message(fields)
    problem = validate_lease(msg, 10_000)
    if problem is None:  # then it really can be evaluated
        groups = fields["groups"]
        assert groups and fields["extra_ids"] == 0 and fields["extra_layers"] == 0
        for group in groups:
            arch = list(group["architecture"])
            assert group["task"] in ("reach-v3", "push-v3") and arch[0] == 39 and arch[-1] == 4 and group["size"]
        assert len(msg.parameters) == sum(g["size"] * param_count(g["architecture"]) for g in groups)
        assert np.all(np.isfinite(msg.parameters)) and 1 <= fields["episodes"]
        if fields["held_out_protocol"]:  # a held-out evaluation: Metaworld's protocol sets steps and goals
            assert fields["held_out_protocol"] in ("MT10", "custom") and fields["seed"] >= 1
            assert len(msg.individual_ids) == 1
        else:
            assert math.isfinite(fields["early_success_bonus"]) and fields["early_success_bonus"] >= 0
            assert fields["early_success_bonus_form"] in ("per_step", "authors")
            assert fields["fitness"] == "return" or (fields["fitness"] == "progress"
                                                     and fields["early_success_bonus"] == 0)
            assert 1 <= fields["steps"] and fields["goals"] in ("fixed", "random", "per_episode")
            assert fields["goals"] == "fixed" or len(fields["episode_seeds"]) == fields["episodes"]
    else:
        reason, text = problem
        assert reason and text


@settings(max_examples=300, deadline=None)
@given(ids=st.lists(st.sampled_from([10, 11, 12, 13]), max_size=5), fit=st.lists(st.floats(), max_size=5),
       suc=st.lists(st.floats(width=32), max_size=5), told=st.sets(st.sampled_from([10, 11])), gen=st.integers(0, 3),
       lease_id=st.integers(0, 3), evaluator=st.sampled_from(["e0", "e1", "x", ""]),
       run=st.sampled_from(["run", "other"]))
def test_evolver_reply_check_never_raises_and_passes_only_clean_replies(ids, fit, suc, told, gen, lease_id, evaluator,
                                                                      run):
    """A clean reply answers some of its lease's individuals (any of them, each once, none answered before)."""
    from amfea_ros.orchestration.leases import Lease, check_reply

    leases = {1: Lease(1, "e0", [10, 11], 0.0, 2, told=set(told))}
    n = len(ids)
    msg = SimpleNamespace()
    msg.run_id, msg.generation, msg.lease_id, msg.evaluator_id = run, gen, lease_id, evaluator
    msg.individual_ids = to_field(ids, np.uint64)
    msg.fitness = to_field(fit, np.float64)
    msg.success = to_field(suc, np.float32)
    msg.steps = to_field([5] * n, np.uint32)
    msg.errors = [""] * n
    problem = check_reply(msg, "run", leases, {"e0", "e1"}, finished=[3])
    clean = (run == "run" and lease_id == 1 and evaluator == "e0" and gen == 2 and n >= 1 and len(set(ids)) == n
             and set(ids) <= {10, 11} - told and len(fit) == n and len(suc) == n
             and all(math.isfinite(f) for f in fit) and all(0 <= s <= 1 for s in suc))
    assert (problem is None) == clean, problem
