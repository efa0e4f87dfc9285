# Two commands do all the set-up on a fresh machine (Python 3.11 + the package registries):
#   make demo   create/reuse .venv, install pinned wheels, build the messages, run the main job
#   make test   the same set-up, then lint, types and the whole test suite
# Each step leaves a stamp in .venv, so a second run skips what is already done.

PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip --disable-pip-version-check
OUT    ?= out

DEPS_STAMP := $(VENV)/.stamp-deps
MSGS_STAMP := $(VENV)/.stamp-msgs
PKG_STAMP  := $(VENV)/.stamp-pkg
MSG_SRCS   := $(wildcard msg_defs/msg/*.msg) msg_defs/CMakeLists.txt msg_defs/package.xml msg_defs/setup.py \
              msg_defs/interface_wheel.py msg_defs/wheel_includes.cmake
TF2_SRCS   := $(wildcard msg_defs/tf2_msgs/msg/*.msg) msg_defs/tf2_msgs/CMakeLists.txt \
              msg_defs/tf2_msgs/package.xml msg_defs/tf2_msgs/setup.py msg_defs/interface_wheel.py
TF2_STAMP  := $(VENV)/.stamp-tf2-msgs
# upstream's jazzy launch, launch_ros and composition_interfaces (the wheels have none), for the
# tests that run the launch file with the real launch system; without them those tests skip.
# lark (1.x) again over the `lark` module that the wheels' lark-parser 0.12 also writes
VENDOR     ?= $(firstword $(wildcard $(CURDIR)/../shared/vendor $(CURDIR)/../../shared/vendor))
LAUNCH_STAMP := $(VENV)/.stamp-launch
JS_DIR     := $(VENV)/opcua_js
JS_STAMP   := $(JS_DIR)/.stamp

.PHONY: help setup demo test lint typecheck unit bench clean distclean lock

help:
	@echo "make demo       set up .venv, run the main job on the sample bags (out/report.md)"
	@echo "make test       set up, then ruff, mypy and the whole test suite"
	@echo "make unit       the pure core's tests (pytest -m 'not slow'), seconds"
	@echo "make lint       ruff and mypy"
	@echo "make bench      the benchmarks (ratios measured in one run)"
	@echo "make lock       re-pin requirements.lock from requirements.in"
	@echo "make clean / distclean   build outputs / also the venv"

setup: $(PKG_STAMP)

$(PY):
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found (Python 3.11 is required: pybullet has no wheels for 3.12+)"; exit 2; }
	$(PYTHON) -m venv $(VENV)

$(DEPS_STAMP): requirements.lock | $(PY)
	$(PIP) install -q -r requirements.lock
	@touch $@

$(MSGS_STAMP): $(DEPS_STAMP) $(MSG_SRCS)
	rm -rf msg_defs/build
	$(PIP) install -q --no-build-isolation --no-deps --force-reinstall ./msg_defs
	@touch $@

# the PyPI wheels have no tf2_msgs: its TFMessage (for /tf), built the same way
$(TF2_STAMP): $(DEPS_STAMP) $(TF2_SRCS)
	rm -rf msg_defs/tf2_msgs/build
	$(PIP) install -q --no-build-isolation --no-deps --force-reinstall ./msg_defs/tf2_msgs
	@touch $@

# (the editable install also compiles core/pour_kernel.c in place). The package's bytecode is
# compiled here once: with PYTHONDONTWRITEBYTECODE set (as on CI) no process would write it, and
# every node, CLI and test process compiled the package afresh (about 0.1 s of CPU each)
$(PKG_STAMP): $(MSGS_STAMP) $(TF2_STAMP) setup.py setup.cfg package.xml ladle_twin_ros/core/pour_kernel.c
	$(PIP) install -q --no-build-isolation --no-deps -e .
	$(PY) -m compileall -q ladle_twin_ros
	@touch $@

$(LAUNCH_STAMP): $(PKG_STAMP) msg_defs/composition_interfaces/CMakeLists.txt msg_defs/composition_interfaces/setup.py
	@if [ -n "$(VENDOR)" ] && [ -f "$(VENDOR)/ros2-launch-jazzy.tar.gz" ]; then \
	  rm -rf $(VENV)/vendor && mkdir -p $(VENV)/vendor && \
	  for a in launch launch_ros composition_interfaces; do tar xzf "$(VENDOR)/ros2-$$a-jazzy.tar.gz" -C $(VENV)/vendor; done && \
	  $(PIP) install -q --no-deps --force-reinstall "$$(grep '^lark==' requirements.lock)" && \
	  $(PIP) install -q --no-deps $(VENV)/vendor/launch/launch $(VENV)/vendor/launch_ros/launch_ros && \
	  rm -rf msg_defs/composition_interfaces/srv msg_defs/composition_interfaces/build && \
	  cp -r $(VENV)/vendor/rcl_interfaces/composition_interfaces/srv msg_defs/composition_interfaces/ && \
	  $(PIP) install -q --no-build-isolation --no-deps --force-reinstall ./msg_defs/composition_interfaces && touch $@; \
	else echo "no shared/vendor beside the checkout: the tests of the launch file will skip"; fi

# node-opcua, the OPC UA stack of another vendor the interop tests talk to (pinned by its lock);
# without npm those tests skip, saying why
$(JS_STAMP): test/opcua_js/package.json test/opcua_js/package-lock.json | $(PY)
	@if command -v npm >/dev/null; then \
	  mkdir -p $(JS_DIR) && cp test/opcua_js/package.json test/opcua_js/package-lock.json $(JS_DIR)/ && \
	  npm ci --prefix $(JS_DIR) --no-audit --no-fund --loglevel=error && touch $@; \
	else echo "npm not found: the node-opcua interop tests will skip"; fi

demo: $(PKG_STAMP)
	$(VENV)/bin/ladle-twin demo --out $(OUT)

lint: $(PKG_STAMP)
	$(VENV)/bin/ruff check ladle_twin_ros test bench tools launch setup.py msg_defs
	$(VENV)/bin/mypy

# three workers on two cores: the third takes up the time the tests paced by the wall clock (PLC
# simulator, HMI, replays by the clock) leave the CPU idle (docs/development.md)
test: $(LAUNCH_STAMP) lint $(JS_STAMP)
	$(VENV)/bin/python -m pytest -n 3 --dist worksteal

unit: $(PKG_STAMP)
	$(VENV)/bin/python -m pytest -m "not slow"

bench: $(PKG_STAMP)
	for b in bench/bench_*.py; do $(PY) $$b || exit 1; done

# Re-pin every dependency from requirements.in into requirements.lock.
lock:
	rm -rf .venv-lock && $(PYTHON) -m venv .venv-lock
	.venv-lock/bin/pip install -q -r requirements.in
	.venv-lock/bin/python tools/freeze_lock.py > requirements.lock
	rm -rf .venv-lock

clean:
	rm -rf msg_defs/build build *.egg-info $(OUT) .pytest_cache .mypy_cache .ruff_cache \
	  ladle_twin_ros/core/_pour_kernel*.so $(PKG_STAMP)
	find ladle_twin_ros -name __pycache__ -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
