"""Hyper-parameters of A-MFEA-RL (Table II) and of the RQ4 baselines, in one dataclass; and :func:`setting`, the way
every setting of the project is declared (a dataclass field carrying its help text, type constraints and whether a
run depends on it), from which :mod:`amfea_ros.settings` derives CLI flags, ROS parameters and the YAML file."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

from .operators import SBX_VARIANTS
from .rmp import RMP_UPDATES


def setting(default: Any, help: str, *, choices: tuple | None = None, low: float | None = None,
            high: float | None = None, read_only: bool = True, results: bool = True) -> Any:
    """A dataclass field with its description. ``choices``: the allowed values; ``low``/``high``: inclusive range;
    ``read_only``: the value defines a run (a ROS parameter that cannot change once the node runs); ``results``:
    the value can change what a run computes (a resumed run must keep it; false for where output goes, cadences of
    checkpoints and intermediate reports, and how work is executed)."""
    return field(default=default, metadata={"help": help, "choices": choices, "low": low, "high": high,
                                            "read_only": read_only, "results": results})


def check_fields(obj) -> None:
    """Raise ValueError naming the field, its value and what was expected, for any value outside its declaration."""
    for f in fields(obj):
        m, value = f.metadata, getattr(obj, f.name)
        if not m:
            continue
        if m["choices"] is not None and value not in m["choices"]:
            raise ValueError(f"{f.name} must be one of {m['choices']}, got {value!r}")
        if m["low"] is not None and not value >= m["low"]:
            raise ValueError(f"{f.name} must be >= {m['low']}, got {value!r}")
        if m["high"] is not None and not value <= m["high"]:
            raise ValueError(f"{f.name} must be <= {m['high']}, got {value!r}")


SEARCHES = ("ga", "ars", "cma")
"""How offspring are made: ``ga``, the paper's SBX and polynomial mutation; ``ars``, an evolution strategy per task
inside the multifactorial frame (:mod:`.es`, beyond the paper)."""
ES_SHAPINGS = ("ars", "centred_rank")

VARIANTS = ("adaptive", "no_transfer", "full_transfer", "mfea", "improved")
"""The variants of :mod:`.variants` (docs/algorithm.md): A-MFEA-RL and the RQ4 baselines."""


@dataclass(frozen=True)
class AMFEAConfig:
    """Everything that decides the search: Table II's constants (the paper's values as defaults) and the budget (a
    short demo by default; ``--preset paper`` gives Table II's P_k and maxGen)."""

    pop_per_task: int = setting(10, "P_k, individuals per task (Table II: 60)", low=2)
    generations: int = setting(60, "maxGen, generations after the initial population (Table II: 1000; 600 in RQ1)",
                               low=0)
    variant: str = setting("adaptive", "adaptive (A-MFEA-RL) | no_transfer | full_transfer | mfea (classic MFEA, "
                           "scalar rmp) | improved (adaptive + success-first selection, clone removal, mutation of "
                           "every child)", choices=VARIANTS)
    rmp_init: float = setting(0.8, "start_rmp, every off-diagonal entry of the RMP tensor at generation 0 (Table II)",
                              low=0.0, high=1.0)
    rmp_min: float = setting(0.15, "lower clip of eq. (5) (Table II)", low=0.0, high=1.0)
    rmp_max: float = setting(0.95, "upper clip of eq. (5) (Table II)", low=0.0, high=1.0)
    alpha: float = setting(0.01, "decrease of an RMP entry per worse offspring, eq. (5) (Table II)", low=0.0)
    beta: float = setting(0.10, "increase of an RMP entry per better offspring, eq. (5) (Table II)", low=0.0)
    rmp_update: str = setting("reference", "how eq. (5) is applied: reference (the authors' code: the directional "
                              "entry rmp[helped, helping] per child, clipped after each, a tie counts as worse) | "
                              "symmetric (counts of a generation summed over both directions of a pair, one clip per "
                              "generation, ties ignored)", choices=RMP_UPDATES)
    mfea_rmp: float = setting(0.3, "the fixed random mating probability of the mfea variant", low=0.0, high=1.0)
    sbx_eta: float = setting(2.0, "SBX distribution index (the authors' code; Table II gives none)", low=0.0)
    sbx_variant: str = setting("authors", "authors (every gene of a crossed layer blended, one spread "
                               "per gene for both children, as in the authors' code) | independent (a spread per "
                               "child) | textbook (per-gene 0.5, swap)", choices=SBX_VARIANTS)
    mutation_eta: float = setting(5.0, "polynomial mutation distribution index (the authors' code; Table II gives "
                                  "none)", low=0.0)
    mutation_prob: float = setting(0.0, "per-gene mutation probability; 0: 1/D with D the genotype size",
                                   low=0.0, high=1.0)
    init_weight_scale: float = setting(0.0, "0: initial genes uniform over the whole box, as in the authors' code; "
                                       "otherwise initial parameters uniform in +-this (genes near the box centre)",
                                       low=0.0)
    improved_mutation_genes: float = setting(4.0, "improved variant only: expected genes mutated per child "
                                             "(per-gene probability this / D), crossed children too", low=0.0)
    clearing_radius: float = setting(0.0, "0: the paper's selection; otherwise clearing (Petrowski 1996), beyond the "
                                     "paper: a candidate within this root-mean-square gene distance (over its task's "
                                     "genes) of a better one its task keeps survives only where a place would "
                                     "stay empty", low=0.0)

    search: str = setting("ga", "ga: the paper's genetic search (SBX between parents, polynomial mutation) | ars: an "
                          "evolution strategy per task beyond the paper (antithetic samples around a mean per task, "
                          "transfer as the RMP-gated layer-wise exchange with other tasks' elites; pop_per_task is "
                          "then the archive each task deploys from: docs/algorithm.md) | cma: the same frame with "
                          "a separable CMA-ES of pycma per task (2 es_directions samples, step es_noise)",
                          choices=SEARCHES)
    es_directions: int = setting(8, "ars: antithetic pairs per task and generation (equal shares); cma: half "
                                 "the samples per task and generation", low=1)
    es_top: int = setting(0, "ars: the best directions of a task its mean moves along (ARS's b); 0: all",
                          low=0)
    es_step: float = setting(0.02, "ars: step size of the mean, in parameter units", low=0.0)
    es_noise: float = setting(0.03, "ars: standard deviation of the samples around the mean, in parameter units "
                              "(cma: the initial step size)",
                              low=1e-6)
    es_shaping: str = setting("ars", "ars: the top directions' return differences over their standard deviation "
                              "(Mania et al. 2018) | centred_rank: centred ranks of all samples (Salimans et al. "
                              "2017)", choices=ES_SHAPINGS)
    es_migrants: int = setting(2, "ars: transfer candidates per task and generation (an RMP-gated layer-wise "
                               "copy of another task's elite into the task's mean)", low=0)
    es_solved_success: float = setting(0.0, "ars: 0, equal shares; otherwise a task whose deployed policy "
                                       "succeeded on this share of the fresh goals of the last es_solved_window "
                                       "generations keeps es_solved_directions pairs, the rest going to the "
                                       "unsolved tasks", low=0.0, high=1.0)
    es_solved_directions: int = setting(2, "ars: pairs a solved task keeps", low=1)
    es_solved_window: int = setting(5, "ars: generations a task's success is judged over", low=1)

    def __post_init__(self) -> None:
        check_fields(self)
        asked = 1 + 2 * self.es_directions + self.es_migrants
        if self.search != "ga" and self.pop_per_task > asked:
            raise ValueError(f"pop_per_task {self.pop_per_task} is more than the {asked} evaluations a task's first "
                             f"generation asks under search {self.search} (1 + 2 es_directions + es_migrants): "
                             "pop_per_task is then each task's archive; choose at most that many")
        if self.search == "cma" and self.es_solved_success > 0:
            raise ValueError("es_solved_success needs search ars: a CMA-ES keeps the population it started with "
                             "(2 es_directions samples), so its tasks' shares cannot move")
        if self.rmp_min > self.rmp_max:
            raise ValueError(f"need rmp_min <= rmp_max, got {self.rmp_min} > {self.rmp_max}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> AMFEAConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown AMFEAConfig fields {sorted(unknown)}")
        return cls(**data)
