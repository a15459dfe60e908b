# One-command set-up: each target creates .venv when it is missing and installs exactly the lock.
PY ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
LOCK := requirements/lock.txt
# pip-compile's flags: every runtime and test dependency, pinned, with hashes (docs/dependencies.md)
COMPILE_FLAGS := --quiet --generate-hashes --allow-unsafe --strip-extras --extra test \
	--no-emit-index-url --no-emit-find-links --output-file $(LOCK) pyproject.toml

.PHONY: demo test lint test-slow bench lock parity-mpe2 clean-venv

$(BIN)/macph: pyproject.toml $(LOCK)
	test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --require-hashes --no-deps -r $(LOCK)
	$(BIN)/pip install -q --no-deps --no-build-isolation -e .
	touch $(BIN)/macph

demo: $(BIN)/macph
	$(BIN)/macph demo --out runs/demo

test: lint $(BIN)/macph
	$(BIN)/python -m pytest

lint: $(BIN)/macph
	$(BIN)/ruff check macph tests bench
	$(BIN)/ruff format --check macph tests bench
	$(BIN)/mypy

test-slow: $(BIN)/macph
	$(BIN)/python -m pytest -m slow

bench: $(BIN)/macph
	$(BIN)/python bench/env_speed.py
	$(BIN)/python bench/update_speed.py

# Regenerate the lock from pyproject.toml's ranges (newest releases inside them), in its own venv.
lock:
	test -d .venv-lock || $(PY) -m venv .venv-lock
	.venv-lock/bin/pip install -q 'pip-tools>=7.4,<8'
	.venv-lock/bin/pip-compile --upgrade $(COMPILE_FLAGS)

# The mpe2 parity test against the older mpe2 release (1.1.1) in a venv of its own.
parity-mpe2: $(BIN)/macph
	test -d .venv-mpe2-1.1.1 || $(PY) -m venv .venv-mpe2-1.1.1
	.venv-mpe2-1.1.1/bin/pip install -q --require-hashes --no-deps -r $(LOCK)
	.venv-mpe2-1.1.1/bin/pip install -q --no-deps 'mpe2==1.1.1'
	.venv-mpe2-1.1.1/bin/pip install -q --no-deps --no-build-isolation -e .
	.venv-mpe2-1.1.1/bin/python -c "import importlib.metadata as m; print('mpe2', m.version('mpe2'))"
	.venv-mpe2-1.1.1/bin/python -m pytest -q -s tests/envs/test_parity_mpe2.py

clean-venv:
	rm -rf $(VENV)
