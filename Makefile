# asdflow-gt: every target sets up the virtual environment it needs.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export PYOPENGL_PLATFORM ?= egl
SPLIT ?= mini

.PHONY: venv test demo bench bench-record split splits stats clean blender blender-demo bench-blender
JOBS ?= 2
DATA_ROOT ?= data

# .venv with the package and every extra (what the tests need); a target installs only what it needs
venv: $(VENV)/.extra-test

# the core install: renders captures and writes, reads and checks samples
$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e .
	touch $(STAMP)

# an extra of the package (pyproject.toml): plots (matplotlib), dask (dask.distributed), torch (its CPU
# build, a 190 MB wheel), test (the other three, pytest, pytest-xdist, hypothesis, psutil, ruff, Pillow, networkx)
$(VENV)/.extra-%: $(STAMP) pyproject.toml
	$(PY) -m pip install -q -e ".[$*]"
	touch $@

# the test extra holds the other three: they are installed with it
$(VENV)/.extra-test: $(STAMP) pyproject.toml
	$(PY) -m pip install -q -e ".[test]"
	touch $@ $(VENV)/.extra-plots $(VENV)/.extra-dask $(VENV)/.extra-torch

# Blender: bpy 5.0.1 needs Python 3.11 and numpy < 2, so it gets an environment of its own
# (a 374 MB wheel, about 1 GB installed); the package finds it at .venv-blender (or $$ASDFLOW_BLENDER_PYTHON).
BLENDER_PYTHON ?= python3.11
BLENDER_VENV := .venv-blender
BLENDER_STAMP := $(BLENDER_VENV)/.installed
BPY_VERSION ?= 5.0.1

blender: $(BLENDER_STAMP)

$(BLENDER_STAMP):
	test -x $(BLENDER_VENV)/bin/python || $(BLENDER_PYTHON) -m venv $(BLENDER_VENV)
	$(BLENDER_VENV)/bin/python -m pip install -q --upgrade pip
	$(BLENDER_VENV)/bin/python -m pip install -q "bpy==$(BPY_VERSION)" "numpy>=1.26,<2"
	$(BLENDER_VENV)/bin/python -c "import bpy; print('bpy', bpy.app.version_string)"
	touch $(BLENDER_STAMP)

# the Blender example: a small animated street -> capture -> samples (out/blender);
# BLENDER_DEMO_ARGS go to blender-capture, e.g. "--resolution 64x48 --samples 1 --frames 1:2"
BLENDER_DEMO_ARGS ?=
blender-demo: $(STAMP) $(BLENDER_STAMP)
	$(BLENDER_VENV)/bin/python examples/blender_scene.py out/blender/street.blend
	$(PY) -m asdflow_gt.cli blender-capture out/blender/street.blend --out out/blender/capture $(BLENDER_DEMO_ARGS)
	$(PY) -m asdflow_gt.cli from-capture out/blender/capture --out out/blender/samples --direction both

# ruff, then the tests on 2 workers; --dist loadfile keeps each test file on one worker, so that its
# module-scoped fixtures (rendered towns, written data sets) are built once
PYTEST_WORKERS ?= 2
test: $(VENV)/.extra-test $(BLENDER_STAMP)
	$(PY) -m ruff check asdflow_gt tests benchmarks examples tools
	$(PY) -m pytest -n $(PYTEST_WORKERS) --dist loadfile

demo: $(STAMP)
	$(PY) -m asdflow_gt.demo --out out/demo

# BENCH_ARGS: --quick (fewer repeats), --smallest (a check that it runs), --only STAGES, --out FILE
BENCH_ARGS ?=
# writes out/bench/ (results.json and the table); `make bench-record` rewrites the tracked
# benchmarks/results.json and BENCHMARKS.md
bench: $(STAMP)
	$(PY) benchmarks/bench.py $(BENCH_ARGS)

# Blender: seconds per camera-frame of blender-capture and --renderer blender vs pyrender -> out/bench/blender.json
bench-blender: $(STAMP) $(BLENDER_STAMP)
	$(PY) benchmarks/blender_bench.py

bench-record: $(STAMP)
	$(PY) benchmarks/bench.py --record

clean:
	rm -rf out build .pytest_cache

# regenerate a split (resumable: rerun after an interruption), all three paper splits,
# and the KITTI-comparison statistics of a built split.
split: $(STAMP)
	$(PY) -m asdflow_gt.cli build-split pipelines/splits/$(SPLIT).yaml --out $(DATA_ROOT)/$(SPLIT) --jobs $(JOBS)

