# femdem: the README's two commands (make demo, make test) do all set-up.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-all venv clean bench

$(STAMP): protocol/pyproject.toml rve-worker/pyproject.toml macro/pyproject.toml requirements-dev.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ./protocol -e ./rve-worker -e ./macro -r requirements-dev.txt
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/femdem run scenes/demo-two-scale.toml

test: $(STAMP)
	$(BIN)/python -m pytest -q tests

test-all: $(STAMP)
	$(BIN)/python -m pytest -q tests -m "slow or not slow"

clean:
	rm -rf $(VENV) out
