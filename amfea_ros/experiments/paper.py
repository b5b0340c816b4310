"""The paper's numbers that the tables quote beside ours (tests/test_paper_constants.py reads them back from the
paper's text)."""

import math

PAPER_TABLE_III = {"reach-v3": (86.3, 86.6), "drawer-close-v3": (100, 100), "button-press-v3": (97.6, 99.3),
                   "door-open-v3": (100, 100), "window-close-v3": (100, 100)}
"""Success (%) of A-MFEA-RL in RQ1, twin #1 and #2 (the paper's Table III)."""

PAPER_TABLE_A1 = {  # A-MFEA-RL (column C): MT-10, MT-10-R
    "reach-v3": (100, 91), "push-v3": (100, 59), "pick-place-v3": (0, 0), "door-open-v3": (100, 100),
    "drawer-open-v3": (100, 99), "drawer-close-v3": (100, 100), "button-press-topdown-v3": (100, 91),
    "peg-insert-side-v3": (0, 0), "window-open-v3": (100, 99), "window-close-v3": (100, 100),
}
"""Success (%) per MT10 task of A-MFEA-RL in the paper's Table A.1. The text's rows are shifted around push and
reach: reach's values (100 / 91) stand on the row labelled push-wall; 91 is the value the printed column average
73.9 needs, and the one in the authors' results file. Averages: 80.0 (MT-10), 73.9 (MT-10-R); MT-50: 60.0,
MT-50-R: 59.7 (tests/test_paper_constants.py checks them against the paper's text)."""

PAPER_AVERAGES_A1 = {"MT-10": 80.0, "MT-10-R": 73.9, "MT-50": 60.0}
"""The column averages printed under Table A.1."""

PAPER_TABLE_VI = {"no_transfer": 73.2, "full_transfer": 63.4, "mfea": 63.1, "adaptive": 73.9}
"""Mean success (%) on MT-10-R in the paper's Table VI, as labelled there. The authors' own results file
(results.csv of their repository) has the two fixed-rmp columns the other way round: MT-10-R-FULL1 (rmp 1, full
transfer) 73.2 and MT-10-R-FULL0 (rmp 0, no transfer) 63.4; MFEA 63 (63.1 in the table)."""

AUTHORS_RESULTS_MT10R = {"full_transfer": 73.2, "no_transfer": 63.4, "mfea": 63.0, "adaptive": 73.9}
"""The same averages as the authors' results file labels them."""

PAPER_TABLE_VII = {"single": (0.36, 23.53), "mt10": (4.2, 216.9), "mt50": (19.5, 1036.3)}
"""train_time, eval_time (s per generation) in the paper's Table VII (56 cores, E = 300, S = 200)."""

PAPER_MT10R_BUDGET = {"individuals": 600, "generations": 1001, "episodes": 300, "steps": 200}
"""The paper's MT-10-R budget: 600 individuals (P_k 60 x 10 tasks), 1001 evaluated generations, E 300 x S 200."""
PAPER_MT10R_STEPS = math.prod(PAPER_MT10R_BUDGET.values())

PAPER_STATED_SAMPLES = 6e6
"""The processed samples the paper states below Table II (6 x 10^6; 15 x 10^6 for its RL baselines)."""
