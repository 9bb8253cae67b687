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

# The browser test drives Debian's chromium with playwright-core (no browser download).
BROWSER_STAMP := tests/browser/node_modules/.installed
$(BROWSER_STAMP): tests/browser/package.json tests/browser/package-lock.json
	@if command -v npm >/dev/null 2>&1; then \
	  (cd tests/browser && npm ci --no-audit --no-fund --loglevel=error) && touch $(BROWSER_STAMP); \
	else echo "npm not found: the browser test will be skipped"; fi

test: $(STAMP) $(BROWSER_STAMP)
	$(BIN)/python -m pytest -q tests

test-all: $(STAMP) $(BROWSER_STAMP)
	$(BIN)/python -m pytest -q tests -m "slow or not slow"

clean:
	rm -rf $(VENV) out
