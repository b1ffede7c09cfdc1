"""Every documented key of a scene file (``SCENE_YAML``), mutated three ways by the generator of
test_schema_mutation.py, through every command that reads a scene file: ``render-sequence --scene``
with either renderer. A wrong type, a required key left out and a value out of range or choices
are refused at validation (exit 2, one line naming the key, nothing written, nothing rendered, no
Blender started); an optional key left out is taken. Every scene file of the repository (examples,
pipelines, the docs' YAML blocks) and the town's own scenes, saved, still load.
"""
from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import pytest
import yaml

from asdflow_gt.errors import InputError
from asdflow_gt.io.schemas import rows
from asdflow_gt.render.scene import SCENE_FORMAT, SCENE_YAML, load_scene, save_scene
from test_schema_mutation import expect_refused, mutations, run, strip_optional

ROOT = Path(__file__).resolve().parents[1]


def _waypoints(t1, x1):
    return {"waypoints": [{"t": 0.0, "xyz": [0.0, 0.0, 0.0], "yaw_deg": 0.0, "pitch_deg": 0.0, "roll_deg": 0.0},
                          {"t": t1, "xyz": [x1, 0.0, 0.0], "yaw_deg": 5.0, "pitch_deg": 1.0, "roll_deg": -1.0}]}


def _material(texture, color):
    return {"texture": texture, "color": color, "seed": 2, "uv_scale": [1.0, 1.0], "uv_offset": [0.0, 0.0]}


#: a tiny valid scene with every key given (the rig's trajectory covers the default 10 frames at
#: 10 Hz too, so that each of those keys may be left out)
SCENE = {
    "format": SCENE_FORMAT, "name": "tiny", "seed": 1, "frame_rate_hz": 10.0, "n_frames": 2,
    "lighting": {"sun_direction": [0.4, 0.3, 0.85], "sun_intensity": 3.0, "ambient": 0.35,
                 "sky_color": [0.62, 0.75, 0.92], "sun_color": [1.0, 1.0, 1.0], "shadows": 1, "fog_density": 0.01,
                 "fog_color": [0.75, 0.78, 0.8]},
    "rig": {"trajectory": _waypoints(1.0, 2.0),
            "cameras": [{"name": "front", "xyz": [1.5, 0.0, 1.6], "yaw_deg": 0.0, "pitch_deg": 0.0, "hfov_deg": 80.0,
                         "width": 32, "height": 24, "fx": 30.0, "fy": 30.0, "cx": 15.5, "cy": 11.5,
                         "rgb_supersampling": 2, "exposure_ev": 0.5, "vignetting": 0.2, "noise": 0.01}],
            "preset": "paper", "baseline": 0.5},
    "background": [{"class_name": "road", "shape": {"kind": "slab", "size": [40.0, 10.0, 0.2], "mesh": None},
                    "material": _material("asphalt", [0.5, 0.5, 0.5]),
                    "xyz": [10.0, 0.0, 0.0], "yaw_deg": 0.0, "bend": [30.0, 80.0, 1.0]}],
    "objects": [{"instance_id": 7, "class_name": "car", "shape": {"kind": "car", "size": [4.5, 1.8, 1.5], "mesh": None},
                 "trajectory": _waypoints(0.1, 1.0), "material": _material("paint", [0.8, 0.1, 0.1]), "motion": "articulated"}],
}
#: optional keys whose absence a record's own rule refuses (not the schema): a named shape needs
#: its size (the mutated items are a slab and a car), a calibrated camera all four intrinsics
RULED = {"background[0].shape.size": "slab size", "objects[0].shape.size": "car size",
         **{f"rig.cameras[0].{k}": "give all of fx, fy, cx, cy" for k in ("fx", "fy", "cx", "cy")}}
CASES = [(i, key, kind) for i, (key, kind, _) in enumerate(mutations(SCENE_YAML, SCENE))]


class Rendered(Exception):
    """Raised where the command would render: the scene was taken."""


@pytest.fixture
def no_render(monkeypatch):
    """Rendering (either renderer, Blender's start included) replaced by :class:`Rendered`."""
    import asdflow_gt.blender.capture
    import asdflow_gt.render.sequence

    def render(*args, **kwargs):
        raise Rendered
    monkeypatch.setattr(asdflow_gt.render.sequence, "render_sequence", render)
    monkeypatch.setattr(asdflow_gt.blender.capture, "run_worker", render)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("scene-mutation")


