"""Named sets of setting values (``--preset NAME``), applied before explicit flags; :mod:`amfea_ros.settings`
validates them against the settings it declares (tests/test_settings.py) and re-exports them."""

from __future__ import annotations

from typing import Any

_AUTHORS_NETWORK = {"activation": "relu_linear", "init_weight_scale": 0.0, "sbx_variant": "authors",
                    "rmp_update": "reference"}
"""The authors' network and search: ReLU hidden layers, a linear output clipped to the action box, initial genes
uniform over this project's gene box, their SBX and their directional RMP update."""

TANH_NETWORK = {"activation": "tanh", "init_weight_scale": 0.1, "rmp_update": "symmetric"}
"""The tanh network with initial genes near the box centre (± 0.1) and the symmetric RMP update."""

_PINNED_OFF = {"mutation_prob": 0.0, "obs_norm": "none", "input_frame": "world", "hidden_layers": "",
               "validation_candidates": 0, "clearing_radius": 0.0}
"""What ``reference`` pins, and with it ``authors`` and ``efficient`` (which turns some of them on): 1/D mutation,
Table I's networks, and the options beyond the paper off."""

_REFERENCE = {**_AUTHORS_NETWORK, **_PINNED_OFF, "search": "ga", "variant": "adaptive", "early_success_bonus": 0.0,
              "early_success_bonus_form": "per_step", "reevaluate_survivors": True}

LINEAR_RELATIVE = {"hidden_layers": "none", "input_frame": "relative", "obs_norm": "rollout"}
"""A linear policy on the relative input frame, its inputs normalised by the rollouts' ranges."""

EVOLUTION_STRATEGY = {"search": "ars", "es_directions": 16, "es_top": 8, "es_step": 0.05, "es_noise": 0.1,
                      "es_migrants": 2, "es_solved_success": 0.8, "pop_per_task": 3, "early_success_bonus": 10.0,
                      "validation_candidates": 3, "validation_episodes": 10}
"""The evolution-strategy search of ``efficient`` (docs/algorithm.md): ARS per task (16 antithetic pairs, the top 8,
step 0.05, noise 0.1 in parameter units), 2 migrants, an archive of 3, the budget that follows the unsolved tasks
(a task solved on 80 % of its validation goals keeps a small share), the flat early-success bonus and the deployed
policy chosen among the archive's 3 on 10 validation goals."""

LAPTOP_BUDGET = {"goals": "random", "episodes": 1, "steps": 200, "generations": 233}
"""The laptop budget of the evolution-strategy search: randomized goals (MT-10-R, a new goal per generation, E 1),
S 200 and 233 generations, the 18.06 M env steps of the GA's P_k 30 x 150 generations (about 50 minutes on 2
cores)."""

PROGRESS_FITNESS = {"fitness": "progress", "early_success_bonus": 0.0}
"""The progress fitness (amfea_ros.fitness) in place of the return and its early-success bonus."""

PHASE_POLICY = {"activation": "phase", "hidden_layers": "none", "obs_norm": "none", "input_frame": "world",
                "init_weight_scale": 0.1}
"""Phase-structured policies (:mod:`amfea_ros.policy.phase`: a gated waypoint controller stored as the linear
policy's layer of the world frame, inputs as they are), their genes starting near the box centre (± 0.1)."""

DEMO_BUDGET = {"goals": "random", "episodes": 1, "es_directions": 8, "es_solved_success": 0.0, "generations": 27}
"""The evolution-strategy search at bringup's demo budget: randomized goals, 8 antithetic pairs a task with equal
shares, 27 generations (the evaluations of the GA's 30 on randomized goals, validation included)."""

PRESETS: dict[str, dict[str, Any]] = {
    "demo": {},
    "paper": {"pop_per_task": 60, "generations": 1000, "episodes": 300, "steps": 200},
    "reference": dict(_REFERENCE),
    "authors": {**_REFERENCE, "early_success_bonus": 0.75, "early_success_bonus_form": "authors",
                "reevaluate_survivors": False},
    "efficient": {**_REFERENCE, **PHASE_POLICY, **EVOLUTION_STRATEGY, **LAPTOP_BUDGET, **PROGRESS_FITNESS},
    "efficient_demo": {**_REFERENCE, **PHASE_POLICY, **EVOLUTION_STRATEGY, **DEMO_BUDGET, **PROGRESS_FITNESS},
    "tanh": dict(TANH_NETWORK),
}
"""Named sets of values applied before explicit flags. ``demo`` is the defaults (a few minutes on 2 cores); ``paper``
is Table II's budget (P_k 60, maxGen 1000, E 300; S 200 from the authors' code); ``reference`` is the paper's
algorithm with the authors' network and search, which the defaults follow, at the demo budget: every setting it
depends on pinned, so that it runs the same whatever the defaults; ``authors`` is ``reference`` with the authors'
code where it differs from the paper and this project offers the choice (their early-success bonus, 0.75 x the env's
target_reward per step left; with randomized goals, survivors keep their fitness; docs/algorithm.md lists the
differences it cannot reproduce); ``efficient`` is the best configuration measured at the laptop budget, and carries
that budget (the ``generalization`` experiment's ``ars_phase_s0``-``s2``): ``reference`` with phase-structured
policies (:data:`PHASE_POLICY`), searched by :data:`EVOLUTION_STRATEGY` for :data:`LAPTOP_BUDGET` and paid by the
progress fitness (:data:`PROGRESS_FITNESS`); ``efficient_demo`` is the best configuration measured at the demo
budget (the ``levers`` experiment's ``ars_wide_progress_phase``, five seeds): that evolution-strategy search with 8
antithetic pairs a task and equal shares (:data:`DEMO_BUDGET`) on the same phase-structured policies, paid by the
progress fitness, 27 generations of S 150; docs/results.md and docs/algorithm.md say lever by lever
what each gave; ``tanh`` is the tanh
network with genes near the box centre (± 0.1) and the symmetric RMP update, which the ``network`` experiment
measured against ``reference`` (docs/results.md)."""
