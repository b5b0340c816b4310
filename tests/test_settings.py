"""One settings tree: the runner's and bringup's flags, the nodes' ROS parameters (with descriptors), the parameter
file and the launch arguments all come from amfea_ros/settings.py, with one name and one default per setting."""

import argparse
import ast
import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from amfea_ros.core import AMFEAConfig
from amfea_ros.settings import (
    NODE_SETTINGS,
    PACKAGE_YAML,
    PRESETS,
    RUN_SECTIONS,
    SPECS,
    Settings,
    add_arguments,
    parse,
    yaml_text,
)

ROOT = Path(__file__).resolve().parents[1]
TABLE_II = ("pop_per_task", "generations", "rmp_init", "rmp_min", "rmp_max", "alpha", "beta", "sbx_eta",
            "mutation_eta", "episodes", "steps")


def load_script(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "launch_scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_committed_parameter_file_is_the_generated_one():
    assert Path(PACKAGE_YAML).read_text() == yaml_text(), "run: python -m amfea_ros.settings yaml > " + PACKAGE_YAML


def test_parameter_file_parses_to_the_defaults_of_every_node():
    yaml = pytest.importorskip("yaml")
    data = yaml.safe_load(Path(PACKAGE_YAML).read_text())
    assert set(data) == set(NODE_SETTINGS)
    for node, names in NODE_SETTINGS.items():
        params = data[node]["ros__parameters"]
        assert list(params) == list(names)
        for name in names:
            assert params[name] == SPECS[name].default and type(params[name]) is SPECS[name].type, name


def test_runner_flags_are_the_tree_with_its_defaults():
    from amfea_ros.runner import RUNNER_EXTRA, parser

    settings, args = parse(parser(), [])
    assert settings == Settings()
    flags = {a.dest for a in parser()._actions if a.dest in SPECS}
    assert flags == {s.name for s in SPECS.values() if s.section in RUN_SECTIONS} | set(RUNNER_EXTRA)
    assert set(TABLE_II) <= flags


def test_bringup_flags_are_the_tree_with_its_defaults():
    bringup = load_script("bringup")
    settings, args = bringup.parse_args([])
    assert settings == Settings()
    settings, _ = bringup.parse_args(["--preset", "paper", "--alpha", "0.02", "--no-fast-env", "--lease-size", "3"])
    assert (settings.algorithm.pop_per_task, settings.algorithm.generations, settings.evaluation.episodes,
            settings.evaluation.steps) == (60, 1000, 300, 200)
    assert settings.algorithm.alpha == 0.02 and settings.evaluator.fast_env is False
    assert settings.transport.lease_size == 3


def test_flags_refuse_bad_values_with_the_setting_named(capsys):
    p = add_arguments(argparse.ArgumentParser(prog="x"))
    for argv, words in ((["--pop-per-task", "1"], "pop_per_task must be >= 2"),
                        (["--rmp-min", "0.9", "--rmp-max", "0.5"], "rmp_min <= rmp_max"),
                        (["--tasks", "reach-v3,nope"], "unknown Metaworld task 'nope'"),
                        (["--variant", "bogus"], "invalid choice")):
        with pytest.raises(SystemExit):
            parse(p, argv)
        assert words in capsys.readouterr().err


def test_updated_checks_names_types_and_ranges():
    s = Settings()
    assert s.updated(alpha=1).algorithm.alpha == 1.0  # an int is taken for a float
    for bad, words in (({"nope": 1}, "unknown settings"), ({"pop_per_task": 2.5}, "pop_per_task must be int"),
                       ({"resume": 1}, "resume must be bool"), ({"episodes": 0}, "episodes must be >= 1"),
                       ({"goals": "some"}, "goals must be one of"),
                       ({"validation_candidates": 5, "validation_seed": 9000}, "validation_seed 9000 is within")):
        with pytest.raises(ValueError, match=words):
            s.updated(**bad)
    assert Settings.from_dict(s.updated(seed=4, steps=9).to_dict()) == s.updated(seed=4, steps=9)
    assert s.updated(validation_seed=9000).evaluation.validation_seed == 9000  # no validation: any seed


def test_presets_use_table_ii_values():
    assert PRESETS["paper"] == {"pop_per_task": 60, "generations": 1000, "episodes": 300, "steps": 200}
    paper = Settings.from_flat(PRESETS["paper"])
    cfg = AMFEAConfig()
    assert (cfg.rmp_init, cfg.rmp_min, cfg.rmp_max, cfg.alpha, cfg.beta, cfg.sbx_eta, cfg.mutation_eta) == (
        0.8, 0.15, 0.95, 0.01, 0.1, 2.0, 5.0)
    assert paper.algorithm.pop_per_task == 60
    reference = Settings.from_flat(PRESETS["reference"])  # the authors' code, at the demo budget
    assert (reference.space.activation, reference.algorithm.init_weight_scale, reference.algorithm.sbx_variant,
            reference.algorithm.rmp_update) == ("relu_linear", 0.0, "authors", "reference")
    assert reference.algorithm.pop_per_task == AMFEAConfig().pop_per_task
    defaults = Settings().flat()  # the defaults are the authors' network and search (docs/algorithm.md)
    assert {k: defaults[k] for k in PRESETS["reference"]} == PRESETS["reference"]
    tanh = Settings.from_flat(PRESETS["tanh"])  # what the network experiment measured them against
    assert (tanh.space.activation, tanh.algorithm.init_weight_scale, tanh.algorithm.rmp_update) == (
        "tanh", 0.1, "symmetric")


def test_every_table_ii_constant_is_a_ros_parameter_of_the_evolver():
    assert set(TABLE_II) <= set(NODE_SETTINGS["evolver"])


def test_defaults_and_declarations_live_only_in_the_tree():
    """No module but the tree declares a ROS parameter or a flag of a setting, and no node keeps a table of
    parameter defaults of its own."""
    offenders = []
    flags = {s.flag for s in SPECS.values()}
    for path in [*ROOT.glob("amfea_ros/**/*.py"), *ROOT.glob("launch_scripts/*.py")]:
        text = path.read_text()
        rel = path.relative_to(ROOT).as_posix()
        if rel != "amfea_ros/nodes/common.py" and "declare_parameter(" in text:
            offenders.append(f"{rel}: declare_parameter")
        # evaluate's --episodes and --seed are the held-out evaluation's (held_out_episodes, held_out_seed), named
        # as its users type them, and --workers its own processes: not the training settings of those names
        if rel not in ("amfea_ros/settings.py", "amfea_ros/evaluate.py"):
            for node in ast.walk(ast.parse(text)):
                if isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "add_argument":
                    names = {a.value for a in node.args if isinstance(a, ast.Constant)}
                    offenders += [f"{rel}: flag {n}" for n in names & flags]
        if re.search(r"^PARAMETERS\s*=", text, re.M):
            offenders.append(f"{rel}: PARAMETERS table")
    assert not offenders


def test_launch_file_declares_every_evolver_setting():
    pytest.importorskip("launch_ros", reason="ros2 launch is not installed (../shared/ros2-tools/install)")
    launch = load_script("amfea.launch")
    description = launch.generate_launch_description()
    from launch.actions import DeclareLaunchArgument

    arguments = {a.name: a for a in description.entities if isinstance(a, DeclareLaunchArgument)}
    for name in NODE_SETTINGS["evolver"]:
        # empty: not given (the evolver's default, or a resumed run's recorded value); the default is described
        assert arguments[name].default_value[0].text == "", name
        assert f"(default: {launch.launch_text(SPECS[name].default)!r}" in arguments[name].description, name
        text = launch.launch_text(SPECS[name].default)
        if text:
            assert launch.typed(name, text) == SPECS[name].default


# -- ROS parameters -------------------------------------------------------------------------------------------------

def test_descriptors_carry_description_type_range_and_read_only():
    pytest.importorskip("rclpy")
    from rcl_interfaces.msg import ParameterType

    from amfea_ros.nodes.common import descriptor

    for name, spec in SPECS.items():
        d = descriptor(name)
        assert d.description == spec.help and d.read_only == spec.read_only
        assert d.type == {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
                          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}[spec.type]
        if spec.low is not None:
            r = (d.integer_range or d.floating_point_range)[0]
            assert r.from_value == spec.low
        if spec.choices:
            assert all(str(c) in d.additional_constraints for c in spec.choices)
    assert not descriptor("lease_timeout_s").read_only and descriptor("pop_per_task").read_only


def ros_node_env(tmp_path, domain):
    from amfea_ros.orchestration.processes import ros_environment

    return ros_environment(domain, "LOCALHOST", tmp_path / "ros_log")


@pytest.mark.parametrize("param, words", [("pop_per_task:=1", "pop_per_task"), ("alpha:=1", "alpha"),
                                          ("variant:=bogus", "variant must be one of")])
def test_evolver_refuses_invalid_parameters_with_a_clear_message(tmp_path, param, words):
    pytest.importorskip("rclpy")
    from amfea_ros.transport.messages import available

    if not available():
        pytest.skip("amfea_msgs not built")
    proc = subprocess.run([sys.executable, "-m", "amfea_ros.nodes.evolver", "--ros-args", "-p", param, "-p",
                           f"output_dir:={tmp_path / 'run'}"], env=ros_node_env(tmp_path, 71), cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert words in proc.stderr and "Traceback" not in proc.stderr


def test_ros2_param_describe_and_set_on_a_running_evolver(tmp_path):
    """With the real CLI: descriptions and ranges are visible, a run-defining parameter cannot be set, a transport
    timeout can, and an out-of-range one is refused."""
    if shutil.which("ros2") is None:
        pytest.skip("the ros2 CLI is not installed (../shared/ros2-tools/install)")
    from ros_helpers import Procs, wait_for

    env = ros_node_env(tmp_path, 72)
    procs = Procs(env, tmp_path / "logs")

    def ros2(verb, *args):  # --no-daemon: the CLI would otherwise leave a daemon process of its own behind
        return subprocess.run(["ros2", "param", verb, "--no-daemon", *args], env=env, capture_output=True, text=True,
                              timeout=60)

    try:  # no evaluator: the evolver waits for one, which is all this test needs
        procs.node("evolver", "evolver", output_dir=str(tmp_path / "run"), generations=1)
        wait_for(lambda: "pop_per_task" in ros2("list", "/evolver").stdout, 60, "evolver parameters", procs)
        # each --no-daemon call discovers the graph anew, which can take a while on a loaded machine
        described = wait_for(lambda: (lambda out: out if "P_k" in out else "")(
            ros2("describe", "/evolver", "pop_per_task", "lease_timeout_s").stdout), 60, "ros2 param describe", procs)
        assert "P_k, individuals per task" in described and "Read only: true" in described.replace("True", "true")
        assert "Min value: 2" in described and "Min value: 0.1" in described
        def answer(*args):  # the CLI's answer, retried while the node is not found
            return wait_for(lambda: (lambda r: r.stdout + r.stderr if "not found" not in r.stdout + r.stderr
                                     and (r.stdout + r.stderr).strip() else "")(ros2(*args)), 60, " ".join(args), procs)

        assert "Setting parameter failed" in answer("set", "/evolver", "pop_per_task", "20")
        assert "Set parameter successful" in answer("set", "/evolver", "lease_timeout_s", "30.0")
        assert "30.0" in answer("get", "/evolver", "lease_timeout_s")
        assert "Setting parameter failed" in answer("set", "/evolver", "lease_timeout_s", "0.0")
    finally:
        procs.stop_all()


def test_docs_parameter_tables_are_the_generated_ones():
    from amfea_ros.settings import markdown_table
    from amfea_ros.tools import docblocks

    text = (ROOT / "docs" / "ros_api.md").read_text()
    assert docblocks.arguments(text, "settings") == ["parameters"]
    assert docblocks.rewrite(text, "settings", lambda _: markdown_table()) == text, \
        "run: python -m amfea_ros.settings write"


def test_presets_pin_what_they_say():
    """``reference`` pins the defaults it was measured with (the fixtures hold its runs bit for bit); ``authors``
    and ``efficient`` are ``reference`` with only their documented changes (``efficient``: phase-structured
    policies under the evolution-strategy search at the laptop budget, paid by the progress fitness); every preset
    parses to valid settings."""
    from amfea_ros.presets import EVOLUTION_STRATEGY, LAPTOP_BUDGET, PHASE_POLICY, PROGRESS_FITNESS
    from amfea_ros.settings import PRESETS, SPECS, Settings

    for values in PRESETS.values():
        Settings.from_flat(dict(values))
    assert all(SPECS[k].default == v for k, v in PRESETS["reference"].items())
    changed = {name: {k for k, v in PRESETS[name].items() if PRESETS["reference"].get(k, SPECS[k].default) != v}
               for name in ("authors", "efficient")}
    assert changed["authors"] == {"early_success_bonus", "early_success_bonus_form", "reevaluate_survivors"}
    assert changed["efficient"] == {"activation", "hidden_layers", "init_weight_scale", "search", "es_directions",
                                    "es_top", "es_step", "es_noise", "es_solved_success", "pop_per_task",
                                    "validation_candidates", "validation_episodes", "goals", "steps", "generations",
                                    "fitness"}
    assert PRESETS["efficient"] == {**PRESETS["reference"], **PHASE_POLICY, **EVOLUTION_STRATEGY, **LAPTOP_BUDGET,
                                    **PROGRESS_FITNESS}
    assert {k: PRESETS["efficient"][k] for k in ("activation", "hidden_layers", "search", "fitness",
                                                 "early_success_bonus")} == \
        {"activation": "phase", "hidden_layers": "none", "search": "ars", "fitness": "progress",
         "early_success_bonus": 0.0}
    assert set(PRESETS["authors"]) == set(PRESETS["reference"]) <= set(PRESETS["efficient"])


@pytest.mark.parametrize("preset, experiment, runs, budget, generations", [
    ("efficient_demo", "levers", "ars_wide_progress_phase", "demo", 27),
    ("efficient", "generalization", "ars_phase", "laptop", 233),
])
def test_a_preset_alone_runs_what_its_experiment_measured(preset, experiment, runs, budget, generations):
    """``--preset P`` with no other flag is, setting for setting, the runs of the experiment that measured it at its
    budget, seed aside: their seeds are the preset's measurement (``efficient_demo``: the levers experiment's five
    seeds at bringup's demo budget; ``efficient``: the generalization experiment's three at the laptop budget, which
    the preset carries)."""
    from amfea_ros.experiments import BUDGETS, EXPERIMENTS
    from amfea_ros.experiments.runs import settings_of
    from amfea_ros.settings import RUN_SECTIONS, SPECS

    settings, _ = load_script("bringup").parse_args(["--preset", preset])
    chosen = {k: v for k, v in settings.flat().items() if SPECS[k].section in RUN_SECTIONS and SPECS[k].results}
    measured_runs = [r for r in EXPERIMENTS[experiment].runs if r.name.rsplit("_s", 1)[0] == runs]
    assert len(measured_runs) >= 3
    for r in measured_runs:
        measured = Settings.from_flat({k: v for k, v in settings_of(r, BUDGETS[budget], Path("unused"), 2).items()
                                       if k in SPECS and SPECS[k].section in RUN_SECTIONS}).flat()
        differ = {k: (v, measured[k]) for k, v in chosen.items() if k != "seed" and measured[k] != v}
        assert not differ, (r.name, differ)
        assert r.name == f"{runs}_s{measured['seed']}"
    assert chosen["generations"] == generations and chosen["goals"] == "random" and chosen["hidden_layers"] == "none"


def test_a_suite_on_one_host_is_one_evaluator_on_a_worker_per_core_unless_told_otherwise():
    from amfea_ros.orchestration.processes import suite_evaluators

    assert suite_evaluators(None, None) == (1, -1)  # bringup's and the launch file's default: one DDS participant
    assert suite_evaluators(3, None) == (3, 0)  # --evaluators N: N processes, each evaluating in its own
    assert suite_evaluators(None, 4) == (1, 4)
    assert suite_evaluators(2, 2) == (2, 2)