def commands(path: Path, out: Path) -> list[list[str]]:
    """Every command that reads a scene file."""
    return [["render-sequence", "--scene", str(path), "--out", str(out)],
            ["render-sequence", "--scene", str(path), "--renderer", "blender", "--out", str(out)]]


def test_the_base_scene_loads_and_the_generator_covers_every_key(folder):
    path = folder / "all.yaml"
    path.write_text(yaml.safe_dump(SCENE))
    scene = load_scene(path)
    assert scene.rig.cameras[0].calibrated and scene.background[0].bend is not None
    mutated = {k.replace("[0]", "[i]") for _, k, _ in CASES}
    assert {k for k, *_ in rows(SCENE_YAML)} <= mutated
    assert {kind for *_, kind in CASES} == {"missing", "absent", "wrong type", "out of range"}


@pytest.mark.parametrize("index,key,kind", CASES, ids=lambda x: str(x))
def test_scene_file_mutation(folder, capsys, no_render, index, key, kind):
    _, _, fn = list(mutations(SCENE_YAML, SCENE))[index]
    doc = copy.deepcopy(SCENE)
    fn(doc)
    path, out = folder / "scene.json", folder / "out"     # JSON: a tenth of YAML's parse time, the same check
    path.write_text(json.dumps(doc))
    for argv in commands(path, out):
        if kind == "absent":
            try:
                rc, stdout, err = run(argv, capsys)
            except Rendered:
                assert key not in RULED, (key, argv)
                continue
            lines = err.strip().splitlines()
            assert key in RULED and rc == 2 and len(lines) == 1 and RULED[key] in lines[0], (key, err)
            assert "key '" not in lines[0], lines[0]
        else:
            rc, stdout, err = run(argv, capsys)           # Rendered here: the schema let it through
            expect_refused(argv, rc, stdout, err, key)
            assert str(path) in err
        assert not out.exists(), argv


def test_every_optional_key_left_out_at_once(folder, capsys, no_render):
    """Without any optional key the rig has no camera (a rule of the rig, not of the schema); with
    a preset, the scene is taken."""
    path, out = folder / "bare.json", folder / "out"
    bare = strip_optional(SCENE_YAML, SCENE)
    path.write_text(json.dumps(bare))
    rc, _, err = run(commands(path, out)[0], capsys)
    assert rc == 2 and "needs at least one camera" in err and "key '" not in err, err
    bare["rig"]["preset"] = "kitti"
    path.write_text(json.dumps(bare))
    for argv in commands(path, out):
        with pytest.raises(Rendered):
            run(argv, capsys)
    assert not out.exists()


def _yaml_blocks(md: Path):
    for m in re.finditer(r"^```ya?ml[ \t]*\n(.*?)^```", md.read_text(), re.M | re.S):
        yield m.group(1)


def _is_scene(doc) -> bool:
    return isinstance(doc, dict) and (doc.get("format") == SCENE_FORMAT or ("rig" in doc and "format" not in doc
                                                                             and "objects" in doc))


def test_every_scene_file_of_the_repository_still_loads(tmp_path):
    found = []
    for folder in ("examples", "pipelines"):
        for p in sorted((ROOT / folder).rglob("*")):
            if p.suffix.lower() in (".yaml", ".yml", ".json") and p.is_file():
                text = p.read_text()
                doc = json.loads(text) if p.suffix.lower() == ".json" else yaml.safe_load(text)
                if _is_scene(doc):
                    found.append(p.relative_to(ROOT))
                    assert load_scene(p).name == doc["name"]
    for md in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for i, block in enumerate(_yaml_blocks(md)):
            doc = yaml.safe_load(block)
            if _is_scene(doc):
                found.append(f"{md.name} block {i}")
                (tmp_path / "block.yaml").write_text(block)
                try:
                    load_scene(tmp_path / "block.yaml")
                except InputError as exc:          # a mesh beside the page's own folder is not here
                    assert "mesh file" in exc.message, (md, exc)
    assert Path("examples/scenes/by_hand.yaml") in found, found


def test_the_towns_scenes_saved_still_load(tmp_path):
    """The town writes nearly every key there is (bends, calibrated cameras, supersampling,
    articulation, its weather)."""
    from asdflow_gt.render.town import town_scene
    scene = town_scene(24, n_frames=2, curve=True, rig="kitti", density=0.1)
    assert any(b.bend for b in scene.background) and scene.rig.cameras[0].calibrated
    assert load_scene(save_scene(scene, tmp_path / "town.json")) == scene
