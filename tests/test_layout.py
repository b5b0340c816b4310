"""The project's layout holds without path edits: amfea_ros is installed (editable) in the environment, the benchmarks
run as ``python -m benchmarks.<name>`` from the repository root, scripts and tests import what they need as installed
modules or load it from its file. And the line the evolver prints when it is ready has one source,
``amfea_ros.orchestration.rundir.READY``, which tests and scripts import instead of spelling it.

The searched texts are built from pieces so that this file does not contain them itself."""

import ast
import re
from pathlib import Path

from amfea_ros.orchestration.rundir import READY

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("amfea_ros", "launch_scripts", "benchmarks", "tests")
SYS_PATH = re.compile(re.escape("sys" + ".path") + r"\s*(\.\s*(insert|append|extend)\b|\[|\+=)")
READY_TEXT = "evolver" + " ready"
READY_HOME = "amfea_ros/orchestration/rundir.py"


def python_files() -> dict[str, str]:
    files = {}
    for folder in FOLDERS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            if "__pycache__" not in path.parts:
                files[path.relative_to(ROOT).as_posix()] = path.read_text(encoding="utf-8")
    return files


def test_the_project_files_are_found():
    files = python_files()
    assert {"amfea_ros/orchestration/rundir.py", "launch_scripts/bringup.py", "benchmarks/report.py",
            "tests/test_layout.py"} <= set(files)


def test_no_file_edits_the_import_path():
    hits = [f"{name}:{number}: {line.strip()}" for name, text in python_files().items()
            for number, line in enumerate(text.splitlines(), 1) if SYS_PATH.search(line)]
    assert not hits, ("the import path is edited (amfea_ros is installed; run benchmarks with python -m; load a "
                      "script from its file with importlib):\n" + "\n".join(hits))


def test_the_ready_line_is_spelled_only_in_rundir():
    files = python_files()
    assert READY_TEXT in files[READY_HOME] and READY == READY_TEXT, "the ready line moved: update this test"
    spelled = [name for name, text in files.items() if name != READY_HOME and READY_TEXT in text]
    assert not spelled, f"import amfea_ros.orchestration.rundir.READY instead of spelling the ready line: {spelled}"


def test_the_adapters_stay_thin():
    """EvolverNode is a thin adapter between messages and the library (at most 150 lines), and bringup's functions
    read in one screen (at most 60 lines each)."""
    def lengths(path: Path) -> dict[str, int]:
        tree = ast.parse(path.read_text())
        return {node.name: node.end_lineno - node.lineno + 1 for node in ast.walk(tree)
                if isinstance(node, ast.ClassDef | ast.FunctionDef)}

    assert lengths(ROOT / "amfea_ros" / "nodes" / "evolver.py")["EvolverNode"] <= 150
    long = {name: n for name, n in lengths(ROOT / "launch_scripts" / "bringup.py").items() if n > 60}
    assert not long, long


def test_committed_results_hold_no_path_of_the_machine_that_made_them():
    """Run folders record where their files are relative to themselves (config.json's output_dir is "."), so the
    results committed under docs/results name no path of a machine: no absolute output_dir, run_log or
    best_policies, and nothing under this checkout, the home folder or the temporary folder."""
    import json
    import tempfile

    machine = tuple(str(p) + "/" for p in (ROOT, Path.home(), Path(tempfile.gettempdir())))

    def absolute(value, where: str, key: str = ""):
        if isinstance(value, dict):
            for name, item in value.items():
                yield from absolute(item, f"{where}/{name}", name)
        elif isinstance(value, list):
            for i, item in enumerate(value):
                yield from absolute(item, f"{where}[{i}]")
        elif isinstance(value, str) and ((key in ("output_dir", "run_log", "best_policies") and value.startswith("/"))
                                         or value.startswith(machine)):
            yield f"{where}: {value}"

    files = sorted((ROOT / "docs" / "results").rglob("*.json"))
    assert len(files) > 20
    hits = [hit for path in files for hit in absolute(json.loads(path.read_text()), path.relative_to(ROOT).as_posix())]
    assert not hits, hits[:10]


def _module_name(path: str) -> str:
    parts = path[:-3].split("/")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def package_imports() -> dict[str, set[str]]:
    """Each amfea_ros module and the amfea_ros modules it imports anywhere in its text (at its top, inside a function
    or under TYPE_CHECKING alike): ``from .x import y`` counts as importing ``x.y`` where that is a module, else
    ``x``."""
    files = {p: t for p, t in python_files().items() if p.startswith("amfea_ros/")}
    modules = {_module_name(p): p for p in files}
    graph = {}
    for path, text in files.items():
        name = _module_name(path)
        package = name if path.endswith("__init__.py") else name.rpartition(".")[0]
        found = set()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                found |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names}
        graph[name] = {m for m in found if m in modules and m != name}
    return graph


def test_no_module_of_the_package_imports_itself_back():
    """No circle of imports among amfea_ros's modules, deferred imports included (a package's ``__init__`` that
    gathers its modules' names is left out: it is what they are imported through, not a part of a circle)."""
    graph = {m: {d for d in deps if not _is_package(d)} for m, deps in package_imports().items() if not _is_package(m)}
    state, circles = {}, []

    def visit(module, stack):
        state[module] = "open"
        for dep in sorted(graph.get(module, ())):
            if state.get(dep) == "open":
                circles.append(stack[stack.index(dep):] + [dep])
            elif dep not in state:
                visit(dep, stack + [dep])
        state[module] = "done"

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert not circles, "import circles: " + "; ".join(" -> ".join(c) for c in circles)


def _is_package(module: str) -> bool:
    return (ROOT / module.replace(".", "/") / "__init__.py").exists()


def test_every_module_of_the_package_reads_in_500_lines():
    long = {p: t.count("\n") for p, t in python_files().items() if p.startswith("amfea_ros/") and t.count("\n") > 500}
    assert not long, long
