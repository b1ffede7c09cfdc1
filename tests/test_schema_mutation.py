"""Every documented key of every JSON file we read, mutated three ways, through every command that
reads the file: exit 2 (``verify``: 1, its problem line) and exactly one line naming the key.

The mutations come from the schemas themselves (:mod:`asdflow_gt.io.schemas`: ``CAPTURE_JSON``,
``POSES_JSON``, ``META_JSON``, ``MANIFEST_JSON``; ``SPLIT_YAML`` below; ``SCENE_YAML`` in
test_scene_mutation.py, with this generator), never from a hand-written list: per key a value
of the wrong type, the key left out (a required key: refused; an optional one: every command still
works), and a value out of its range or choices where it has one. Each mutation is written into a
copy of one tiny valid capture / sample directory / data set (the one file changed in place and
restored), so every command refuses it at the validation step, in milliseconds. The docs' key
tables are the schemas' (:func:`asdflow_gt.io.schemas.markdown_table`).
"""
from __future__ import annotations

import copy
import json
import re
import shutil
from pathlib import Path

import numpy as np
import OpenEXR
import pytest

from asdflow_gt.capture.reader import CAPTURE_JSON, POSES_JSON
from asdflow_gt.cli import main
from asdflow_gt.dataset.export import FORMATS
from asdflow_gt.dataset.manifest import MANIFEST_JSON
from asdflow_gt.eval.predictions import PREDICTION_CHANNELS
from asdflow_gt.io.schemas import (Any, Bool, Fields, Int, List, MapOf, Matrix, Nullable, Number, Str,
                                   markdown_table)
from asdflow_gt.render.scene import SCENE_YAML
from asdflow_gt.sample import META_JSON
from asdflow_gt.splits.config import SPLIT_FORMAT, SPLIT_YAML, load_split

ROOT = Path(__file__).resolve().parents[1]
DELETE = object()


# ----------------------------------------------------------------------------- the generator
def example(spec, everything=False):
    """A valid value of ``spec`` (where the file has none to mutate: an empty list, an absent key);
    ``everything``: with its optional keys too."""
    if isinstance(spec, Int):
        return spec.lo if spec.lo is not None else 0
    if isinstance(spec, Number):
        return 1.0
    if isinstance(spec, Str):
        if spec.choices:
            return spec.choices[0]
        return next(c for c in ("1", "shard-000000.tar", "0" * 64, "a") if not spec.pattern or re.fullmatch(spec.pattern, c))
    if isinstance(spec, Bool):
        return True
    if isinstance(spec, Matrix):
        return [[float(i == j) for j in range(spec.cols)] for i in range(spec.rows)]
    if isinstance(spec, List):
        return [example(spec.item, everything) for _ in range(spec.length or spec.min_len or everything)]
    if isinstance(spec, Fields):
        return {k: example(f.spec, everything) for k, f in spec.fields.items() if f.required or everything}
    if isinstance(spec, MapOf):
        return {spec.placeholder: example(spec.value, everything)} if everything else {}
    return None                                    # Any, Nullable


def bad_values(spec):
    """``(kind, value)``: a wrong type, and an out-of-range value where ``spec`` has a range."""
    if isinstance(spec, Nullable):
        yield from bad_values(spec.spec)
    elif isinstance(spec, Int):
        yield "wrong type", "wide"
        if spec.lo is not None or spec.hi is not None:
            yield "out of range", spec.lo - 1 if spec.lo is not None else spec.hi + 1
        if spec.hi is not None and spec.lo is not None:
            yield "out of range", spec.hi + 1
    elif isinstance(spec, Number):
        yield "wrong type", "ten"
        if spec.positive or spec.lo is not None:
            yield "out of range", 0 if spec.positive else spec.lo - 1
        if spec.hi is not None:
            yield "out of range", spec.hi + 1
    elif isinstance(spec, Str):
        yield "wrong type", 12345
        if spec.choices:
            yield "out of range", "no-such-choice"
        elif spec.pattern:
            yield "out of range", "not/valid!"
        elif spec.nonempty:
            yield "out of range", ""
    elif isinstance(spec, Bool):
        yield "wrong type", "yes"
    elif isinstance(spec, Matrix):
        yield "wrong type", "eye"
        yield "out of range", [[1.0, 0.0], [0.0, 1.0]]
        if spec.limit is not None:           # one finite number beyond the matrix's bound
            yield "out of range", [[10.0 * spec.limit] + [0.0] * (spec.cols - 1)] + example(spec)[1:]
    elif isinstance(spec, List):
        yield "wrong type", "all"
        if spec.length is not None:
            yield "out of range", [example(spec.item)] * (spec.length + 1)
        elif spec.min_len:
            yield "out of range", []
    elif isinstance(spec, Fields):
        yield "wrong type", "x"
    elif isinstance(spec, MapOf):
        yield "wrong type", "x"
        if spec.min_len:
            yield "out of range", {}


