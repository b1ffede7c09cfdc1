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

# issue 4: pack, verify, export (all three formats) and draw the demo samples (run `make demo` first)
.PHONY: demo-data
demo-data: $(STAMP)
	rm -rf out/demo/data out/demo/export
	$(VENV)/bin/asdflow-gt pack out/demo/samples --out out/demo/data --shard-size 1MB
	$(VENV)/bin/asdflow-gt verify out/demo/data
	$(VENV)/bin/asdflow-gt export out/demo/data --format kitti --out out/demo/export/kitti
	$(VENV)/bin/asdflow-gt export out/demo/data --format flo --out out/demo/export/flo
	$(VENV)/bin/asdflow-gt export out/demo/data --format asd --out out/demo/export/asd --missing-rgb grey
	$(VENV)/bin/asdflow-gt show out/demo/data analytic_0000/front/000000 --out out/demo/pictures/show_front_000000.png
