# scanvib: `make run` reproduces the paper, `make test` runs the test suite.
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.scanvib-installed
LINT_PATHS = src tests $(wildcard bench) examples docs

.PHONY: run test lint format bench targets docs mutation clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/scanvib paper --out results/paper

test: $(STAMP)
	$(VENV)/bin/ruff check $(LINT_PATHS)
	$(VENV)/bin/ruff format --check $(LINT_PATHS)
	$(VENV)/bin/lint-imports
	$(PY) -m pytest -q
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --quiet --site-dir $(VENV)/site-check

lint: $(STAMP)
	$(VENV)/bin/ruff check $(LINT_PATHS)
	$(VENV)/bin/ruff format --check $(LINT_PATHS)
	$(VENV)/bin/lint-imports

format: $(STAMP)
	$(VENV)/bin/ruff format $(LINT_PATHS)
	$(VENV)/bin/ruff check --fix $(LINT_PATHS)

bench: $(STAMP)
	$(PY) bench/run.py --quick
	$(PY) bench/export_c.py
	$(PY) bench/ui_latency.py

targets: $(STAMP)
	$(PY) bench/targets.py

docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --site-dir site

# A mutant of io/stale.py sends SIGHUP to its parent (os.kill(pid, 1)): mutmut runs with it ignored.
# Mutation testing (issue 15 point 7, issue 23), outside `make test`: mutmut 3 in a copy at
# $(MUTWORK) (never under src/), plain-Python kernels, one worker at low priority.
# `make mutation`: the 8 core modules -> bench/results/mutation.md. `make mutation ROOM=identify`
# (or a chunk, ROOM=sim:metrics,limit_cycle): every module of one room against its tests
# (tests/ROOM/) -> bench/results/mutation-ROOM.md. `python bench/mutation.py rooms` lists them.
# A room runs with numba on (JIT=on: its @njit kernels stay unmutated; see bench/mutation.py).
# KEEP=1 MUTANTS="name ..." re-judges survivors in the kept work folder against the current tests.
ROOM    ?=
KEEP    ?=
JIT     ?= $(if $(ROOM),on,off)
MUTWORK ?= /tmp/scanvib-mutation$(if $(ROOM),-$(firstword $(subst :, ,$(ROOM))))
MUTANTS ?=
mutation: $(STAMP)
	$(VENV)/bin/mutmut --version >/dev/null 2>&1 || $(PY) -m pip install --quiet 'mutmut>=3.10'
	$(if $(KEEP),$(PY) bench/mutation.py refresh --work $(MUTWORK),$(PY) bench/mutation.py \
		prepare --work $(MUTWORK) $(if $(ROOM),--room $(ROOM)) $(if $(filter on,$(JIT)),--jit))
	trap '' HUP; cd $(MUTWORK) && NUMBA_DISABLE_JIT=$(if $(filter on,$(JIT)),0,1) nice -n 15 $(abspath $(VENV))/bin/mutmut run --max-children 1 $(MUTANTS)
	$(PY) bench/mutation.py report --work $(MUTWORK) --out bench/results $(if $(ROOM),--room $(ROOM))

clean:
	rm -rf $(VENV) results site .pytest_cache .ruff_cache
