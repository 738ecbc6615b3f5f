# ocmpc: every target bootstraps what it needs (.venv with pinned wheels, then colcon build).
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
SOURCES := $(shell find src -type f \( -name '*.py' -o -name package.xml -o -name setup.cfg \) -not -path '*/__pycache__/*')
WS := source ros_ws/install/setup.bash
export MUJOCO_GL := egl
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: all bootstrap build test demo bench-cell clean
all: test

bootstrap: $(VENV)/.installed
$(VENV)/.installed: requirements.txt constraints.txt
	@command -v $(PYTHON) >/dev/null || { echo "need $(PYTHON) (Python 3.11) on PATH" >&2; exit 1; }
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt -c constraints.txt
	@touch $@

build: ros_ws/install/.built
ros_ws/install/.built: $(VENV)/.installed $(SOURCES)
	cd ros_ws && ../$(VENV)/bin/colcon build --event-handlers console_stderr-
	@touch $@

test: build
	$(WS) && $(PY) -m pytest tests

demo: build
	$(WS) && scripts/ros2run ocmpc_sim_bridge demo --out out/demo

bench-cell: build
	$(WS) && scripts/ros2run ocmpc_sim_bridge bench_cell

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log out