SPLITS ?= train val test
splits: $(STAMP)
	for s in $(SPLITS); do $(MAKE) split SPLIT=$$s || exit 1; done

stats: $(VENV)/.extra-plots
	test -f $(DATA_ROOT)/$(SPLIT)/manifest.json || $(MAKE) split SPLIT=$(SPLIT)
	$(PY) -m asdflow_gt.cli stats $(DATA_ROOT)/$(SPLIT) $(if $(wildcard $(KITTI)/flow_occ),--kitti $(KITTI)) --out $(DATA_ROOT)/$(SPLIT)-stats --jobs $(JOBS)

# the realism report: the town with the KITTI rig (front camera, 1242x375) against every KITTI
# ground-truth file in ../shared/external, beside KITTI 2015 vs 2012 (sensor-matched: where KITTI's lidar
# could measure; and dense), and its first frames' RGB against KITTI's pictures; tables and plots in out/realism
EXTERNAL ?= ../shared/external
REALISM_SEEDS ?= 0:20
REALISM_FRAMES ?= 3
REALISM_IMAGES ?= --images
.PHONY: realism
realism: $(VENV)/.extra-plots
	$(PY) -m asdflow_gt.cli realism --external $(EXTERNAL) --out out/realism --seeds $(REALISM_SEEDS) \
		--frames $(REALISM_FRAMES) $(REALISM_IMAGES) --jobs $(JOBS)

# KITTI-comparison statistics of the demo samples, against the shared KITTI 2015 flow_occ
# files when they are there (beside the repository); the report goes to out/demo/stats.
KITTI ?= ../shared/external/kitti/KittiSceneFlow_kitti2015/training
.PHONY: stats-demo
stats-demo: $(VENV)/.extra-plots
	test -d out/demo/samples || $(MAKE) demo
	$(PY) -m asdflow_gt.cli stats out/demo/samples $(if $(wildcard $(KITTI)/flow_occ),--kitti $(KITTI)) --out out/demo/stats

# Both non-learned baselines (ground-truth masks) on DATA, scored by `evaluate` (reference protocol):
# predictions in $(BASELINES_OUT)/{mean,near-boundary}/, reports in $(BASELINES_OUT)/{method}.json
BASELINES_OUT ?= out/baselines
.PHONY: baselines
baselines: $(STAMP)
	@test -n "$(DATA)" || { echo "usage: make baselines DATA=<sample directory or shards> [BASELINES_OUT=out/baselines]" >&2; exit 2; }
	@for m in mean near-boundary; do \
	  $(PY) -m asdflow_gt.cli baseline $$m --data "$(DATA)" --out "$(BASELINES_OUT)/$$m" && \
	  $(PY) -m asdflow_gt.cli evaluate --gt "$(DATA)" --pred "$(BASELINES_OUT)/$$m" --out "$(BASELINES_OUT)/$$m.json" || exit 1; \
	done

# Panoptic tracking: Modal- vs Amodal-MaskProp on a sample directory.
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

# pack, verify, export (all three formats) and draw the demo samples (runs `make demo` if needed)
.PHONY: demo-data
demo-data: $(STAMP)
	test -d out/demo/samples || $(MAKE) demo
	rm -rf out/demo/data out/demo/export
	$(VENV)/bin/asdflow-gt pack out/demo/samples --out out/demo/data --shard-size 1MB
	$(VENV)/bin/asdflow-gt verify out/demo/data
	$(VENV)/bin/asdflow-gt export out/demo/data --format kitti --out out/demo/export/kitti
	$(VENV)/bin/asdflow-gt export out/demo/data --format sintel --out out/demo/export/sintel
	$(VENV)/bin/asdflow-gt export out/demo/data --format flo --out out/demo/export/flo
	$(VENV)/bin/asdflow-gt export out/demo/data --format asd --out out/demo/export/asd
	$(VENV)/bin/asdflow-gt show out/demo/data town_0000/front/000000 --out out/demo/pictures/show_front_000000.png

# render-sequence: one procedural town sequence, e.g. `make render SEED=7 RES=960x540`
SEED ?= 0
FRAMES ?= 10
RES ?= 480x270
.PHONY: render demo-analytic
render: $(STAMP)
	$(PY) -m asdflow_gt.cli render-sequence --seed $(SEED) --frames $(FRAMES) --resolution $(RES) \
		--out out/render --capture-dir out/render-capture/town_$(SEED) --compare-full-frame

demo-analytic: $(STAMP)
	$(PY) -m asdflow_gt.demo --analytic --out out/demo-analytic
