"""The levers experiment's groups, each once: what it changes against ``--preset reference`` (setting overrides,
and ``generations_divisor`` where the generations change to keep the env steps) and what the table says of it."""

from __future__ import annotations

from typing import Any

from ..core import MT10, UnifiedSpace, architecture
from ..core.tasks import parse_hidden
from ..presets import PHASE_POLICY
from ..settings import EVOLUTION_STRATEGY, LAPTOP_BUDGET, LINEAR_RELATIVE, TANH_NETWORK

RANDOM = {"goals": "random", "episodes": 1, "generations_divisor": 2}
"""Randomized goals at the env-step budget of a fixed-goal run: survivors are re-evaluated with the offspring
(docs/algorithm.md), so each generation costs twice the steps and the run has half the generations; E = 1."""

def _genes(hidden_layers: str) -> int:
    """The unified space's dimension on MT10 with these hidden widths (empty: Table I's)."""
    hidden = parse_hidden(hidden_layers)
    return UnifiedSpace([architecture(task, hidden) for task in MT10]).dim


def _one_gene_reach() -> float:
    """The largest root-mean-square distance a change of one gene across the whole box moves an MT10 task's
    genotype (Table I's networks; the task with the fewest genes)."""
    space = UnifiedSpace([architecture(task, None) for task in MT10])
    lo, hi = space.gene_bounds
    return (hi - lo) / min(len(genes) for genes in space.task_genes) ** 0.5


TANH_IMPROVED = {**TANH_NETWORK, "variant": "improved"}
"""The tanh network and search with the improved variant, over ``--preset reference``: what ``--preset efficient`` was
before the linear policy on the relative frame replaced it."""

LINEAR_RELATIVE_RANDOM = {**RANDOM, **LINEAR_RELATIVE}
"""A linear policy on the relative input frame, its inputs normalised, trained on randomized goals."""

