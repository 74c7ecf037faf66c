# flm: one entry point for a fresh machine. `make demo` and `make test` create .venv when it is
# missing; nothing outside this folder is installed or needed.
SHELL := /bin/bash
.DEFAULT_GOAL := help

VENV ?= .venv
# Python 3.11 or 3.12: the ROS 2 Jazzy wheels exist for these two only.
PYTHON ?= $(shell command -v python3.11 || command -v python3.12)
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.flm-installed
# the twin's numba kernels compiled into their on-disk cache (flm_sim/physics/kernel_cache.py)
COMPILED := $(VENV)/.flm-compiled
KERNELS := src/flm_sim/flm_sim/physics/chain_kernels.py src/flm_sim/flm_sim/physics/chain.py
N ?= 5
LOAD ?= 1
# the suite on both cores: its cross-process tests wait on DDS and on real time more than they
# compute, so a third worker fills the others' waits (the first phase took 165 s with three
# workers and 207 s with two, the CPU busy 57 % of the time with two). `loadgroup` with the
# groups conftest.py gives: one worker per test file (a file's module fixtures and its order),
# and the tests marked `alone` (the emulated rig's processes in real time, at SCHED_FIFO) one
# after another on one worker, beside the rest instead of after it (they wait on real time: 61 s
# of CPU in their 107 s). xdist hands out the units with the most tests first (its
# loadscope reorder): the unit tests, then the real-time group beside them; run first, beside
# the suite's heaviest files, the real-time tests were starved (the suite 6-7 min, 2-4 failing).
PARALLEL ?= -n 3 --dist loadgroup
PACKAGES := src/flm_common src/flm_driver src/flm_sensors src/flm_sim src/flm_analysis \
	src/flm_bringup
OUT ?= out

.PHONY: help env demo test test-repeat drill fuzz lint bench clean

help:
	@echo "make demo   - create .venv if needed, run the main job on the twin (results in $(OUT)/)"
	@echo "make test   - create .venv if needed, run every test"
	@echo "make test-repeat N=5 LOAD=1 - the whole suite N times beside LOAD CPU-bound processes"
	@echo "make drill  - the fault drill: every fault of the README's fault tables, injected"
	@echo "make fuzz   - the fuzz tests at 20 times their make-test size"
	@echo "make lint   - ruff and mypy"
	@echo "make bench  - benchmarks/ (figures for docs/performance.md)"

$(STAMP): requirements.txt constraints.txt $(addsuffix /setup.py,$(PACKAGES))
	@test -n "$(PYTHON)" || { echo "error: Python 3.11 or 3.12 is needed (python3.11 or python3.12 on PATH)" >&2; exit 1; }
	@test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	@# the kernels' compile (the longest job: 40-45 s here) needs only numpy, scipy (numba's
	@# LAPACK), numba and PyYAML, and reads the sources in place (numba caches beside them,
	@# wherever they are imported from): it starts once those four are in, and the rest of the
	@# requirements, the editable installs and the bytecode pip did not write come meanwhile on
	@# the other core (make env on a fresh clone: 66 s, was 90-107)
	$(VPY) -m pip install --quiet --disable-pip-version-check --no-compile -c constraints.txt \
		numpy scipy numba PyYAML
	@PYTHONPATH=src/flm_sim:src/flm_common $(VPY) -m flm_sim.physics.kernel_cache & kernels=$$!; \
	$(VPY) -m pip install --quiet --disable-pip-version-check --no-compile -c constraints.txt \
		-r requirements.txt && \
	$(VPY) -m pip install --quiet --disable-pip-version-check --no-deps \
		$(addprefix -e ,$(PACKAGES)); status=$$?; \
	$(VPY) -m compileall -q -j 1 $(VENV)/lib > /dev/null; \
	wait $$kernels || status=1; exit $$status
	@touch $@ $(COMPILED)

# the kernels again when they changed since the install
$(COMPILED): $(STAMP) $(KERNELS)
	$(VPY) -m flm_sim.physics.kernel_cache
	@touch $@

env: $(STAMP) $(COMPILED)

demo: env
	$(VENV)/bin/flm demo --out $(OUT)

test: env
	$(VPY) -m pytest $(PARALLEL)

test-repeat: env
	$(VPY) tests/repeat_suite.py --runs $(N) --load $(LOAD) -- $(PARALLEL)

drill: env
	$(VPY) -m pytest -m fault_drill

fuzz: env
	FLM_FUZZ_SCALE=20 $(VPY) -m pytest tests/test_fuzz.py

lint: env
	$(VENV)/bin/ruff check .
	$(VPY) -m mypy

bench: env
	$(VPY) benchmarks/run_all.py

clean:
	rm -rf $(VENV) $(OUT) build install log
