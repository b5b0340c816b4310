"""Property-based tests of the message <-> array conversions and of the input validators (hypothesis)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from amfea_ros.transport.convert import TYPECODES, from_field, to_field
from amfea_ros.transport.names import genotypes, new_instance, slug, task_slug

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
    assert genotypes(evaluator_id, instance) == f"amfea/evaluators/{token}/{instance}/genotypes"
    with pytest.raises(ValueError, match="instance token"):
        genotypes(evaluator_id, "../x")


# -- validators: any message gives an answer, never an exception -----------------------------------------------------
# They read messages by field only; the messages here are plain objects with the fields of amfea_msgs' GenotypeBatch
# and FitnessBatch (field values as rclpy gives them: array.array for numeric sequences), so no rclpy is needed.


lease_fields = st.fixed_dictionaries({
    "task": st.one_of(st.sampled_from(["reach-v3", "push-v3"]), st.text(max_size=20)),
    "architecture": st.lists(st.integers(0, 2**32 - 1), max_size=6),
    "individual_ids": st.lists(st.integers(0, 2**64 - 1), max_size=4),
    "parameters": hnp.arrays(np.float32, st.integers(0, 3000)),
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


@settings(max_examples=300, deadline=None)
@given(fields=lease_fields)
def test_evaluator_validation_never_raises_and_accepts_only_evaluable_leases(fields):
    from amfea_ros.orchestration.scheduler import validate_lease
    from amfea_ros.policy.mlp import param_count

    msg = SimpleNamespace()
    for key, value in fields.items():
        if key in ("architecture",):
            value = to_field(value, np.uint32)
        elif key in ("individual_ids", "episode_seeds"):
            value = to_field(value, np.uint64)
        elif key == "parameters":
            value = to_field(value, np.float32)
        setattr(msg, key, value)
    problem = validate_lease(msg, 10_000)
    if problem is None:  # then it really can be evaluated
        arch = list(fields["architecture"])
        assert fields["task"] in ("reach-v3", "push-v3") and arch[0] == 39 and arch[-1] == 4
        assert len(fields["parameters"]) == len(fields["individual_ids"]) * param_count(arch)
        assert np.all(np.isfinite(fields["parameters"])) and 1 <= fields["episodes"]
        if fields["held_out_protocol"]:  # a held-out evaluation: Metaworld's protocol sets steps and goals
            assert fields["held_out_protocol"] in ("MT10", "custom") and fields["seed"] >= 1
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


@settings(max_examples=200, deadline=None)
@given(n=st.integers(0, 4), fit=st.lists(st.floats(), max_size=5), suc=st.lists(st.floats(width=32), max_size=5),
       gen=st.integers(0, 3), lease_id=st.integers(0, 3), evaluator=st.sampled_from(["e0", "e1", "x", ""]),
       run=st.sampled_from(["run", "other"]))
def test_evolver_reply_check_never_raises_and_passes_only_clean_replies(n, fit, suc, gen, lease_id, evaluator, run):
    from amfea_ros.orchestration.scheduler import Lease, check_reply

    leases = {1: Lease(1, "e0", [10, 11], 0.0, 2)}
    msg = SimpleNamespace()
    msg.run_id, msg.generation, msg.lease_id, msg.evaluator_id = run, gen, lease_id, evaluator
    msg.individual_ids = to_field([10, 11, 12, 13][:n], np.uint64)
    msg.fitness = to_field(fit, np.float64)
    msg.success = to_field(suc, np.float32)
    msg.steps = to_field([5] * n, np.uint32)
    msg.errors = [""] * n
    problem = check_reply(msg, "run", leases, {"e0", "e1"}, finished=[3])
    clean = (run == "run" and lease_id == 1 and evaluator == "e0" and gen == 2 and n == 2 and len(fit) == 2
             and len(suc) == 2 and all(math.isfinite(f) for f in fit) and all(0 <= s <= 1 for s in suc))
    assert (problem is None) == clean, problem
