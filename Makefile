# One-command set-up: each target creates .venv when it is missing.
PY ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test test-slow bench clean-venv

$(BIN)/macph: pyproject.toml
	test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[test]'
	touch $(BIN)/macph

demo: $(BIN)/macph
	$(BIN)/macph demo --out runs/demo

test: $(BIN)/macph
	$(BIN)/python -m pytest

test-slow: $(BIN)/macph
	$(BIN)/python -m pytest -m slow

bench: $(BIN)/macph
	$(BIN)/python bench/env_speed.py
	$(BIN)/python bench/update_speed.py

clean-venv:
	rm -rf $(VENV)