_LEVERS: dict[str, tuple[dict[str, Any], str]] = {
    "default": ({}, "the defaults (`--preset reference`)"),
    "bonus": ({"early_success_bonus": 10.0},
              "episodes end at the first success, +10 per step not run (`--early-success-bonus 10`)"),
    "improved": ({"variant": "improved"}, "the improved variant (`--variant improved`)"),
    "pop20": ({"pop_per_task": 20, "generations_divisor": 2}, "P_k 20, 30 generations (equal env steps)"),
    "pop5": ({"pop_per_task": 5, "generations": 120}, "P_k 5, 120 generations (equal env steps)"),
    "random": (RANDOM, "randomized goals, a new goal per generation, survivors re-evaluated (30 generations: "
                       "equal env steps)"),
    "mutation100": ({"mutation_prob": 0.001}, "per-gene mutation probability 0.001: about 93 of MT10's 93,188 genes "
                                              "per child instead of one (1/D)"),
    "random_keep": ({"goals": "random", "episodes": 1, "reevaluate_survivors": False},
                    "randomized goals, a new goal per generation, survivors keep their fitness (the authors' code; "
                    "60 generations)"),
    "per_episode": ({"goals": "per_episode", "episodes": 1, "reevaluate_survivors": False},
                    "a fresh goal for every episode of every individual, survivors keep their fitness (the authors' "
                    "code; E 1, 60 generations)"),
    "per_episode_e3": ({"goals": "per_episode", "episodes": 3, "reevaluate_survivors": False,
                        "generations_divisor": 3},
                       "the same with E 3 (fitness the median of 3 fresh goals; 20 generations: equal env steps)"),
    "hidden64x2": ({"hidden_layers": "64,64"},
                   f"every task's network 39-64-64-4 instead of Table I's ({_genes('64,64'):,} genes instead of "
                   f"MT10's {_genes(''):,}; `--hidden-layers 64,64`)"),
    "hidden32": ({"hidden_layers": "32"}, f"one hidden layer of 32 ({_genes('32'):,} genes; `--hidden-layers 32`): "
                                          "small networks as in random-search policy studies (Mania et al. 2018)"),
    "authors_bonus": ({"early_success_bonus": 0.75, "early_success_bonus_form": "authors"},
                      "the authors' early-success bonus: episodes end at the first success, + 0.75 x the env's "
                      "target_reward per step left (drawer, window and door tasks; none elsewhere)"),
    "obs_norm": ({"obs_norm": "rollout"}, "inputs centred and scaled by the ranges of random-walk rollouts on 10 "
                                          "goals per task (`--obs-norm rollout`)"),
    "relative": ({"input_frame": "relative"},
                 "the first layer's genes read the objects and the goal as offsets from the hand and the previous "
                 "frame as the change since it (`--input-frame relative`): a fixed, invertible change of input "
                 "coordinates, as goal-reaching controllers act on target − hand"),
    "linear_relative": ({"hidden_layers": "none", "input_frame": "relative"},
                        f"a linear policy ({_genes('none'):,} genes; `--hidden-layers none`, linear policies as in "
                        "Mania et al. 2018) on the relative input frame"),
    "linear_relative_norm": (LINEAR_RELATIVE,
                             "the same with the rollout normalisation of its inputs (`--obs-norm rollout`: each input "
                             "divided by half its observed range, a few decimetres for an offset, so weights in the "
                             "box give gains above 1)"),
    "linear_relative_random": (LINEAR_RELATIVE_RANDOM,
                               "the same on randomized goals, a new goal per generation, survivors re-evaluated (30 "
                               "generations: equal env steps): a linear policy learns in few generations, so goals "
                               "that change may teach it to act on the offsets"),
    "linear_relative_per_episode": ({"goals": "per_episode", "episodes": 1, "reevaluate_survivors": False,
                                     **LINEAR_RELATIVE},
                                    "the same with a fresh goal for every episode of every individual, survivors "
                                    "keeping their fitness (the authors' goal draw; E 1, 60 generations)"),
    "validation": ({"validation_candidates": 5, "validation_episodes": 20},
                   "after the last generation, the 5 best of every task by fitness judged on 20 episodes of goals "
                   "the held-out evaluation never uses (Metaworld's protocol), the most successful deployed; its env "
                   "steps counted (the elite chosen by re-evaluating the best on extra episodes: Such et al. 2017, "
                   "Deep Neuroevolution)"),
    "linear_relative_random_validation": ({**LINEAR_RELATIVE_RANDOM, "validation_candidates": 5,
                                           "validation_episodes": 10},
                                          "`linear_relative_random` with the validation of `validation` on 10 "
                                          "episodes per candidate: goals that change in training and a deployed "
                                          "policy chosen on goals it never trained on"),
    "linear_relative_random_bonus": ({**LINEAR_RELATIVE_RANDOM, "early_success_bonus": 10.0},
                                     "`linear_relative_random` with the bonus (`--early-success-bonus 10`)"),
    "linear_relative_random_bonus_validation": ({**LINEAR_RELATIVE_RANDOM, "early_success_bonus": 10.0,
                                                 "validation_candidates": 5, "validation_episodes": 10},
                                                "`linear_relative_random` with both: the bonus and the validation"),
    "linear_relative_centre": ({**LINEAR_RELATIVE, "init_weight_scale": 0.1},
                               "`linear_relative_norm` with its initial weights in ± 0.1 (genes near the box centre) "
                               "instead of over the whole box: policies that start near zero, as random search on "
                               "linear policies starts at zero (Mania et al. 2018), so that a gain on an input that "
                               "does not matter is not there to be unlearned"),
    "linear_relative_random_centre": ({**LINEAR_RELATIVE_RANDOM, "init_weight_scale": 0.1},
                                      "`linear_relative_random` with its initial weights in ± 0.1"),
    "clearing": ({"clearing_radius": 0.02},
                 "clearing (Pétrowski 1996, a niching method): a candidate within 0.02 root-mean-square gene "
                 "distance of a better one its task keeps survives only where a place would stay empty "
                 f"(`--clearing-radius 0.02`; one mutated gene moves a task's genotype at most {_one_gene_reach():.4f}"
                 " on MT10, so mutants of a few genes and crosses of near-copies fall inside)"),
    "tanh_improved": (TANH_IMPROVED, "the tanh network and search (genes near the box centre, symmetric RMP update) "
                                      "with the improved variant (the former `--preset efficient`)"),
    "tanh_improved_bonus": ({**TANH_IMPROVED, "early_success_bonus": 10.0},
                            "the same with the bonus (`--early-success-bonus 10`)"),
}

