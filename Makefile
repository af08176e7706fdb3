# The README's two commands: `make fly` and `make test`. Each creates .venv when it is missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: fly test venv bench compare clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev,distributed]"
	touch $(STAMP)

venv: $(STAMP)

fly: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(PY) scripts/fly.py --tuner fuzzy

test: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(PY) -m pytest -q

bench: $(STAMP)
	$(PY) scripts/bench.py --json runs/bench.json

clean:
	rm -rf runs build *.egg-info
	find mjquad \( -name '*.nbi' -o -name '*.nbc' \) -delete  # numba caches
