# Entry points on a fresh machine with only python3:
#   make demo   - create .venv if missing, install from the lock, run the main job (rendezvous demo)
#   make test   - create .venv if missing, install from the lock with the dev extras, lint and
#                 run the test suite on every core (one xdist worker more than the cores)
#   make test-quick - the inner loop (<= 90 s): the math, the command line's errors, the
#                 agents' logic, one spawned run (QUICK below)
#   make test-golden-older-cpu - the golden tests with numpy's AVX-512 kernels off and
#                 OpenBLAS held to Haswell (part of make test)
#   make lock   - refresh requirements.lock on purpose (newest releases pyproject.toml allows),
#                 reinstall from it and re-run the golden tests
#   make compose-demo - compose.yaml in containers (podman or docker): the keys, the router,
#                 the agents and the coordinator, each its own host, over mutual TLS; runs
#                 the online scheme once, copies its run folder to runs/compose-<time>/
#   make wheelhouse - every locked wheel and the project's own in build/wheelhouse (the
#                 image's build installs from it, offline), with the kernels compiled ahead
#                 of time that the image takes
# requirements.lock is the truth: every dependency, direct and transitive, at one exact version
# with its hashes, compiled by uv for CPython 3.11 on Linux x86_64. The project itself is
# installed on top of it with --no-deps, so nothing unlocked can slip in.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
LOCK := requirements.lock
PIP_VERSION := 26.3.1
# the suite's workers (pytest-xdist): one more than the cores this process may run on — about
# a fifth of the suite's worker time waits on real time (wall-clock runs, ROS 2 robots), which
# the extra worker overlaps. Fresh clone, 2 cores, quiet: 2 workers 14:40, 3 workers 11:37
# (CPU 1416 s against 1215 s, the second with two test fixes; before the bytecode fix a third
# worker cost more than it gave). PYTEST_WORKERS=0 runs it in one process
PYTEST_WORKERS ?= $(shell $(PYTHON) -c "import os; print(len(os.sched_getaffinity(0)) + 1)")

# the golden tests' second pass: numpy's newest SIMD kernels switched off and OpenBLAS held to
# an older core, as on a CPU without them (tests/data/golden/README.md)
ifeq ($(shell uname -m),aarch64)
OLDER_DISPATCH := NPY_DISABLE_CPU_FEATURES="ASIMDHP ASIMDDP ASIMDFHM SVE" OPENBLAS_CORETYPE=ARMV8
else
OLDER_DISPATCH := NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL AVX512_SPR" OPENBLAS_CORETYPE=Haswell
endif

.PHONY: demo test test-quick test-golden-older-cpu lint lock clean compose-demo wheelhouse

$(BIN)/activate:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q pip==$(PIP_VERSION)

# uv (its locked, hashed wheel, installed by pip) installs the lock in seconds where pip takes
# two minutes; pip remains the fallback where uv cannot (the same hashes either way)
$(VENV)/.installed: pyproject.toml $(LOCK) | $(BIN)/activate
	@echo "make: installing the locked dependencies into $(VENV) (once) ..."
	awk '/^uv==/{p=1} p{print} p && !/\\$$/{exit}' $(LOCK) > $(VENV)/uv-requirement.txt
	$(BIN)/python -m pip install -q --require-hashes -r $(VENV)/uv-requirement.txt
	$(BIN)/uv pip install -q --require-hashes --compile-bytecode -r $(LOCK) --python $(BIN)/python \
		|| $(BIN)/python -m pip install -q --require-hashes -r $(LOCK)
	$(BIN)/python -m pip install -q --no-deps -e .
	touch $@

# every module compiled to bytecode once, before processes are spawned by the hundred: where
# PYTHONDONTWRITEBYTECODE is set (as on this project's CI machines) Python writes no .pyc and
# each process compiled ~700 modules from source again (1.4 s of a 3.3 s `rendezvous simulate`;
# uv installs the lock with --compile-bytecode for the same reason). Up-to-date files are skipped.
BYTECODE := $(BIN)/python -m compileall -q -j0 common agents coordinator tests

# the numba kernels compiled ahead of time into one extension module (common/compiled/aot.py),
# so a process that runs a scheme loads them in 0.05 s instead of importing numba (≈ 1 s);
# a no-op when current, the JIT kernels where no C compiler is at hand
KERNELS := $(BIN)/python -m common.compiled.aot_build

# the installed packages' bytecode, once per install (a venv made before uv compiled it, or by
# the pip fallback); compileall skips what is compiled already
$(VENV)/.bytecode: $(VENV)/.installed
	$(BIN)/python -m compileall -q -j0 $$($(BIN)/python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])") >/dev/null 2>&1 || true
	touch $@

demo: $(VENV)/.bytecode
	$(BYTECODE) >/dev/null
	$(KERNELS)
	$(BIN)/rendezvous demo

lint: $(VENV)/.installed
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint $(VENV)/.bytecode
	$(BYTECODE) >/dev/null
	$(KERNELS)
	$(BIN)/python -m pytest -n $(PYTEST_WORKERS)
	$(MAKE) --no-print-directory test-golden-older-cpu

# the inner loop: the math, the command line's errors, the agents' logic, one spawned run
QUICK := tests/test_model.py tests/test_control.py tests/test_objectives.py \
	tests/test_planners.py tests/test_task.py tests/test_estimation.py tests/test_faults.py \
	tests/test_agent_logic.py tests/test_cli.py tests/test_scenario.py tests/test_messages.py \
	"tests/test_distributed.py::test_lockstep_run_equals_simulate_bit_for_bit[online-extra1]"

test-quick: $(VENV)/.bytecode
	$(BYTECODE) >/dev/null
	$(KERNELS)
	$(BIN)/python -m pytest -n $(PYTEST_WORKERS) -p no:cacheprovider -q $(QUICK)

test-golden-older-cpu: $(VENV)/.installed
	$(OLDER_DISPATCH) $(BIN)/python -m pytest -n $(PYTEST_WORKERS) -p no:cacheprovider \
		tests/test_golden.py -k "not run-"

lock: | $(BIN)/activate
	$(BIN)/python -m pip install -q "$$(grep -m1 '^uv==' $(LOCK) || echo uv)"
	$(BIN)/uv pip compile pyproject.toml --extra dev --extra cluster --extra ros2 --python-version 3.11 \
		--generate-hashes --upgrade --quiet -o $(LOCK)
	$(BIN)/python -m pip install -q --require-hashes -r $(LOCK)
	$(BIN)/python -m pip install -q --no-deps -e .
	touch $(VENV)/.installed
	$(BIN)/python -m pytest -n $(PYTEST_WORKERS) tests/test_golden.py tests/test_physics.py

compose-demo: $(VENV)/.bytecode
	$(KERNELS)
	$(BIN)/python deploy/compose_demo.py

wheelhouse: $(VENV)/.installed
	$(KERNELS)
	$(BIN)/python deploy/compose_demo.py --wheelhouse

clean:
	rm -rf $(VENV) runs build .pytest_cache
