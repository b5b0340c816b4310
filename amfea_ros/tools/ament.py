"""Register amfea_ros as a ROS 2 package in a prefix, so that ``ros2 run`` and ``ros2 launch`` find it.

    python -m amfea_ros.tools.ament                 # into the active environment (sys.prefix)
    python -m amfea_ros.tools.ament --prefix DIR    # into an overlay, e.g. on a native Jazzy install

It writes what an ament_python build installs: the package's marker in the ament index
(``share/ament_index/resource_index/packages/amfea_ros``), ``share/amfea_ros/package.xml``, the launch file and the
parameter file under ``share/amfea_ros/``, and one executable per node in ``lib/amfea_ros/`` (``evolver``,
``evaluator``, ``policy_server``, ``arm_sim``, ``recorder``) that runs the node with this interpreter. Then, with
the prefix on ``AMENT_PREFIX_PATH`` (``export AMENT_PREFIX_PATH=$VIRTUAL_ENV`` in a venv; ``source
DIR/local_setup.bash`` is not needed, the variable is all ros2 reads):

    ros2 run amfea_ros evaluator --ros-args -p evaluator_id:=ws2-1
    ros2 launch amfea_ros amfea.launch.py evaluators:=2 generations:=20
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "amfea_ros"
NODES = ("evolver", "evaluator", "policy_server", "arm_sim", "recorder")


def register(prefix: str | Path = sys.prefix, python: str = sys.executable) -> list[Path]:
    """Write the ament index entry, the package's share files and the node executables into ``prefix``."""
    prefix = Path(prefix)
    written = []
    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
    share, lib = prefix / "share" / PACKAGE, prefix / "lib" / PACKAGE
    for folder in (marker.parent, share / "launch", share / "config", lib):
        folder.mkdir(parents=True, exist_ok=True)
    marker.write_text("")
    written.append(marker)
    for source, target in ((ROOT / "package.xml", share / "package.xml"),
                           (ROOT / "launch_scripts" / "amfea.launch.py", share / "launch" / "amfea.launch.py"),
                           (ROOT / PACKAGE / "config" / "amfea.yaml", share / "config" / "amfea.yaml")):
        shutil.copyfile(source, target)
        written.append(target)
    for node in NODES:
        exe = lib / node
        exe.write_text(f"#!{python}\n# amfea_ros node launcher (python -m amfea_ros.tools.ament)\nimport sys\n\n"
                       f"from amfea_ros.nodes.{node} import main\n\nsys.exit(main())\n")
        exe.chmod(0o755)
        written.append(exe)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--prefix", default=sys.prefix, help="install prefix (default: the active environment)")
    args = parser.parse_args(argv)
    written = register(args.prefix)
    print(f"{PACKAGE} registered in {args.prefix} ({len(written)} files); put it on AMENT_PREFIX_PATH for ros2 run")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