def mutations(spec, value, key="", get=lambda d: d):
    """``(key, kind, mutate)`` for every key below ``spec``; ``value`` is the file's value at
    ``get`` (None where the location is made from :func:`example`); ``mutate(doc)`` changes a copy."""
    if isinstance(spec, Nullable):
        spec = spec.spec
    if isinstance(spec, Fields):
        for name, f in spec.fields.items():
            sub = f"{key}.{name}" if key else name
            present = isinstance(value, dict) and name in value

            def parent(d, get=get):
                return get(d)

            def put(d, v, name=name, parent=parent):
                if v is DELETE:
                    parent(d).pop(name, None)
                else:
                    parent(d)[name] = v
            if f.required:
                yield sub, "missing", lambda d, put=put: put(d, DELETE)
            elif present:
                yield sub, "absent", lambda d, put=put: put(d, DELETE)
            for kind, bad in bad_values(f.spec):
                yield sub, kind, lambda d, put=put, bad=bad: put(d, bad)
            inner = f.spec.spec if isinstance(f.spec, Nullable) else f.spec
            child = value[name] if present else None
            if child is None:
                child = example(inner)

                def here(d, name=name, parent=parent, child=child):
                    return parent(d).setdefault(name, copy.deepcopy(child)) if parent(d).get(name) is None \
                        else parent(d)[name]
            else:
                def here(d, name=name, parent=parent):
                    return parent(d)[name]
            yield from mutations(inner, child, sub, here)
    elif isinstance(spec, List) and not isinstance(spec.item, (Any, Matrix)):
        item = value[0] if value else example(spec.item)

        def first(d, get=get, item=item):
            lst = get(d)
            if not lst:
                lst.append(copy.deepcopy(item))
            return lst

        def put_item(d, v, first=first):
            first(d)[0] = v
        for kind, bad in bad_values(spec.item):
            yield f"{key}[0]", kind, lambda d, put_item=put_item, bad=bad: put_item(d, bad)
        yield from mutations(spec.item, item, f"{key}[0]", lambda d, first=first: first(d)[0])
    elif isinstance(spec, MapOf):
        name = next(iter(value)) if value else "1"
        entry = value[name] if value else example(spec.value)

        def owner(d, get=get, name=name, entry=entry):
            m = get(d)
            m.setdefault(name, copy.deepcopy(entry))
            return m
        if spec.name.pattern:
            yield f"{key}.not/valid!", "out of range", \
                lambda d, owner=owner, name=name: owner(d).__setitem__("not/valid!", copy.deepcopy(owner(d)[name]))
        for kind, bad in bad_values(spec.value):
            yield f"{key}.{name}", kind, lambda d, owner=owner, name=name, bad=bad: owner(d).__setitem__(name, bad)
        yield from mutations(spec.value, entry, f"{key}.{name}", lambda d, owner=owner, name=name: owner(d)[name])


def strip_optional(spec, value):
    """``value`` with every optional key left out, everywhere (all at once)."""
    if isinstance(spec, Nullable):
        spec = spec.spec
    if isinstance(spec, Fields) and isinstance(value, dict):
        return {k: strip_optional(spec.fields[k].spec, v) if k in spec.fields else v for k, v in value.items()
                if k not in spec.fields or spec.fields[k].required}
    if isinstance(spec, List) and isinstance(value, list):
        return [strip_optional(spec.item, v) for v in value]
    if isinstance(spec, MapOf) and isinstance(value, dict):
        return {k: strip_optional(spec.value, v) for k, v in value.items()}
    return value


def _same(documented: str, key: str) -> bool:
    """A key as the schema writes it (``cameras.{camera}.K``) and one of a file (``cameras.front.K``)."""
    return re.fullmatch(re.sub(r"\\\{[a-z_]+\\\}", r"[^.]+", re.escape(documented)), key) is not None


