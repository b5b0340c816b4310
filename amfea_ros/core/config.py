"""Hyper-parameters of A-MFEA-RL (Table II) and of the RQ4 baselines, in one dataclass."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from .operators import SBX_VARIANTS

VARIANTS = ("adaptive", "no_transfer", "full_transfer", "mfea", "improved")
"""``adaptive``: A-MFEA-RL (eq. 4-5). ``no_transfer``: rmp 0 between different tasks. ``full_transfer``: rmp 1 between
different tasks on every layer both have. ``mfea``: classic MFEA, a fixed scalar rmp (``mfea_rmp``) deciding SBX over
the whole genotype, always followed by mutation. These three never update the tensor.
``improved`` (not in the paper; docs/algorithm.md): A-MFEA-RL's adaptive transfer plus three changes against the
failure modes of the faithful operators: selection ranks successful individuals before unsuccessful ones (then by
fitness), drops behavioural clones (equal fitness within a task: with fixed goals an episode is deterministic) before
selection unless places would stay empty, and mutates every child, crossed or not, with ``improved_mutation_genes``
genes on average."""
ADAPTIVE_VARIANTS = ("adaptive", "improved")
"""Variants that learn the RMP tensor with eq. (5)."""


@dataclass(frozen=True)
class AMFEAConfig:
    """Everything that decides the search, with the paper's values as defaults where it gives one."""

    pop_per_task: int = 60
    """P_k, individuals per task (Table II: 60)."""
    generations: int = 1000
    """maxGen (Table II: 600 for RQ1, 1000 otherwise)."""
    variant: str = "adaptive"
    """One of VARIANTS."""
    rmp_init: float = 0.8
    """start_rmp, every off-diagonal valid entry at generation 0 (Table II)."""
    rmp_min: float = 0.15
    """Lower clip of eq. (5) (Table II)."""
    rmp_max: float = 0.95
    """Upper clip of eq. (5) (Table II)."""
    alpha: float = 0.01
    """Decrease per worse offspring in eq. (5) (Table II)."""
    beta: float = 0.10
    """Increase per better offspring in eq. (5) (Table II)."""
    mfea_rmp: float = 0.3
    """The fixed random mating probability of the ``mfea`` baseline."""
    sbx_eta: float = 2.0
    """SBX distribution index."""
    sbx_variant: str = "authors"
    """``authors`` (every gene of a crossed layer blended) or ``textbook`` (per-gene 0.5, swap)."""
    mutation_eta: float = 5.0
    """Polynomial mutation distribution index."""
    mutation_prob: float | None = None
    """Per-gene mutation probability; ``None`` means 1/D with D the genotype size."""
    init_weight_scale: float | None = 0.1
    """Initial parameters uniform in +-this (genes near the box centre); ``None`` draws genes over the whole box."""
    improved_mutation_genes: float = 4.0
    """``improved`` only: expected genes mutated per child (per-gene probability this / D), crossed children too."""

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ValueError(f"unknown variant {self.variant!r}; expected one of {VARIANTS}")
        if self.sbx_variant not in SBX_VARIANTS:
            raise ValueError(f"unknown sbx_variant {self.sbx_variant!r}; expected one of {SBX_VARIANTS}")
        if self.pop_per_task < 2:
            raise ValueError(f"pop_per_task must be >= 2, got {self.pop_per_task}")
        if self.generations < 0:
            raise ValueError(f"generations must be >= 0, got {self.generations}")
        if not 0.0 <= self.rmp_min <= self.rmp_max <= 1.0:
            raise ValueError(f"need 0 <= rmp_min <= rmp_max <= 1, got {self.rmp_min}, {self.rmp_max}")
        for name in ("rmp_init", "mfea_rmp"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.mutation_prob is not None and not 0.0 <= self.mutation_prob <= 1.0:
            raise ValueError(f"mutation_prob must be in [0, 1] or None, got {self.mutation_prob}")
        if self.improved_mutation_genes < 0:
            raise ValueError(f"improved_mutation_genes must be >= 0, got {self.improved_mutation_genes}")
        if self.init_weight_scale is not None and self.init_weight_scale <= 0:
            raise ValueError(f"init_weight_scale must be > 0 or None, got {self.init_weight_scale}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> AMFEAConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown AMFEAConfig fields {sorted(unknown)}")
        return cls(**data)
