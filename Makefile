# asdflow-gt: every target sets up the virtual environment it needs.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export PYOPENGL_PLATFORM ?= egl
SPLIT ?= mini

.PHONY: venv test demo bench split splits stats clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test]"
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest

demo: $(STAMP)
	$(PY) -m asdflow_gt.demo --out out/demo

clean:
	rm -rf out build .pytest_cache

# render-sequence (issue 3): one procedural town sequence, e.g. `make render SEED=7 RES=960x540`
SEED ?= 0
FRAMES ?= 10
RES ?= 480x270
.PHONY: render demo-analytic
render: $(STAMP)
	$(PY) -m asdflow_gt.cli render-sequence --seed $(SEED) --frames $(FRAMES) --resolution $(RES) \
		--out out/render --capture-dir out/render-capture/town_$(SEED) --compare-full-frame

demo-analytic: $(STAMP)
	$(PY) -m asdflow_gt.demo --analytic --out out/demo-analytic
