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

# Panoptic tracking (issue 9): Modal- vs Amodal-MaskProp on a sample directory.
#   make track DATA=out/samples [TRACK_OUT=out/track.json] [TRACK_ARGS="--degrade --seed 0"]
TRACK_OUT ?= out/track.json
TRACK_ARGS ?=
.PHONY: track track-data track-demo
track-data:
	@test -n "$(DATA)" || { echo "usage: make track DATA=SAMPLE_DIR [TRACK_OUT=...] [TRACK_ARGS=...]" >&2; exit 2; }

track: track-data $(STAMP)
	$(PY) -m asdflow_gt.cli track $(DATA) --out $(TRACK_OUT) $(TRACK_ARGS)

track-demo: $(STAMP)
	$(PY) examples/panoptic_tracking.py out/tracking --size 320x240 --seeds 0,1,2,3,4
