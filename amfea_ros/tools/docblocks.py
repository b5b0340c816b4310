"""Generated blocks in the docs: ``<!-- <kind>:<argument> -->`` ... ``<!-- /<kind> -->``, rewritten from committed
data by the command that owns the kind (``settings``: ``python -m amfea_ros.settings write``; ``tables``:
``python -m amfea_ros.experiments tables --write``; ``bench``: ``python -m benchmarks.report``), and checked by
the tests that the committed text equals what the command writes."""

from __future__ import annotations

import re
from collections.abc import Callable


def pattern(kind: str) -> re.Pattern:
    """The blocks of ``kind``: groups ``open`` (the opening marker and its newline), ``argument``, ``body`` and
    ``close``."""
    return re.compile(rf"(?P<open><!-- {kind}:(?P<argument>[\w,:]+) -->\n)(?P<body>.*?)(?P<close><!-- /{kind} -->)",
                      re.S)


def arguments(text: str, kind: str) -> list[str]:
    """The arguments of every block of ``kind`` in ``text``, in order."""
    return [m.group("argument") for m in pattern(kind).finditer(text)]


def rewrite(text: str, kind: str, render: Callable[[str], str]) -> str:
    """``text`` with the body of every block of ``kind`` replaced by ``render(argument)`` (the whole text between
    the markers: a body that should end with a newline returns one)."""
    return pattern(kind).sub(lambda m: f"{m.group('open')}{render(m.group('argument'))}{m.group('close')}", text)


def outside(text: str, kind: str) -> str:
    """``text`` without its blocks of ``kind``: what no command generates."""
    return pattern(kind).sub("", text)