ARS = {**EVOLUTION_STRATEGY, "es_step": 0.02, "es_noise": 0.03, "es_solved_success": 0.0, **LINEAR_RELATIVE}
"""The evolution-strategy search (docs/algorithm.md) as ARS (its V1-t update) with the quick check's constants
(16 antithetic pairs, the top 8, step 0.02, noise 0.03, parameter units) on the linear policy of the relative frame,
an archive of 3 per task, the bonus and the validation of its 3, equal shares: ``--preset efficient``'s search
(:data:`amfea_ros.settings.EVOLUTION_STRATEGY`) with narrower steps and without the budget that follows the
unsolved tasks, over ``--preset reference`` on randomized goals (E 1); the run gives its generations (a generation
of a task asks 1 + 2 x 16 + 2 evaluations and its archive again)."""
ARS_WIDE = {k: EVOLUTION_STRATEGY[k] for k in ("es_noise", "es_step")}
"""ARS with wider exploration than the quick check's constants (parameter units, inputs normalised)."""

PROGRESS = {"fitness": "progress", "early_success_bonus": 0.0}
"""The progress fitness (:mod:`amfea_ros.fitness`) in place of the return and its early-success bonus."""

PHASE = PHASE_POLICY
"""Phase-structured policies in place of the linear policy on the relative frame (``--preset efficient``'s)."""

ARS_GENERATIONS = {"laptop": LAPTOP_BUDGET["generations"], "demo": 27}
"""Generations that keep an ARS run's evaluations at or under the GA run it is compared with, its validation
included: laptop 35 + 38 x 233 evaluations per task (the GA's 30 + 60 x 150), demo with 8 pairs 19 + 22 x 27
(the GA's 10 + 20 x 30)."""

