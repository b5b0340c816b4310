"""The engine and the runner reproduce, bit for bit, run logs recorded before the code was reorganised
(tests/fixtures/record_runlogs.py): every variant, a small MT10 run, a small twins run with randomized goals, and the
engine alone on a synthetic problem. Re-recorded on deliberate changes of behaviour only: randomized goals (survivors
re-evaluated) and the corrected SBX operator; ``engine_adaptive_independent`` and ``engine_adaptive_textbook_box``
are still the recordings made before the reorganisation (the old operator survives under the name ``independent``).
The cases recorded with the tanh network, genes near the box centre and the symmetric RMP update pin those settings
and still reproduce under the authors' defaults; ``mt10_defaults_*`` and ``engine_*_defaults`` record the defaults.
Recorded on numpy's and OpenBLAS's AVX2 code paths (tests/numerics.py, pinned for the whole suite): the recordings
made on an AVX-512 machine's paths did not reproduce on an AVX2-only one, the code unchanged (the code of the
previous recording reproduces these, checked when they were made)."""

import importlib.util
import json
from pathlib import Path

import pytest

FIXTURES = Path(__file__).resolve().parent / "fixtures"


def _recorder():
    """tests/fixtures/record_runlogs.py, loaded from its file (a script, not a module on the path)."""
    spec = importlib.util.spec_from_file_location("record_runlogs", FIXTURES / "record_runlogs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


rec = _recorder()


def expected(name: str):
    return json.loads((FIXTURES / "runlogs" / f"{name}.json").read_text())


@pytest.mark.parametrize("name", sorted(rec.ENGINE_CASES))
def test_engine_reproduces_recorded_state(name):
    assert rec.engine_run(name) == expected(f"engine_{name}")


@pytest.mark.parametrize("variant", rec.VARIANTS)
@pytest.mark.parametrize("case", sorted(rec.CASES))
def test_runner_reproduces_recorded_log(tmp_path, case, variant):
    records = rec.record(case, variant, tmp_path / "run")
    recorded = expected(f"{case}_{variant}")
    assert len(records) == len(recorded) == 4
    for got, want in zip(records, recorded):
        assert got == want, f"generation {want['generation']} differs"
