# Two set-up commands (see README):  `make demo`  and  `make test`;  `make lint` runs the static checks.
# Both create ./.venv on first use (idempotent) and install taskexp into it.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test test-all lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,lint]'
	touch $(STAMP)

## Main job on the embedded default: planar-arm entropy vs. Jacobian power, stored in results/taskexp.sqlite
demo: $(STAMP)
	$(BIN)/taskexp entropy --env planar-reach --power -2..2

## Default test run (slow tests deselected)
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 -m "not slow"

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -n 2

## Static checks (configured in pyproject.toml): ruff (style and likely bugs), then mypy (types)
lint: $(STAMP)
	$(BIN)/ruff check
	$(BIN)/mypy

bench: $(STAMP)
	for f in benchmarks/bench_*.py; do $(BIN)/python $$f; done

clean:
	rm -rf $(VENV) build *.egg-info
