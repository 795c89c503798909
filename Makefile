# TeachingBot: every target sets up what it needs (virtual environment, character data) first.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DATA   := .cache/hanzi-writer-data-2.0.1.tgz
RUNS   ?= runs
JOBS   ?= 2
MODULE ?=

.PHONY: all setup data run test test-slow bench consistency mutate lint clean distclean

all: test

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

## setup also byte-compiles the package: pip does so for the dependencies, an editable install
## does not, and with PYTHONDONTWRITEBYTECODE set every `tb` call would compile it anew
setup: $(STAMP)
	@$(BIN)/python -m compileall -q teachingbot_cli

$(DATA): $(STAMP)
	$(BIN)/tb data fetch

data: $(DATA)

## run: a simulated study end to end (quick protocol, default participants), then its analysis
run: setup data
	$(BIN)/tb session run --protocol quick --participants participants --out $(RUNS) --jobs $(JOBS) --resume
	$(BIN)/tb analyze $(RUNS)/quick --out $(RUNS)/quick-analysis
	@echo "sessions: $(RUNS)/quick/<participant>/   analysis: $(RUNS)/quick-analysis/report.html"

## test: the test suite (slow checks excluded; `make test-slow` runs them), in $(JOBS) worker
## processes (tests sharing a study or a session stay on one: tests/conftest.py); then, alone,
## the checks against franka-sim, which keeps real time
test: setup data
	$(BIN)/python -m pytest -q -m "not slow and not realtime" -n $(JOBS) --dist loadgroup
	$(BIN)/python -m pytest -q -m "not slow and realtime"

test-slow: setup data
	$(BIN)/python -m pytest -q -m slow

## bench: one JSON document of benchmark figures on stdout (set-up messages go to stderr)
bench:
	@$(MAKE) --no-print-directory setup data 1>&2
	@$(BIN)/tb bench

## consistency: the sweep behind docs/consistency.md (~30 paper sessions' worth of CPU), then the page
consistency: setup data
	$(BIN)/tb sweep protocols/sweeps/consistency.toml --out $(RUNS)/consistency --jobs $(JOBS) --write-doc docs/consistency.md

## mutate: mutation testing (mutmut) of every configured module, or of MODULE=control/safety.py
## (docs/mutation.md); scores in out/mutation/scores.json. Not part of `make test`.
$(VENV)/.installed-mutate: pyproject.toml $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,mutate]'
	touch $@

mutate: $(VENV)/.installed-mutate data
	$(BIN)/python tools/mutate.py $(MODULE) --jobs $(JOBS)

lint: setup
	$(BIN)/ruff check teachingbot_cli tests tools

clean:
	rm -rf $(RUNS) .pytest_cache out/mutation

distclean: clean
	rm -rf $(VENV) .cache
