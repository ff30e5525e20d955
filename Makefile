# hl-tasks: the two commands a fresh machine needs are `make demo` and `make test`.
VENV := .venv
PY := $(VENV)/bin/python
DEMO_OUT ?= runs/demos/HLPlaceRoundBowl-v1-oracle

.PHONY: setup demo test test-fast lint format pictures clean

setup:
	bash scripts/setup.sh

## Set up, then collect a few oracle demos of the default task and write a preview (contact sheet + video).
demo: setup
	$(PY) -m hl_tasks.collect_demos --out $(DEMO_OUT) --resume
	$(PY) -m demos.export $(DEMO_OUT) --out $(DEMO_OUT)/preview
	$(PY) -m hl_tasks.render_tasks --out docs/images

## Set up, lint, then run the whole test suite (real simulator, real rendering).
test: setup lint
	$(PY) -m pytest -q

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: setup
	$(VENV)/bin/ruff check --fix .
	$(VENV)/bin/ruff format .

test-fast: setup
	$(PY) -m pytest -q -m "not slow"

pictures: setup
	$(PY) -m hl_tasks.render_tasks --out docs/images

clean:
	rm -rf runs .pytest_cache
