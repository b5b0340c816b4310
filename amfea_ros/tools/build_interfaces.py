"""Build and install the ``amfea_msgs`` interface package into the active Python environment.

    python -m amfea_ros.tools.build_interfaces          # build msg_schemas/amfea_msgs into sys.prefix
    python -m amfea_ros.tools.build_interfaces --check  # exit 0 when amfea_msgs is importable

It also registers amfea_ros itself for ``ros2 run`` / ``ros2 launch`` (:mod:`amfea_ros.tools.ament`).

On a native ROS 2 Jazzy install, build the package with colcon instead (``colcon build --base-paths msg_schemas``) and
source the workspace; this module is then not needed.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from ..transport.messages import PACKAGE, available

SOURCE = Path(__file__).resolve().parents[2] / "msg_schemas" / PACKAGE


def build(source: Path = SOURCE, prefix: str = sys.prefix, verbose: bool = False) -> None:
    """Configure, build and install the interface package with CMake into ``prefix``."""
    if not (source / "package.xml").exists():
        raise FileNotFoundError(f"interface package sources not found at {source}")
    cmake = shutil.which("cmake")
    if cmake is None:
        raise RuntimeError("cmake (>= 3.16) is required to build the interfaces: apt-get install cmake")
    env = dict(os.environ, AMENT_PREFIX_PATH=prefix, CMAKE_PREFIX_PATH=prefix)
    out = None if verbose else subprocess.PIPE
    with tempfile.TemporaryDirectory(prefix="amfea_msgs_build_") as build_dir:
        steps = [
            [cmake, "-S", str(source), "-B", build_dir, f"-DCMAKE_PREFIX_PATH={prefix}",
             f"-DCMAKE_INSTALL_PREFIX={prefix}", f"-DPython3_EXECUTABLE={sys.executable}", "-DBUILD_TESTING=OFF"],
            [cmake, "--build", build_dir, "--parallel", str(os.cpu_count() or 1)],
            [cmake, "--install", build_dir],
        ]
        for cmd in steps:
            proc = subprocess.run(cmd, env=env, stdout=out, stderr=subprocess.STDOUT, text=True)
            if proc.returncode != 0:
                raise RuntimeError(f"{' '.join(cmd[:2])} failed ({proc.returncode}):\n{(proc.stdout or '')[-4000:]}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="only report whether amfea_msgs imports")
    parser.add_argument("--verbose", action="store_true")
    args = parser.parse_args(argv)
    if args.check:
        ok = available()
        print(f"{PACKAGE}: {'available' if ok else 'not built'}")
        return 0 if ok else 1
    build(verbose=args.verbose)
    # A fresh interpreter: the .pth bootstrapper of the ROS wheels sets the library path at start-up.
    check = subprocess.run([sys.executable, "-c", f"import {PACKAGE}.msg, {PACKAGE}.srv"], capture_output=True,
                           text=True)
    if check.returncode != 0:
        print(check.stderr, file=sys.stderr)
        return 1
    print(f"{PACKAGE} built and installed into {sys.prefix}")
    from .ament import register

    register(sys.prefix)  # and amfea_ros itself in the ament index, for ros2 run / ros2 launch
    print(f"amfea_ros registered for ros2 run / ros2 launch in {sys.prefix} (with AMENT_PREFIX_PATH={sys.prefix})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
