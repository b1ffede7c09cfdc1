"""Text files from elsewhere: a JSON or YAML file larger than the ceiling is refused before it is
parsed (the size is all that is read), and nesting deep enough to exhaust the parser's recursion
is one line of bad input, never a RecursionError; through the commands that read each file."""
from __future__ import annotations

import json
import shutil

import pytest

from asdflow_gt.cli import main
from asdflow_gt.errors import InputError
from asdflow_gt.io.jsonio import TEXT_LIMIT_ENV, parse_json, read_json, text_limit

DEEP_JSON = "[" * 100_000 + "]" * 100_000
DEEP_YAML = "a: " + "[" * 100_000 + "]" * 100_000 + "\n"


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


def test_the_ceiling_is_checked_before_reading_and_can_be_raised(tmp_path, monkeypatch):
    big = tmp_path / "big.json"
    with open(big, "wb") as f:                 # a sparse file: 200 MB declared, nothing on disk
        f.truncate(200_000_000)
    with pytest.raises(InputError, match=r"200.0 MB of JSON, more than the 64 MB"):
        read_json(big)
    monkeypatch.setenv(TEXT_LIMIT_ENV, "0.001")
    assert text_limit() == 1000
    small = tmp_path / "small.json"
    small.write_text(json.dumps({"k": "x" * 2000}))
    with pytest.raises(InputError, match=TEXT_LIMIT_ENV.replace("$", r"\$")):
        read_json(small)
    monkeypatch.setenv(TEXT_LIMIT_ENV, "lots")
    with pytest.raises(InputError, match="must be a number of megabytes"):
        text_limit()


def test_deep_nesting_is_bad_input_not_a_recursion_error(tmp_path):
    with pytest.raises(InputError, match="nested too deeply"):
        parse_json(DEEP_JSON, "x.json")
    p = tmp_path / "deep.json"
    p.write_text(DEEP_JSON)
    with pytest.raises(InputError, match="nested too deeply"):
        read_json(p)


def test_commands_refuse_deep_capture_json_and_meta_json(capture_dir, tmp_path, capsys):
    cap = tmp_path / "cap"
    shutil.copytree(capture_dir, cap)
    (cap / "capture.json").write_text(DEEP_JSON)
    for argv in (["check-capture", str(cap)], ["from-capture", str(cap), "--out", str(tmp_path / "s")]):
        assert main(argv) == 2, argv
        assert "capture.json" in one_line(capsys)
    assert not (tmp_path / "s").exists()
    # a sample's meta.json, read by every data command
    samples = tmp_path / "samples"
    assert main(["from-capture", str(capture_dir), "--out", str(samples)]) == 0
    meta = sorted(samples.rglob("*.meta.json"))[0]
    meta.write_text(DEEP_JSON)
    capsys.readouterr()
    for argv in (["export", str(samples), "--format", "flo", "--out", str(tmp_path / "e")],
                 ["stats", str(samples), "--out", str(tmp_path / "st")],
                 ["show", str(meta).replace(".meta.json", ".flow.exr"), "--out", str(tmp_path / "p.png")]):
        assert main(argv) == 2, argv
        line = one_line(capsys)
        assert "nested too deeply" in line and meta.name in line, line


def test_scene_and_split_files_too_deep_or_too_large(tmp_path, capsys, monkeypatch):
    scene = tmp_path / "deep.yaml"
    scene.write_text(DEEP_YAML)
    assert main(["render-sequence", "--scene", str(scene), "--out", str(tmp_path / "o")]) == 2
    assert "nested too deeply" in one_line(capsys)
    split = tmp_path / "deep_split.yaml"
    split.write_text(DEEP_YAML)
    assert main(["build-split", str(split), "--out", str(tmp_path / "d")]) == 2
    assert "nested too deeply" in one_line(capsys)
    monkeypatch.setenv(TEXT_LIMIT_ENV, "0.0001")
    split.write_text("name: x\nseed: 1\nsequences: 1\n" + "#" * 500 + "\n")
    assert main(["build-split", str(split), "--out", str(tmp_path / "d")]) == 2
    assert "more than the" in one_line(capsys)
    assert not (tmp_path / "o").exists() and not (tmp_path / "d").exists()


def test_deep_flow_nesting_is_refused_before_yaml_parses_it(tmp_path):
    import time
    from asdflow_gt.io.jsonio import MAX_NESTING, check_nesting
    check_nesting("a: " + "[" * MAX_NESTING + "]" * MAX_NESTING, "ok.yaml")          # as deep as allowed
    check_nesting("a: '" + "]" * 10_000 + "'\nb: {c: [1, 2]}", "ok.yaml")             # closers never go below 0
    deep = "a: " + "[" * 100_000 + "]" * 100_000
    start = time.perf_counter()
    with pytest.raises(InputError, match="nested too deeply: more than"):
        check_nesting(deep, "deep.yaml")
    assert time.perf_counter() - start < 0.5
