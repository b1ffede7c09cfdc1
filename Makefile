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

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test]"
	touch $(STAMP)

# The tests of the training loader and of RAFT's readers need torch (its CPU build, a 190 MB wheel,
# from the configured registries, else from PyTorch's own index):
# installed into the virtual environment by `make test`, not a dependency of the package.
TORCH_STAMP := $(VENV)/.torch
TORCH_VERSION ?= 2.13.0
$(TORCH_STAMP): $(STAMP)
	$(PY) -m pip install -q "torch==$(TORCH_VERSION)+cpu" || \
	  $(PY) -m pip install -q "torch==$(TORCH_VERSION)+cpu" --index-url https://download.pytorch.org/whl/cpu \
	    --extra-index-url https://pypi.org/simple
	touch $(TORCH_STAMP)

# Blender (issue 17): bpy 5.0.1 needs Python 3.11 and numpy < 2, so it gets an environment of its own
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

# the Blender example: a small animated street -> capture -> samples (out/blender)
blender-demo: $(STAMP) $(BLENDER_STAMP)
	$(BLENDER_VENV)/bin/python examples/blender_scene.py out/blender/street.blend
	$(PY) -m asdflow_gt.cli blender-capture out/blender/street.blend --out out/blender/capture
	$(PY) -m asdflow_gt.cli from-capture out/blender/capture --out out/blender/samples --direction both

test: $(STAMP) $(TORCH_STAMP) $(BLENDER_STAMP)
	$(PY) -m pytest

demo: $(STAMP)
	$(PY) -m asdflow_gt.demo --out out/demo

# writes out/bench/ (results.json and the table); `make bench-record` rewrites the tracked
# benchmarks/results.json and BENCHMARKS.md
bench: $(STAMP)
	$(PY) benchmarks/bench.py

# Blender: seconds per camera-frame of blender-capture and --renderer blender vs pyrender -> out/bench/blender.json
bench-blender: $(STAMP) $(BLENDER_STAMP)
	$(PY) benchmarks/blender_bench.py

bench-record: $(STAMP)
	$(PY) benchmarks/bench.py --record

clean:
	rm -rf out build .pytest_cache

# issue 5: regenerate a split (resumable: rerun after an interruption), all three paper splits,
# and the KITTI-comparison statistics of a built split.
split: $(STAMP)
	$(PY) -m asdflow_gt.cli build-split pipelines/splits/$(SPLIT).yaml --out $(DATA_ROOT)/$(SPLIT) --jobs $(JOBS)

splits: $(STAMP)
	for s in train val test; do $(MAKE) split SPLIT=$$s || exit 1; done

stats: $(STAMP)
	test -f $(DATA_ROOT)/$(SPLIT)/manifest.json || $(MAKE) split SPLIT=$(SPLIT)
	$(PY) -m asdflow_gt.cli stats $(DATA_ROOT)/$(SPLIT) $(if $(wildcard $(KITTI)/flow_occ),--kitti $(KITTI)) --out $(DATA_ROOT)/$(SPLIT)-stats --jobs $(JOBS)

# issue 19: the realism report: the town with the KITTI rig (front camera, 1242x375) against every KITTI
# ground-truth file in ../shared/external, beside KITTI 2015 vs 2012; table and plots in out/realism
EXTERNAL ?= ../shared/external
REALISM_SEQUENCES ?= 20
REALISM_FRAMES ?= 3
.PHONY: realism
realism: $(STAMP)
	$(PY) -m asdflow_gt.cli realism --external $(EXTERNAL) --out out/realism --sequences $(REALISM_SEQUENCES) \
		--frames $(REALISM_FRAMES) --jobs $(JOBS)

# issue 6: KITTI-comparison statistics of the demo samples, against the shared KITTI 2015 flow_occ
# files when they are there (beside the repository); the report goes to out/demo/stats.
KITTI ?= ../shared/external/kitti/KittiSceneFlow_kitti2015/training
.PHONY: stats-demo
stats-demo: $(STAMP)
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

# issue 4: pack, verify, export (all three formats) and draw the demo samples (runs `make demo` if needed)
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
