# cuecast — every target creates the virtual environment when it is missing.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp

.PHONY: default setup demo test bench models samples lint clean

default: test

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check --upgrade pip
	$(PY) -m pip install -q --disable-pip-version-check -e '.[dev]'
	@touch $@

setup: $(STAMP)

demo: $(STAMP)
	$(PY) -m cuecast.demo

test: $(STAMP)
	$(PY) -m pytest tests

bench: $(STAMP)
	$(PY) -m bench

models: $(STAMP)
	$(PY) -m cuecast.cli models train

samples: $(STAMP)
	$(PY) -m cuecast.cli samples

lint: $(STAMP)
	$(PY) -m compileall -q codec encoder decoder cuecast bench tests

clean:
	rm -rf $(VENV) build dist *.egg-info out bench/results
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
