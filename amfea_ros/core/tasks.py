"""Task catalogue: the Metaworld suites, the E/M/H complexity of Table A.1 and the Table I architectures.

Pure data; importing this module imports neither Metaworld nor ROS.
"""

from __future__ import annotations

from collections.abc import Sequence

OBS_DIM = 39
"""Metaworld v3 observation size with the goal visible (MT benchmarks)."""
ACT_DIM = 4
"""Metaworld action size: end-effector xyz delta and gripper."""
MAX_WIDTH = 4096
"""Widest layer a received or loaded network may have (a forged one cannot exhaust memory)."""
MAX_DEPTH = 16
"""Most layer widths a received or loaded architecture may list."""


def mlp_shape_problem(arch) -> str | None:
    """What makes ``arch`` no Metaworld policy MLP (None: nothing): 2 to MAX_DEPTH widths, OBS_DIM in, ACT_DIM
    out, none wider than MAX_WIDTH. The one check behind the evaluators', the policy server's and policy files'."""
    widths = [int(a) for a in arch]
    if not (2 <= len(widths) <= MAX_DEPTH) or widths[0] != OBS_DIM or widths[-1] != ACT_DIM or max(widths) > MAX_WIDTH:
        return (f"architecture {widths[:10]} is not a {OBS_DIM}-in, {ACT_DIM}-out MLP of 2 to {MAX_DEPTH} widths "
                f"<= {MAX_WIDTH}")
    return None

# Table I: hidden layers per complexity level. The output layer (-> ACT_DIM) is appended.
HIDDEN_LAYERS: dict[str, tuple[int, ...]] = {
    "E": (256, 128, 128),
    "M": (256, 128, 128, 128),
    "H": (256, 128, 128, 128, 128),
}

# Table A.1: complexity of every MT50 environment (names as in Metaworld 3, suffix -v3).
COMPLEXITY: dict[str, str] = {
    "assembly-v3": "H", "basketball-v3": "H", "bin-picking-v3": "H", "box-close-v3": "H",
    "button-press-topdown-v3": "M", "button-press-topdown-wall-v3": "H", "button-press-v3": "M",
    "button-press-wall-v3": "H", "coffee-button-v3": "H", "coffee-pull-v3": "M", "coffee-push-v3": "M",
    "dial-turn-v3": "H", "disassemble-v3": "H", "door-close-v3": "H", "door-lock-v3": "H",
    "door-open-v3": "H", "door-unlock-v3": "M", "drawer-close-v3": "H", "drawer-open-v3": "H",
    "faucet-close-v3": "M", "faucet-open-v3": "M", "hammer-v3": "H", "hand-insert-v3": "M",
    "handle-press-side-v3": "H", "handle-press-v3": "H", "handle-pull-side-v3": "H", "handle-pull-v3": "H",
    "lever-pull-v3": "M", "peg-insert-side-v3": "H", "peg-unplug-side-v3": "H", "pick-out-of-hole-v3": "H",
    "pick-place-v3": "H", "pick-place-wall-v3": "H", "plate-slide-back-side-v3": "M",
    "plate-slide-back-v3": "M", "plate-slide-side-v3": "M", "plate-slide-v3": "M", "push-back-v3": "E",
    "push-v3": "E", "push-wall-v3": "M", "reach-v3": "E", "reach-wall-v3": "E", "shelf-place-v3": "H",
    "soccer-v3": "E", "stick-pull-v3": "H", "stick-push-v3": "H", "sweep-into-v3": "E", "sweep-v3": "E",
    "window-close-v3": "H", "window-open-v3": "H",
}

MT10: tuple[str, ...] = (
    "reach-v3", "push-v3", "pick-place-v3", "door-open-v3", "drawer-open-v3", "drawer-close-v3",
    "button-press-topdown-v3", "peg-insert-side-v3", "window-open-v3", "window-close-v3",
)
MT50: tuple[str, ...] = tuple(sorted(COMPLEXITY))

SUITES: dict[str, tuple[str, ...]] = {"MT10": MT10, "MT50": MT50}


def canonical_task_name(name: str) -> str:
    """Return the Metaworld v3 name of ``name`` (``reach`` and ``reach-v3`` both give ``reach-v3``)."""
    full = name if name.endswith("-v3") else f"{name}-v3"
    if full not in COMPLEXITY:
        raise ValueError(f"unknown Metaworld task {name!r}; expected one of the 50 MT50 names, e.g. 'reach-v3'")
    return full


def resolve_tasks(suite_or_tasks: str | Sequence[str]) -> list[str]:
    """Task list from a suite name (``MT10``, ``MT50``) or a comma list / sequence of names (duplicates allowed)."""
    if isinstance(suite_or_tasks, str):
        if suite_or_tasks.upper() in SUITES:
            return list(SUITES[suite_or_tasks.upper()])
        suite_or_tasks = [t for t in suite_or_tasks.split(",") if t.strip()]
    tasks = [canonical_task_name(t.strip()) for t in suite_or_tasks]
    if not tasks:
        raise ValueError("empty task list")
    return tasks


def architecture(task: str, hidden: tuple[int, ...] | None = None) -> tuple[int, ...]:
    """Layer sizes ``(OBS_DIM, h1, ..., ACT_DIM)`` of ``task``'s network: Table I's for its complexity, or the
    ``hidden`` widths given for every task."""
    widths = HIDDEN_LAYERS[COMPLEXITY[canonical_task_name(task)]] if hidden is None else hidden
    return (OBS_DIM, *widths, ACT_DIM)


def parse_hidden(text: str) -> tuple[int, ...] | None:
    """The ``hidden_layers`` setting: empty for Table I (None), ``none`` for no hidden layer (``()``: a linear
    policy), else comma-separated widths; ValueError otherwise."""
    if not text.strip():
        return None
    if text.strip() == "none":
        return ()
    try:
        widths = tuple(int(w) for w in text.split(","))
    except ValueError:
        raise ValueError(f"hidden_layers must be comma-separated widths such as '64,64', or none, got {text!r}") \
            from None
    if not 1 <= len(widths) <= MAX_DEPTH - 2 or not all(1 <= w <= MAX_WIDTH for w in widths):
        raise ValueError(f"hidden_layers needs 1 to {MAX_DEPTH - 2} widths of 1 to {MAX_WIDTH}, got {text!r}")
    return widths

