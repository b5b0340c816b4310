"""The numerical code paths the test suite pins, so that its bit-for-bit recordings (tests/fixtures/runlogs) hold on
any x86-64 machine with AVX2: numpy's AVX-512 loops (its float64 exp, log and power among them, whose last bits
differ from the C library's) and OpenBLAS's per-CPU kernels are what otherwise differ between an Intel machine with
AVX-512 and an AMD one without. Set in the environment before numpy is first imported (tests/conftest.py, the
fixture recorder), and inherited by every process a test starts."""

import os

ENVIRONMENT = {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR", "OPENBLAS_CORETYPE": "Haswell"}


def pin() -> None:
    for name, value in ENVIRONMENT.items():
        os.environ.setdefault(name, value)
