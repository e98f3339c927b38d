# The front door. Every target bootstraps the virtual environment from nothing.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
SCENARIO ?= sim/scenarios/paper1-case1.toml
RUN_DIR  := runs

.PHONY: demo test lint typecheck unit bench figures clean

$(STAMP): pyproject.toml railobs/pyproject.toml sim/pyproject.toml service/pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade "pip>=25.1"
	$(BIN)/python -m pip install --quiet -c constraints.txt --group dev \
		-e railobs -e sim -e service
	touch $(STAMP)

## demo: simulate the paper 1 scenario and write its figure (the gateway joins in a later issue)
demo: $(STAMP)
	mkdir -p $(RUN_DIR)
	$(BIN)/railobs-sim run $(SCENARIO) -o $(RUN_DIR)/demo.npz --plot $(RUN_DIR)/demo.png
	@echo "figure: $(RUN_DIR)/demo.png   run file: $(RUN_DIR)/demo.npz"

## test: lint, type-check and the whole test suite
test: lint typecheck
	$(BIN)/pytest

lint: $(STAMP)
	$(BIN)/ruff check railobs sim service tests bench
	$(BIN)/ruff format --check railobs sim service tests bench

typecheck: $(STAMP)
	$(BIN)/mypy

## bench: speed figures as ratios against a baseline measured in the same run
bench: $(STAMP)
	$(BIN)/python bench/sim_speed.py

## figures: regenerate the committed figures under docs/
figures: $(STAMP)
	$(BIN)/python docs/make_figures.py

clean:
	rm -rf $(VENV) $(RUN_DIR)