_LEVERS.update({
    "ars": ({**ARS, "goals": "random", "episodes": 1, "es_directions": 8, "generations": ARS_GENERATIONS["demo"]},
            "the evolution-strategy search (`--search ars`, docs/algorithm.md): ARS on the linear policy of "
            "the relative frame, 8 antithetic pairs per task (the top 8: all), an archive of 3 per task, the bonus "
            "and the validation of the 3, randomized goals, 27 generations (the evaluations of "
            "`linear_relative_random_bonus_validation`)"),
    "ars_no_transfer": ({**ARS, "goals": "random", "episodes": 1, "es_directions": 8,
                         "generations": ARS_GENERATIONS["demo"], "variant": "no_transfer"},
                        "`ars` with no exchange between tasks (`--variant no_transfer`: its transfer candidates are "
                        "plain samples of the task's own distribution, the same evaluations): RQ4 under the search"),
    "ars_wide": ({**ARS, **ARS_WIDE, "goals": "random", "episodes": 1, "es_directions": 8,
                  "generations": ARS_GENERATIONS["demo"]},
                 "`ars` with wider steps: noise 0.1 and step 0.05 in parameter units (0.03 and 0.02 in `ars`)"),
})
_ARS_WIDE_DEMO = _LEVERS["ars_wide"][0]
_LEVERS.update({
    "ars_wide_solved": ({**_ARS_WIDE_DEMO, "es_solved_success": 0.8},
                        "`ars_wide` with the budget that follows the unsolved tasks (`--es-solved-success 0.8`: a "
                        "task whose deployed policy succeeded on 80 % of the fresh goals of the last 5 generations "
                        "keeps 2 pairs, the rest go to the unsolved tasks; Gong et al., IEEE TEVC 2019)"),
    "ars_wide_no_transfer": ({**_ARS_WIDE_DEMO, "variant": "no_transfer"},
                             "`ars_wide` with no exchange between tasks (`--variant no_transfer`)"),
    "ars_wide_rank": ({**_ARS_WIDE_DEMO, "es_shaping": "centred_rank"},
                      "`ars_wide` moving its means by OpenAI-ES's centred ranks of all samples (Salimans et al. "
                      "2017; `--es-shaping centred_rank`) instead of ARS's top directions over their return spread"),
    "ars_wide_h32": ({**_ARS_WIDE_DEMO, "hidden_layers": "32", "activation": "tanh", "init_weight_scale": 0.1},
                     f"`ars_wide` on a small nonlinear policy: one tanh hidden layer of 32 on the relative frame "
                     f"({_genes('32'):,} genes), its initial weights in +- 0.1"),
    "ars_wide_rank_no_transfer": ({**_ARS_WIDE_DEMO, "es_shaping": "centred_rank", "variant": "no_transfer"},
                                  "`ars_wide_rank` with no exchange between tasks (`--variant no_transfer`)"),
    "ars_wide_progress": ({**_ARS_WIDE_DEMO, **PROGRESS},
                          "`ars_wide` paid by the progress fitness instead of the return and its bonus (`--fitness "
                          "progress --early-success-bonus 0`, docs/algorithm.md): grasp, in-place reward, distance "
                          "closed, success and its earliness, each the best of the episode"),
    "ars_wide_progress_no_transfer": ({**_ARS_WIDE_DEMO, **PROGRESS, "variant": "no_transfer"},
                                      "`ars_wide_progress` with no exchange between tasks (`--variant no_transfer`): "
                                      "RQ4 under `--preset efficient_demo`'s search"),
    "ars_wide_progress_phase": ({**_ARS_WIDE_DEMO, **PROGRESS, **PHASE},
                                "`ars_wide_progress` on phase-structured policies (`--activation phase`, "
                                "amfea_ros/policy/phase.py: a gated waypoint controller of 4 phases read from the "
                                "observation as it is) in place of the linear policy, its genes near the centre"),
    "cma_wide": ({**_ARS_WIDE_DEMO, "search": "cma"},
                 "`ars_wide`'s frame with a separable CMA-ES of pycma per task in place of ARS (`--search cma`: "
                 "16 samples a generation, the evaluations of 8 pairs, initial step 0.1; Ros and Hansen 2008)"),
})

LEVERS = {name: overrides for name, (overrides, _) in _LEVERS.items()}
"""Each lever's overrides of ``--preset reference``."""

LEVER_LABELS = {name: label for name, (_, label) in _LEVERS.items()}
"""What each group of the levers table changes against the defaults, in words."""

LEVER_BASES = {"linear_relative_centre": "linear_relative_norm",
               "linear_relative_random_centre": "linear_relative_random",
               "linear_relative_random_validation": "linear_relative_random",
               "linear_relative_random_bonus": "linear_relative_random",
               "linear_relative_random_bonus_validation": "linear_relative_random",
               "ars": "linear_relative_random_bonus_validation",
               "ars_no_transfer": "ars", "ars_wide": "ars", "ars_wide_solved": "ars_wide",
               "ars_wide_no_transfer": "ars_wide", "ars_wide_rank": "ars_wide", "ars_wide_h32": "ars_wide",
               "cma_wide": "ars_wide", "ars_wide_rank_no_transfer": "ars_wide_rank",
               "ars_wide_progress": "ars_wide", "ars_wide_progress_no_transfer": "ars_wide_progress",
               "ars_wide_progress_phase": "ars_wide_progress"}
"""Levers that extend another lever, by that lever: the table also compares them with it."""
if not set(LEVER_BASES) | set(LEVER_BASES.values()) <= set(_LEVERS):
    raise RuntimeError(f"LEVER_BASES names levers that do not exist: "
                       f"{sorted(set(LEVER_BASES) | set(LEVER_BASES.values()) - set(_LEVERS))}")
