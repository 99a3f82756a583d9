# cuecast — every target creates the virtual environment when it is missing.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp

.PHONY: default setup demo test test-fast check bench models samples lint clean browser

default: test

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check --upgrade pip
	$(PY) -m pip install -q --disable-pip-version-check -e '.[dev]'
	@touch $@

setup: $(STAMP)

demo: $(STAMP)
	$(PY) -m cuecast.demo

test: $(STAMP) browser
	$(PY) -m pytest tests

# the developer's loop: the unit tests without those marked slow (a second or more each, or a
# heavy fixture: programmes made and encoded, the daemon, training); under 90 s on 2 cores
test-fast: $(STAMP)
	$(PY) -m pytest tests -m "not slow"

check: lint test-fast

# headless Chromium for the review page's browser test (Debian's chromium + chromium-driver);
# installed when missing and root, else the test skips saying so
browser:
	@test -x /usr/bin/chromium -a -x /usr/bin/chromedriver || \
	  { if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	      (apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium chromium-driver) || \
	        echo "make browser: could not install chromium; the browser test will skip"; \
	    else echo "make browser: not root (or no apt-get): install chromium and chromium-driver to run the browser test"; fi; }

bench: $(STAMP)
	$(PY) -m bench

models: $(STAMP)
	$(PY) -m lab.acoustic train
	$(PY) -m cuecast.cli models train
	$(PY) -m cuecast.cli synth build

samples: $(STAMP)
	$(PY) -m cuecast.cli samples

lint: $(STAMP)
	$(PY) -m ruff check codec encoder decoder cuecast bench lab tests

clean:
	rm -rf $(VENV) build dist *.egg-info out bench/results
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