def test_the_generator_covers_every_documented_key():
    from asdflow_gt.io.schemas import rows
    for schema in SCHEMAS.values():
        mutated = {k.replace("[0]", "[i]") for k, _, _ in mutations(schema, example(schema, True))}
        assert {k for k, *_ in rows(schema)} <= mutated


# ----------------------------------------------------------------------------- the inputs
@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A tiny capture, its samples, a data set of them and a copy to mutate of each."""
    from asdflow_gt.analytic import default_capture
    from asdflow_gt.capture import write_capture
    from asdflow_gt.dataset import iter_samples
    from asdflow_gt.dataset.shards import pack
    from asdflow_gt.eval.predictions import write_prediction
    from asdflow_gt.pipeline import run_capture
    root = tmp_path_factory.mktemp("mutation")
    capture = default_capture(32, 24, 2)
    cap = write_capture(capture, root / "capture")
    good = root / "good"
    run_capture(capture, good)
    samples = root / "samples"
    shutil.copytree(good, samples)
    data = root / "data"
    pack(good, data)
    key = sorted(str(p.relative_to(good))[: -len(".meta.json")] for p in good.rglob("*.meta.json"))[0]
    pred = root / "pred"
    for s in iter_samples(good):
        write_prediction(pred, s.key, full=s.flow("full"), flows={n: s.flow(n) for n in s.levels},
                         masks={n: s.layer(n)["mask"].astype(np.float32) for n in s.levels[1:]})
    return {"root": root, "capture": cap, "good": good, "samples": samples, "data": data, "key": key, "pred": pred}


def data_commands(w, data, out, key_arg):
    """Every command that reads a data set's samples (and so its meta.json, its manifest)."""
    o = str(out)
    cmds = [["verify", str(data)], ["show", *key_arg, "--out", o + ".png"],
            *[["export", str(data), "--format", f, "--out", o] for f in FORMATS],
            ["stats", str(data), "--out", o, "--jobs", "1"], ["evaluate", "--gt", str(data), "--pred", str(w["good"])],
            ["track", str(data), "--out", o + ".json"], ["baseline", "mean", "--data", str(data), "--out", o],
            ["pack", str(data), "--out", o]]
    return cmds


def files(w):
    """``{file: (path to mutate, schema, the commands that read it)}``."""
    out = w["root"] / "out"
    first = w["samples"] / f"{w['key']}.meta.json"
    frame0 = sorted((w["capture"] / "frames").iterdir())[0]
    return {
        "capture.json": (w["capture"] / "capture.json", CAPTURE_JSON,
                         [["check-capture", str(w["capture"])], ["from-capture", str(w["capture"]), "--out", str(out)]]),
        "poses.json": (frame0 / "poses.json", POSES_JSON,
                       [["check-capture", str(w["capture"])], ["from-capture", str(w["capture"]), "--out", str(out)]]),
        "meta.json": (first, META_JSON,
                      data_commands(w, w["samples"], out, [str(first).replace(".meta.json", ".flow.exr")])),
        "manifest.json": (w["data"] / "manifest.json", MANIFEST_JSON,
                          data_commands(w, w["data"], out, [str(w["data"]), w["key"]])),
    }


SCHEMAS = {"capture.json": CAPTURE_JSON, "poses.json": POSES_JSON, "meta.json": META_JSON,
           "manifest.json": MANIFEST_JSON}


def _cases():
    """``(file, kind, key)`` of every mutation, the keys as the schema writes them (``{camera}``)."""
    return [(name, kind, key) for name, schema in SCHEMAS.items()
            for key, kind, _ in mutations(schema, example(schema, True))]


def run(argv, capsys):
    try:
        rc = main(argv)
    except SystemExit as exc:                # click's own exit, should a command take that path
        rc = exc.code
    got = capsys.readouterr()
    return rc, got.out, got.err


def expect_refused(argv, rc, out, err, key):
    where = " ".join(argv[:2])
    assert "Traceback" not in err, (where, err)
    if argv[0] == "verify":                  # a data set that fails verification: exit 1, a BAD line
        assert rc == 1, (where, rc, out, err)
        assert any(line.startswith("BAD") and repr(key) in line for line in out.splitlines()), (where, key, out)
        return
    lines = err.strip().splitlines()
    assert rc == 2, (where, key, rc, err)
    assert len(lines) == 1, (where, err)
    assert repr(key) in lines[0], (where, key, lines[0])


