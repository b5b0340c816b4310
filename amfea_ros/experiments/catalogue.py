"""The catalogue: budgets, and each experiment as a name, a question, its runs and how it is reported.

A run is a set of setting overrides (:mod:`amfea_ros.settings` names, validated when the catalogue is built) applied
after its preset and the budget. A run pins every setting its committed results depend on, whatever the defaults
(tests/test_experiments.py compares each committed summary's recorded settings with what its run would run now).

Adding an experiment is one entry of :data:`EXPERIMENTS` (docs/architecture.md shows one).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from ..core.config import VARIANTS
from ..settings import LINEAR_RELATIVE, PRESETS, RUN_SECTIONS, SPECS, TANH_NETWORK, Settings
from . import analyses, tables
from .levers import ARS, ARS_GENERATIONS, ARS_WIDE, LEVERS, PHASE, PROGRESS, RANDOM, TANH_IMPROVED


@dataclass(frozen=True)
class Budget:
    pop_per_task: int
    generations: int
    steps: int
    episodes: int
    random_episodes: int
    held_out_episodes: int = 50
    """Episodes per task of the final held-out evaluation (Metaworld's protocol)."""
    held_out_every: int = 10


BUDGETS = {
    "tiny": Budget(4, 3, 40, 1, 2, held_out_episodes=1, held_out_every=0),  # what the test suite runs
    "smoke": Budget(10, 30, 150, 1, 3),
    "demo": Budget(10, 60, 150, 1, 3, held_out_every=20),  # bringup's default run
    "laptop": Budget(30, 300, 200, 1, 3, held_out_every=25),
    "paper": Budget(60, 1000, 200, 300, 300, held_out_every=50),
}

EXPERIMENT_SET = frozenset({"output_dir", "resume", "overwrite", "checkpoint_every"})
"""Run settings that the experiment sets itself (where and how a run is written), never a run."""


@dataclass(frozen=True)
class Run:
    name: str
    settings: Mapping[str, Any]
    """Setting overrides, after the preset and the budget: every setting the run's results depend on that the
    preset and the budget do not give."""
    preset: str | None = None
    """A preset of :data:`amfea_ros.settings.PRESETS`, applied first."""
    generations_divisor: int = 1
    """The run has the budget's generations divided by this (randomized goals with survivors re-evaluated cost
    twice the env steps per generation: 2 keeps the env-step budget)."""

    def __post_init__(self) -> None:
        unknown = sorted(set(self.settings) - {s.name for s in SPECS.values() if s.section in RUN_SECTIONS})
        if unknown or EXPERIMENT_SET & set(self.settings):
            raise ValueError(f"run {self.name}: {sorted(unknown) or sorted(EXPERIMENT_SET & set(self.settings))} "
                             "are not settings a run may give")
        if self.preset is not None and self.preset not in PRESETS:
            raise ValueError(f"run {self.name}: unknown preset {self.preset!r}")
        Settings.from_flat(dict(self.settings))  # ValueError naming a value out of range
        object.__setattr__(self, "settings", MappingProxyType(dict(self.settings)))


def run(name: str, *, preset: str | None = None, generations_divisor: int = 1, **settings: Any) -> Run:
    """A :class:`Run` from keyword settings."""
    return Run(name, settings, preset, generations_divisor)


Analysis = Callable[["analyses.Context", dict], None]


@dataclass(frozen=True)
class Experiment:
    name: str
    question: str
    runs: tuple[Run, ...] = field(default_factory=tuple)
    figure_runs: tuple[str, ...] | None = None
    """Runs whose figures ``report`` renders into docs/ (None: all); the others keep theirs in their run folder."""
    render: Callable[..., str | None] | None = None
    """The experiment's tables in docs/results.md: ``render(payload, budget, load)``, ``load(name)`` another
    experiment's payload at the same budget (:mod:`.tables`); None: no table."""
    analyses: tuple[Analysis, ...] = ()
    """What ``report`` adds to the payload beyond the run summaries, in order (:mod:`.analyses`)."""


RQ1_TASKS = ["reach-v3", "drawer-close-v3", "button-press-v3", "door-open-v3", "window-close-v3"] * 2

EARLY = {**TANH_NETWORK, "sbx_variant": "independent"}
"""What the first experiments ran (the defaults of their time): the tanh network, genes near the box centre, the
symmetric RMP update, and the SBX that draws one spread per gene for each child (``independent``)."""
FINAL = {"held_out_every": 0}
"""Only the final held-out evaluation (50 episodes per task): for the many-seed comparisons, where the cheaper
intermediate ones would cost half a smoke run."""


def _rq4_runs(seeds=(0, 1, 2)) -> tuple[Run, ...]:
    return tuple(run(f"{v}_s{s}", tasks="MT10", variant=v, seed=s, **EARLY) for v in VARIANTS for s in seeds)


def _rq4r_runs(seeds=range(5)) -> tuple[Run, ...]:
    """Seed-major, so that an interrupted experiment still has every variant at the seeds it reached; the
    reference-update runs of adaptive, then of improved (the variants that learn the RMP), after all of those.
    Seed 0 of adaptive and no_transfer ran before the intermediate held-out evaluations were left out."""
    def held_out(v, s):
        return {"held_out_every": 10} if s == 0 and v in ("adaptive", "no_transfer") else FINAL

    runs = [run(f"{v}_s{s}", tasks="MT10", variant=v, seed=s, preset="tanh", **RANDOM, **held_out(v, s))
            for s in seeds for v in VARIANTS]
    runs += [run(f"{v}_reference_s{s}", tasks="MT10", variant=v, seed=s, preset="tanh", rmp_update="reference",
                 **RANDOM, **FINAL) for v in ("adaptive", "improved") for s in seeds]
    return tuple(runs)


def _rq1r_runs(seeds=range(5)) -> tuple[Run, ...]:
    return tuple(run(f"twins{'_reference' if u == 'reference' else ''}_s{s}", tasks=",".join(RQ1_TASKS), seed=s,
                     preset="tanh", rmp_update=u, **RANDOM, **FINAL) for s in seeds for u in ("symmetric", "reference"))


def _network_runs(seeds=range(5)) -> tuple[Run, ...]:
    """``tanh``: the tanh network with genes near the box centre and the symmetric RMP update; ``reference``:
    ``--preset reference``, the authors' network and search; ``reference_centre``: the same with the genes near
    the box centre (± 0.1), after those."""
    runs = [run(f"{name}_s{s}", tasks="MT10", seed=s, **kw, **RANDOM, **FINAL) for s in seeds
            for name, kw in (("tanh", {"preset": "tanh"}), ("reference", {"preset": "reference"}))]
    runs += [run(f"reference_centre_s{s}", tasks="MT10", seed=s, preset="reference", init_weight_scale=0.1,
                 **RANDOM, **FINAL) for s in seeds]
    return tuple(runs)


def _init_runs(seeds=range(4)) -> tuple[Run, ...]:
    genes = {"box": 0.0, "centre": 0.1}
    networks = {"": "relu_linear", "tanh_": "tanh"}
    return tuple(run(f"{prefix}{where}_s{s}", tasks="reach-v3", seed=s, pop_per_task=16, generations=20,
                     activation=activation, init_weight_scale=scale, **FINAL)
                 for s in seeds for prefix, activation in networks.items() for where, scale in genes.items())


def _levers_runs(seeds=range(3)) -> tuple[Run, ...]:
    """Each lever against the defaults on the same seeds, seed-major so that an interrupted experiment has every
    lever at the seeds it reached; then the defaults, the bonus and the demo budget's best configuration on two more
    seeds (the five-seed confirmation)."""
    runs = [run(f"{name}_s{s}", tasks="MT10", seed=s, preset="reference", **kw, **FINAL)
            for s in seeds for name, kw in LEVERS.items()]
    runs += [run(f"{name}_s{s}", tasks="MT10", seed=s, preset="reference", **LEVERS[name], **FINAL)
             for s in (3, 4) for name in ("default", "bonus", "linear_relative_random_bonus_validation", "ars",
                                          "ars_wide", "ars_wide_rank", "ars_wide_no_transfer", "ars_wide_progress",
                                          "ars_wide_progress_no_transfer", "ars_wide_progress_phase")]
    return tuple(runs)


def _generalization_runs() -> tuple[Run, ...]:
    random = {"tasks": "MT10", **RANDOM}
    runs = [run("fixed", tasks="MT10", **EARLY), run("random", **random, **EARLY),
            run("random_improved", **random, variant="improved", **EARLY),
            run("random_bonus", **random, early_success_bonus=10.0, **EARLY),
            run("random_improved_bonus", **random, variant="improved", early_success_bonus=10.0, **EARLY),
            run("random_improved_s1", **random, variant="improved", seed=1, **EARLY)]
    runs += [run(f"fixed_s{s}", tasks="MT10", seed=s, **EARLY) for s in range(1, 5)]
    runs += [run(f"random_s{s}", **random, seed=s, **EARLY) for s in range(1, 5)]
    # bringup's default demo under the authors' network and search (the defaults since the network experiment)
    runs += [run(f"fixed_reference{f'_s{s}' if s else ''}", tasks="MT10", seed=s, preset="reference", **FINAL)
             for s in range(5)]
    # at the laptop budget: the faithful algorithm, the same with the early-success bonus (the levers' best at the
    # demo budget), the tanh network and search with the improved variant, that with the bonus, and the former
    # `--preset efficient` (the tanh network and search with the improved variant, pinned here) on three seeds (its
    # seed 0 repeats tanh_improved_s0 on today's code)
    runs += [run("reference_s0", **random, preset="reference"),
             run("reference_bonus_s0", **random, preset="reference", early_success_bonus=10.0),
             run("tanh_improved_s0", **random, preset="tanh", variant="improved"),
             run("tanh_improved_bonus_s0", **random, preset="reference", **TANH_IMPROVED, early_success_bonus=10.0)]
    runs += [run(f"efficient_tanh_s{s}", **random, seed=s, preset="reference", **TANH_IMPROVED) for s in range(3)]
    # the linear policy on the relative input frame with normalised inputs (the demo budget's levers linear_relative_*),
    # the faithful algorithm otherwise: what `--preset efficient` became on these three seeds
    runs += [run(f"reference_linear_relative_s{s}", **random, seed=s, preset="reference", **LINEAR_RELATIVE)
             for s in range(3)]
    # the evolution-strategy search (levers.ARS) with the budget that follows the unsolved tasks, with equal shares,
    # and without transfer (RQ4 under the new search)
    ars = {**random, **ARS, "generations": ARS_GENERATIONS["laptop"]}
    solved = {**ars, "es_solved_success": 0.8}
    runs += [run(f"ars_solved_s{s}", **solved, seed=s, preset="reference") for s in range(3)]
    runs += [run(f"ars_equal_s{s}", **ars, seed=s, preset="reference") for s in range(3)]
    runs += [run(f"ars_solved_no_transfer_s{s}", **solved, seed=s, preset="reference", variant="no_transfer")
             for s in range(3)]
    # the same with wider steps: noise 0.1 and step 0.05 (a three-task pilot at 120 updates, push, door-open and
    # pick-place: 8 %, 0 % and 6 % held-out against 0 % with the quick check's 0.03 and 0.02)
    runs += [run(f"ars_solved_wide_s{s}", **{**solved, **ARS_WIDE}, seed=s, preset="reference") for s in range(3)]
    # --preset efficient's search without exchange between tasks (RQ4 under the laptop budget's winner)
    runs += [run(f"ars_solved_wide_no_transfer_s{s}", **{**solved, **ARS_WIDE}, seed=s, preset="reference",
                 variant="no_transfer") for s in range(3)]
    # the same search paid for progress rather than the return (amfea_ros.fitness: its episodes end at success, so
    # the same generations cost fewer env steps)
    progress = {**solved, **ARS_WIDE, **PROGRESS}
    runs += [run(f"ars_progress_s{s}", **progress, seed=s, preset="reference") for s in range(3)]
    runs += [run(f"ars_progress_no_transfer_s{s}", **progress, seed=s, preset="reference", variant="no_transfer")
             for s in range(3)]
    # that search on phase-structured policies in place of the linear policy (benchmarks.learner_pilot's phase: the
    # contact tasks alone at 100 generations, 63 % held-out against the 64x64 network's 7 %), genes near the centre
    runs += [run(f"ars_phase_s{s}", **{**progress, **PHASE}, seed=s, preset="reference") for s in range(3)]
    # phase-structured policies without exchange between tasks (RQ4 under that search)
    runs += [run(f"ars_phase_no_transfer_s{s}", **{**progress, **PHASE}, seed=s, preset="reference",
                 variant="no_transfer") for s in range(3)]
    return tuple(runs)


EXPERIMENTS = {e.name: e for e in (
    Experiment("rq1", "RQ1: five tasks twice each (K = 10): which tasks help which, per layer",
               (run("twins", tasks=",".join(RQ1_TASKS), **EARLY),), render=tables.rq1, analyses=(analyses.twins,)),
    Experiment("rq2", "RQ2: MT10 with fixed goals and with goals randomized every generation (MT-10-R)",
               (run("mt10_fixed", tasks="MT10", **EARLY), run("mt10_random", tasks="MT10", goals="random", **EARLY)),
               render=tables.rq2),
    Experiment("rq3", "RQ3: MT50 at a reduced budget",
               (run("mt50", tasks="MT50", pop_per_task=4, generations=20, **EARLY),), render=tables.rq3),
    Experiment("rq4", "RQ4: adaptive vs no transfer vs full transfer vs MFEA (rmp 0.3) vs improved, "
                      "equal env-step budget, 3 seeds", _rq4_runs(), tuple(f"{v}_s0" for v in VARIANTS),
               render=tables.rq4, analyses=(analyses.seed_table,)),
    Experiment("rq5", "RQ5: train_time vs eval_time per generation for one task, MT10 and MT50",
               (run("single", tasks="reach-v3", **EARLY), run("mt10", tasks="MT10", **EARLY),
                run("mt50", tasks="MT50", pop_per_task=4, generations=10, **EARLY)), (), render=tables.rq5),
    Experiment("rq1r", "RQ1 on randomized goals (as the paper's Table III): five tasks twice each, both "
                       "RMP updates, 5 seeds: do the learned RMP and the transfers favour twin pairs?",
               _rq1r_runs(), ("twins_s0", "twins_reference_s0"), render=tables.rq1r,
               analyses=(analyses.twins, analyses.twins_figure)),
    Experiment("rq4r", "RQ4 on randomized goals (MT-10-R, as the paper's Table VI), held-out success: "
                       "the variants at an equal env-step budget, adaptive under both RMP updates, "
                       "5 seeds", _rq4r_runs(), (), render=tables.rq4r, analyses=(analyses.seed_table,)),
    Experiment("network", "The tanh network and search (genes near the box centre, symmetric RMP "
                          "update) against the authors' (--preset reference: ReLU hidden, linear "
                          "output clipped, genes uniform over the box, directional RMP update), "
                          "randomized goals, held-out success, 5 seeds", _network_runs(), (),
               render=tables.network, analyses=(analyses.seed_table,)),
    Experiment("init", "Initial genes on one task at a small budget: reach-v3 with a fixed goal, P_k 16, 20 "
                       "generations, genes uniform over the box (the default) against near its centre (± 0.1), "
                       "for both networks, 4 seeds", _init_runs(), (), render=tables.init,
               analyses=(analyses.seed_table,)),
    Experiment("levers", "Sample-efficiency levers at the default demo budget (MT10, fixed goals, P_k 10, "
                         "60 generations, S 150), held-out success, 3 seeds: the early-success bonus, the "
                         "improved variant, population size against generations at equal env steps",
               _levers_runs(), (), render=tables.levers, analyses=(analyses.seed_table,)),
    Experiment("ladder", "Budget ladder: MT10 fixed goals, return fitness and early-success bonus",
               (run("return", tasks="MT10", **EARLY), run("bonus", tasks="MT10", early_success_bonus=10.0, **EARLY)),
               render=tables.ladder),
    Experiment("generalization", "Held-out success (Metaworld's own evaluation) of what a run produces, at an equal "
               "env-step budget: fixed goals (MT-10) against randomized goals with survivors re-evaluated (MT-10-R, "
               "E = 1, half the generations since each evaluates P twice), and ideas beyond the paper",
               _generalization_runs(),
               ("fixed", "random", "random_improved", "random_bonus", "random_improved_bonus", "fixed_reference"),
               render=tables.generalization, analyses=(analyses.held_out_figure,)),
)}
"""Every experiment, in the order ``list`` and the commands table show them."""
