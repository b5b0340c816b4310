# Two commands from a fresh clone:
#
#   make demo                          # set up .venv (once), then the default bringup demo
#   make demo ARGS="--tasks MT50"      # any bringup flags
#   make test                          # set up .venv (once), then the test suite (what .ci/run runs)
#   make test PYTEST_ARGS="-k rmp -x"   # pytest's flags
#   make test-durations                # make test, then tests/durations.json rewritten (how xdist orders the files)
#   make test-fast                     # the unit tier only (no ROS graph, no Metaworld scene): for every edit
#   make serve RUN=runs/<run>          # serve a finished run's policies (bringup --serve)
#
# Every set-up step leaves a stamp in $(VENV)/.stamps and runs again only when what it depends on changed, so a
# second `make demo` starts the run within seconds. The steps are the README's manual set-up, in order.

PYTHON ?= python3
CMAKE ?= cmake
CC ?= cc
VENV ?= .venv
ARGS ?=
PYTEST_ARGS ?=
RUN ?=
TORCH ?= torch==2.13.0
EXTRAS ?= torch,ros,test,video
ROS2_TOOLS ?= ../shared/ros2-tools/install

PY := $(VENV)/bin/python
STAMPS := $(VENV)/.stamps
INTERFACE_SOURCES := $(shell find msg_schemas -type f 2>/dev/null)

.PHONY: demo test test-durations test-fast serve setup prerequisites clean-venv
.DEFAULT_GOAL := demo

# One line naming what to install, before a set-up step runs (nothing is checked when every step is done).
define check_prerequisites
@command -v $(PYTHON) >/dev/null 2>&1 || { echo "make: $(PYTHON) not found: install Python 3.11 or 3.12 (apt-get install python3 python3-venv)" >&2; exit 1; }
@$(PYTHON) -c 'import sys; sys.exit(0 if (3, 11) <= sys.version_info[:2] <= (3, 12) else 1)' 2>/dev/null || { echo "make: $(PYTHON) is not Python 3.11 or 3.12 ($$($(PYTHON) --version 2>&1 | head -n 1)): install one, or name it (make PYTHON=python3.11 ...)" >&2; exit 1; }
@$(PYTHON) -c 'import venv, ensurepip' 2>/dev/null || { echo "make: $(PYTHON) lacks venv/ensurepip: install python3-venv (apt-get install python3-venv)" >&2; exit 1; }
@command -v $(CMAKE) >/dev/null 2>&1 || { echo "make: $(CMAKE) not found: install CMake >= 3.16 (apt-get install cmake)" >&2; exit 1; }
@command -v $(CC) >/dev/null 2>&1 || { echo "make: no C compiler ($(CC)) found: install one (apt-get install build-essential)" >&2; exit 1; }
@$(PYTHON) -c 'import ctypes.util as u, sys; sys.exit(0 if u.find_library("EGL") or u.find_library("OSMesa") else 1)' 2>/dev/null || echo "make: optional, for videos only: no GL library for offscreen rendering (apt-get install libegl1 libgl1-mesa-dri, or libosmesa6)" >&2
endef

prerequisites:
	$(check_prerequisites)

$(PY):
	$(check_prerequisites)
	$(PYTHON) -m venv $(VENV)

# The CPU wheel of torch first: a bare torch requirement pulls a multi-GB CUDA build.
$(STAMPS)/torch: $(PY)
	$(check_prerequisites)
	$(PY) -m pip install -q $(TORCH)
	@mkdir -p $(STAMPS) && touch $@

$(STAMPS)/project: pyproject.toml $(STAMPS)/torch
	$(check_prerequisites)
	$(PY) -m pip install -q -e '.[$(EXTRAS)]'
	@touch $@

$(STAMPS)/interfaces: $(INTERFACE_SOURCES) $(STAMPS)/project
	$(check_prerequisites)
	$(PY) -m amfea_ros.tools.build_interfaces
	@touch $@

# The real ros2 CLI where ../shared/ros2-tools exists (a development checkout); a user's clone lacks it, and the
# tests that need it skip.
$(STAMPS)/ros2-tools: $(STAMPS)/interfaces
	@if [ -x $(ROS2_TOOLS) ]; then . $(VENV)/bin/activate && $(ROS2_TOOLS) && touch $@; \
	else echo "($(ROS2_TOOLS) absent: the tests that need the ros2 CLI skip)"; fi

setup: $(STAMPS)/interfaces

demo: setup
	$(PY) launch_scripts/bringup.py $(ARGS)

# The venv's bin first on PATH, as an activated venv has it: the ros2 CLI tests find `ros2` there.
# Three pytest workers (pytest-xdist), each taking whole test files (a file's module fixtures run once): every ROS
# test owns its domain id, so files run side by side, and a third worker keeps 2 cores busy while ROS tests wait on
# discovery and deadlines; TEST_WORKERS=0 runs the suite in one process.
TEST_WORKERS ?= 3
test: setup $(STAMPS)/ros2-tools
	PATH="$(abspath $(VENV))/bin:$$PATH" VIRTUAL_ENV="$(abspath $(VENV))" $(PY) -m pytest -q \
		$(if $(filter-out 0,$(TEST_WORKERS)),-n $(TEST_WORKERS) --dist loadfile) $(PYTEST_ARGS)

# tests/durations.json, the seconds per test file that order the files for pytest-xdist (longest first): rewritten
# by a whole run that passes; run it again after adding a long test file.
test-durations:
	AMFEA_TEST_DURATIONS=1 $(MAKE) test

# The unit tier (tests/tiers.py): tests that use neither ROS nor Metaworld, guarded so that one that does fails.
test-fast: setup
	AMFEA_UNIT_ONLY=1 $(PY) -m pytest -q -m unit $(PYTEST_ARGS)

serve: setup
	@[ -n "$(RUN)" ] || { echo "make serve: name the run, e.g. make serve RUN=runs/latest" >&2; exit 2; }
	$(PY) launch_scripts/bringup.py --serve $(RUN) $(ARGS)

clean-venv:
	rm -rf $(VENV)