def expect_taken(argv, rc, out, err):
    """The file is read without the optional key: the command works, or what stops it is not the
    file's schema (poses.json without ``objects`` leaves the objects' depth files unlisted: a rule
    of the capture, naming another file)."""
    assert "Traceback" not in err, (argv[:2], err)
    assert "cannot decode" not in out, (argv[:2], out)
    if rc != 0 and not (argv[0] == "verify" and rc == 1):
        lines = err.strip().splitlines()
        assert rc == 2 and len(lines) == 1 and "key '" not in lines[0], (argv[:2], rc, err)


@pytest.fixture(scope="module")
def mutated(world):
    """A function: ``(file, key, kind) -> (original text, mutated text, path, commands)``."""
    table = files(world)

    def make(name, key, kind):
        path, schema, commands = table[name]
        text = path.read_text()
        doc = json.loads(text)
        for k, kd, fn in mutations(schema, doc):
            if kd == kind and _same(key, k):
                bad = copy.deepcopy(doc)
                fn(bad)
                return text, json.dumps(bad), path, commands, k
        if kind == "absent":
            pytest.skip(f"{path.name} of the tiny data set has no {key} to leave out")
        pytest.fail(f"no mutation {kind} of {key} in {path}")
    return make


@pytest.mark.parametrize("name,kind,key", _cases(), ids=lambda x: str(x))
def test_mutation_is_one_line_naming_the_key(world, mutated, capsys, name, kind, key):
    text, bad, path, commands, real_key = mutated(name, key, kind)
    out = world["root"] / "out"
    if kind == "absent":       # every command with every optional key left out: the test below
        commands = [c for c in commands if c[0] in ("show", "check-capture")]
    path.write_text(bad)
    try:
        for argv in commands:
            rc, stdout, err = run(argv, capsys)
            if kind == "absent":
                expect_taken(argv, rc, stdout, err)
            else:
                expect_refused(argv, rc, stdout, err, real_key)
                assert not out.exists() and not Path(str(out) + ".png").exists(), argv
            for p in (out, Path(str(out) + ".png"), Path(str(out) + ".json")):
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
    finally:
        path.write_text(text)


@pytest.mark.parametrize("name", sorted(SCHEMAS))
def test_every_optional_key_left_out_at_once_still_works(world, capsys, name):
    path, schema, commands = files(world)[name]
    text = path.read_text()
    path.write_text(json.dumps(strip_optional(schema, json.loads(text))))
    out = world["root"] / "out"
    if name == "manifest.json":      # stats reads a data set as export and track do; its plots take 2 s
        commands = [c for c in commands if c[0] != "stats"]
    try:
        for argv in commands:
            rc, stdout, err = run(argv, capsys)
            expect_taken(argv, rc, stdout, err)
            for p in (out, Path(str(out) + ".png"), Path(str(out) + ".json")):
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
    finally:
        path.write_text(text)


# ----------------------------------------------------------------------------- the docs
DOC_TABLES = {"split files": ("docs/splits.md", SPLIT_YAML), "scene files": ("docs/rendering.md", SCENE_YAML),
              "capture.json": ("docs/capture-format.md", CAPTURE_JSON), "poses.json": ("docs/capture-format.md", POSES_JSON),
              "meta.json": ("docs/sample-format.md", META_JSON), "manifest.json": ("docs/data-sets.md", MANIFEST_JSON),
              "prediction channels": ("docs/evaluation.md", PREDICTION_CHANNELS)}


@pytest.mark.parametrize("name", sorted(DOC_TABLES))
def test_docs_list_every_key_the_schema_knows(name):
    doc, schema = DOC_TABLES[name]
    text = (ROOT / doc).read_text()
    begin, end = f"<!-- keys of {name}: generated from the schema -->\n", f"<!-- end of the keys of {name} -->"
    assert begin in text and end in text, f"{doc} has no table of the keys of {name}"
    table = text.split(begin, 1)[1].split(end, 1)[0]
    assert table == markdown_table(schema), f"{doc}: the table of {name} must be\n{markdown_table(schema)}"


# ----------------------------------------------------------------------------- predictions (EXR channels)
#: a pixel type outside a channel's choices: flow that is not float32, a mask neither float32 nor uint32
OTHER_TYPE = {("float32",): np.uint32, ("float32", "uint32"): np.float16}


