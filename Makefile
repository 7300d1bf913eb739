# One entry point for set-up, tests, demo and benchmarks on a fresh machine.
PYTHON311 ?= python3.11
VENV      := .venv
PY        := $(VENV)/bin/python
STAMP     := $(VENV)/.installed-stamp

.PHONY: venv test test-unit lint demo bench soak clean arm

venv: $(STAMP)

$(STAMP): requirements.txt pyproject.toml
	@test -x $(PY) || $(PYTHON311) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install -q --disable-pip-version-check --no-deps -e .
	@touch $(STAMP)

# xdist workers: one more than the 2 cores CI has. Most of the suite waits on real-time virtual boards and
# pseudo-terminals (an idle 2-worker run kept 1.2 of 2 cores busy), so a third worker fills the gaps.
# --dist loadgroup: an xdist_group (and, via tests/conftest.py, a module sharing a module fixture) stays on
# one worker. SOFTHAND_TEST_TIMELINE=FILE + tools/test_timeline.py show where the time went.
TEST_WORKERS ?= 3

test: lint
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadgroup $(PYTEST_ARGS)

# ruff check + ruff format --check (config: pyproject.toml [tool.ruff]); part of make test, so CI lints every submission
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# The edit-run loop: the tests that mirror the source (tests/board, tests/shared: each module's checks on
# CPython and on the MicroPython VM) and the import-layer rules; no simulator, no pty: well under a minute.
test-unit: $(STAMP)
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadgroup tests/board tests/shared tests/test_layers.py tests/test_mirror.py $(PYTEST_ARGS)

demo: $(STAMP)
	$(VENV)/bin/softhand demo --out demo-out

# BENCH_ARGS: more tools/bench.py options, e.g. BENCH_ARGS="--compare before.json"
bench: $(STAMP)
	$(PY) tools/bench.py --out BENCHMARKS.md $(BENCH_ARGS)

# issue 7: 10,000 grasp/release cycles of the firmware on the VM (heap, step time, stuck states); ~1 h
soak: $(STAMP)
	$(PY) tools/soak.py --cycles 10000

# issue 13: MicroPython for QEMU's Cortex-M0 (ARMv6-M) with the firmware frozen in (cached in
# $SOFTHAND_ARM_CACHE or ~/.cache/softhand/arm, shared by every clone);
# MICROPY_SRC=checkout-or-tarball overrides ../shared/vendor/. tools/bench_arm.py measures on it.
arm:
	python3 tools/arm/build.py

clean:
	rm -rf $(VENV) demo-out bench-out .pytest_cache