def _channel_cases():
    out = []
    for name, f in PREDICTION_CHANNELS.fields.items():
        if isinstance(f.spec, Str):
            out.append(("wrong type", name))
        if f.required:
            out.append(("missing", name))
    return out


def write_exr(path, chans):
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                 {k: np.ascontiguousarray(v) for k, v in chans.items()}).write(str(path))


@pytest.mark.parametrize("kind,channel", _channel_cases(), ids=lambda x: str(x))
def test_prediction_channel_mutation(world, capsys, kind, channel):
    from asdflow_gt.io.exr import read_channels
    path = world["pred"] / f"{world['key']}.flow.exr"
    data = path.read_bytes()
    chans = dict(read_channels(path, full_frame=True)[0])
    spec = PREDICTION_CHANNELS.fields[channel].spec
    if kind == "wrong type":
        like = chans.get(channel, chans["full.u"])
        chans[channel] = like.astype(OTHER_TYPE[spec.choices])
    else:
        del chans[channel]
    write_exr(path, chans)
    argv = ["evaluate", "--gt", str(world["good"]), "--pred", str(world["pred"])]
    try:
        rc, out, err = run(argv, capsys)
        expect_refused(argv, rc, out, err, channel)
    finally:
        path.write_bytes(data)


def test_prediction_levels_left_out_are_empty_predictions(world, capsys):
    """The optional channels a file has (a level's three, M0.mask), left out one level at a time:
    an empty prediction of that level, read without complaint."""
    from asdflow_gt.io.exr import read_channels
    path = world["pred"] / f"{world['key']}.flow.exr"
    data = path.read_bytes()
    chans = dict(read_channels(path, full_frame=True)[0])
    optional = [c for c, f in PREDICTION_CHANNELS.fields.items() if not f.required and c in chans]
    groups = {c.split(".")[0] for c in optional}
    assert groups, "the tiny prediction has no optional channel"
    argv = ["evaluate", "--gt", str(world["good"]), "--pred", str(world["pred"])]
    try:
        for group in sorted(groups):
            write_exr(path, {c: a for c, a in chans.items() if not (c in optional and c.startswith(group + "."))})
            rc, out, err = run(argv, capsys)
            assert rc == 0 and "Traceback" not in err, (group, err)
    finally:
        path.write_bytes(data)


# ----------------------------------------------------------------------------- split files (YAML)
#: a tiny valid split with every key given (analytic scenes: check_scene makes one without rendering)
SPLIT = {"format": SPLIT_FORMAT, "name": "tiny", "seed": 1, "sequences": 1, "frames": 2, "cameras": ["front"],
         "resolution": [32, 24], "source": "analytic", "direction": "forward", "shard_size": "1GB",
         "compression": "zip", "layout": "single", "flow": {}, "scene": {}, "rig": "paper"}


@pytest.mark.parametrize("kind,key", [(kind, key) for key, kind, _ in mutations(SPLIT_YAML, SPLIT)],
                         ids=lambda x: str(x))
def test_split_file_mutation(tmp_path, capsys, kind, key):
    import yaml
    fn = next(fn for k, kd, fn in mutations(SPLIT_YAML, SPLIT) if (k, kd) == (key, kind))
    doc = copy.deepcopy(SPLIT)
    fn(doc)
    path = tmp_path / "split.yaml"
    path.write_text(yaml.safe_dump(doc))
    if kind == "absent":                   # read as build-split reads it (building it is another test's)
        assert load_split(path).name == "tiny"
        return
    argv = ["build-split", str(path), "--out", str(tmp_path / "out")]
    rc, out, err = run(argv, capsys)
    expect_refused(argv, rc, out, err, key)
    assert not (tmp_path / "out").exists()


def test_empty_files_and_a_split_name_say_what_they_are(tmp_path, capsys):
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    for argv, needle in ((["build-split", str(empty), "--out", str(tmp_path / "o")], "the split file is empty"),
                         (["render-sequence", "--scene", str(empty), "--out", str(tmp_path / "o")],
                          "the scene file is empty"),
                         (["build-split", "no-such-split", "--out", str(tmp_path / "o")], "pipelines/splits")):
        rc, out, err = run(argv, capsys)
        lines = err.strip().splitlines()
        assert rc == 2 and len(lines) == 1 and needle in lines[0], (argv, err)
    rc, out, err = run(["build-split", "mini", "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and "did you mean" in err and "mini.yaml" in err, err
    assert not (tmp_path / "o").exists()
