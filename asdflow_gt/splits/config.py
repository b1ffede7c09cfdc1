"""Split files: the :class:`SplitConfig` record, its YAML reader and its digest."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import yaml

from ..errors import InputError
from ..flow import FlowOptions
from ..io import short_hash
from ..io.jsonio import check_nesting, parse_problem, read_text
from ..io.exr import COMPRESSION
from ..io.schemas import Absent, Any, Field, Fields, Int, List, Nullable, Number, Str, validate
from ..sample import DEFAULT_COMPRESSION, DEFAULT_LAYOUT, LAYOUTS
from ..schema import DIRECTION_CHOICES, check_direction

__all__ = ["RIGS", "RIG_CAMERAS", "RIG_SIZES", "SOURCES", "SPLIT_FORMAT", "SPLIT_YAML", "SplitConfig", "check_scene", "config_digest",
           "load_split", "load_yaml"]

SPLIT_FORMAT = "asdflow-split/1"
#: metadata of a key added after the first split files: left out of :meth:`SplitConfig.to_dict`
#: (the config hash's input) while it holds its default
LATER = {"omit_default": True}
#: where a split's captures come from: the procedural town (rendered) or analytic scenes
SOURCES = ("town", "analytic")
#: rig presets a split may name (see :mod:`asdflow_gt.render.scene.rigs`) and their image sizes
RIGS = ("paper", "kitti", "kitti-stereo")
RIG_SIZES = {"kitti": (1242, 375), "kitti-stereo": (1242, 375)}
#: the cameras of a split that names none, per rig (with a ``baseline``, each one's right camera too)
RIG_CAMERAS = {"paper": ("front", "back"), "kitti": ("front",), "kitti-stereo": ("front", "front_right")}

#: a split file's keys (docs/splits.md); :class:`SplitConfig` checks what a schema cannot say
#: (a rig and its source, the flow options, the scene's keys for its source)
SPLIT_YAML = Fields({
    "format": Field(Str(choices=(SPLIT_FORMAT,)), SPLIT_FORMAT, doc="the format"),
    "name": Field(Str(pattern=r"(?!\.+$)[^/]+", meaning="a non-empty word (a folder name)"), doc="the split's name"),
    "seed": Field(Int(0), doc="the split's seed (each sequence's is drawn from it)"),
    "sequences": Field(Int(1), doc="how many sequences"),
    "frames": Field(Int(2), 4, doc="frames per sequence"),
    "cameras": Field(List(Str(nonempty=True), min_len=1),
                     Absent("front and back (rig paper), front (rig kitti), front and front_right (rig kitti-stereo); "
                            "with a baseline, their right cameras too"),
                     doc="the cameras, distinct names"),
    "resolution": Field(List(Int(1), length=2, about="WxH, two positive integers"),
                        Absent("480x270 (rig paper), the preset's own size otherwise"), doc="image size (`WxH` or [W, H])"),
    "source": Field(Str(choices=SOURCES), "town", doc="where the captures come from"),
    "direction": Field(Str(choices=DIRECTION_CHOICES), "forward", doc="which samples are written"),
    "shard_size": Field(Any("a size like 1GB or a number of bytes"), "1GB", doc="the shard size limit"),
    "compression": Field(Str(choices=tuple(sorted(COMPRESSION))), DEFAULT_COMPRESSION, doc="the EXRs' compression"),
    "layout": Field(Str(choices=LAYOUTS), DEFAULT_LAYOUT, doc="the EXRs' layout"),
    "flow": Field(Fields({}), {}, doc="flow options (`FlowOptions` keys)"),
    "scene": Field(Fields({}), {}, doc="scene options of the source"),
    "rig": Field(Str(choices=RIGS), "paper", doc="a rig preset (town source only)"),
    "tracks": Field(Int(0), 0, doc="point tracks per camera and sequence (0: none), "
                                   "`sequences/{name}/tracks/{camera}.npz`"),
    "baseline": Field(Nullable(Number(positive=True)), None,
                      doc="metres: a stereo rig, a camera `{name}_right` this far along each camera's +x axis "
                          "(town source only)"),
})


@dataclass(frozen=True)
class SplitConfig:
    """A split: ``sequences`` sequences of ``frames`` frames from ``source`` (see the README)."""
    name: str
    seed: int
    sequences: int
    frames: int = 4
    cameras: tuple | None = None       # None: RIG_CAMERAS[rig] (with a baseline, their right cameras too)
    resolution: tuple | None = None    # None: 480x270 (rig paper), the preset's own size otherwise
    source: str = "town"
    direction: str = "forward"
    shard_size: str = "1GB"
    compression: str = DEFAULT_COMPRESSION
    layout: str = DEFAULT_LAYOUT
    flow: dict = field(default_factory=dict)
    scene: dict = field(default_factory=dict)
    rig: str = field(default="paper", metadata=LATER)   # a rig preset of asdflow_gt.render.scene.rigs (town only)
    tracks: int = field(default=0, metadata=LATER)      # point tracks per camera and sequence (0: none)
    baseline: float | None = field(default=None, metadata=LATER)   # metres: a right camera per camera (town only)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or "/" in self.name or self.name.strip(".") == "":
            raise ValueError(f"key 'name': expected a non-empty word (a folder name), got {self.name!r}")
        for key in ("seed", "sequences", "frames", "tracks"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int):
                raise ValueError(f"key {key!r}: expected an integer, got {v!r}")
        if self.seed < 0:
            raise ValueError(f"key 'seed': must be >= 0, got {self.seed}")
        if self.tracks < 0:
            raise ValueError(f"key 'tracks': must be >= 0, got {self.tracks}")
        if self.sequences < 1 or self.frames < 2:
            raise ValueError("sequences must be >= 1 and frames >= 2")
        for key in ("flow", "scene"):
            if not isinstance(getattr(self, key), dict):
                raise ValueError(f"key {key!r}: expected a mapping, got {getattr(self, key)!r}")
        if self.cameras is not None:
            cams = self.cameras
            if isinstance(cams, str) or not isinstance(cams, (list, tuple)) or not cams \
                    or not all(isinstance(c, str) and c for c in cams) or len(set(cams)) != len(cams):
                raise ValueError(f"key 'cameras': expected a list of distinct camera names, got {cams!r}")
        if self.resolution is not None:
            r = self.resolution
            if not isinstance(r, (list, tuple)) or len(r) != 2 or any(isinstance(x, bool) or not isinstance(x, int)
                                                                     or x < 1 for x in r):
                raise ValueError(f"key 'resolution': expected WxH (two positive integers), got {r!r}")
        if isinstance(self.shard_size, bool) or not isinstance(self.shard_size, (str, int)):
            raise ValueError(f"key 'shard_size': expected a size like 1GB, got {self.shard_size!r}")
        from ..dataset.shards import parse_size
        try:
            parse_size(self.shard_size)
        except InputError as exc:
            raise ValueError(f"key 'shard_size': {exc.message}") from None
        if self.source not in SOURCES:
            raise ValueError(f"source must be one of {SOURCES}, got {self.source!r}")
        check_direction(self.direction, both=True)
        if self.compression not in COMPRESSION:
            raise ValueError(f"compression must be one of {', '.join(sorted(COMPRESSION))}, got {self.compression!r}")
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}, got {self.layout!r}")
        if self.rig not in RIGS:
            raise ValueError(f"rig must be one of {', '.join(RIGS)}, got {self.rig!r}")
        if self.rig != "paper" and self.source != "town":
            raise ValueError(f"rig {self.rig!r} needs source 'town' (analytic scenes have their own cameras)")
        if "rig" in self.scene:
            raise ValueError("give the rig as the split's 'rig' key, not in 'scene'")
        if self.baseline is not None:
            b = self.baseline
            if isinstance(b, bool) or not isinstance(b, (int, float)) or not (math.isfinite(b) and b > 0):
                raise ValueError(f"key 'baseline': expected a positive finite number of metres, got {b!r}")
            if self.source != "town":
                raise ValueError("key 'baseline': needs source 'town' (analytic scenes have their own cameras)")
            object.__setattr__(self, "baseline", float(b))
        if self.cameras is None:
            cams = RIG_CAMERAS[self.rig]
            object.__setattr__(self, "cameras", cams if self.baseline is None
                               else cams + tuple(c + "_right" for c in cams))
        if self.resolution is None:
            object.__setattr__(self, "resolution", (480, 270) if self.rig == "paper" else RIG_SIZES[self.rig])
        object.__setattr__(self, "cameras", tuple(self.cameras))
        object.__setattr__(self, "resolution", tuple(int(x) for x in self.resolution))
        known = sorted(FlowOptions.__dataclass_fields__)
        if set(self.flow) - set(known):
            raise ValueError(f"key 'flow': unknown key(s) {sorted(set(self.flow) - set(known))}; "
                             f"known keys are {known}")
        try:
            self.flow_options()
        except (TypeError, ValueError) as exc:
            raise ValueError(f"key 'flow': {exc}") from None

    def flow_options(self) -> FlowOptions:
        """The flow options of every sample (``flow``: ``levels``, ``overflow``, ``min_visible_pixels``)."""
        return FlowOptions(**self.flow)

    def to_dict(self) -> dict:
        """Plain dict (the config hash's input); the keys added later (``rig``, ``tracks``, ``baseline``) are left out while
        they hold their default, so splits written before a key existed keep their hash."""
        d = asdict(self)
        d["cameras"], d["resolution"] = list(self.cameras), list(self.resolution)
        for f in fields(self):
            if f.metadata.get("omit_default") and d[f.name] == f.default:
                del d[f.name]
        return d


class _StrictLoader(yaml.SafeLoader):
    """YAML's safe loader, refusing a key given twice in one mapping (the last would win silently)."""


def _no_duplicates(loader, node, deep=False):
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(None, None, f"key {key!r} is given twice", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _no_duplicates)


def load_yaml(path: Path):
    """A YAML file's content; :class:`InputError` naming the file (one line) when it cannot be read
    as YAML, holds a key twice or is not UTF-8 text."""
    text = read_text(path, "YAML")
    check_nesting(text, path)
    try:
        return yaml.load(text, Loader=_StrictLoader)
    except RecursionError:
        raise InputError("not valid YAML here (nested too deeply)", path) from None
    except ValueError as exc:                   # an integer of too many digits
        raise InputError(f"not valid YAML ({parse_problem(exc)})", path) from None
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        at = f" at line {where.line + 1}, column {where.column + 1}" if where is not None else ""
        raise InputError(f"not valid YAML ({problem}{at})", path) from None


def check_scene(cfg: SplitConfig) -> None:
    """Make the first sequence's scene (no rendering) so that a ``scene`` key or value its source
    cannot use is an error before anything is built: ValueError naming the key."""
    import inspect
    from .seeding import sequence_name, sequence_seed
    w, h = cfg.resolution
    seed = sequence_seed(cfg.seed, 0)
    if cfg.source == "analytic":
        from ..analytic import random_street as make
        fixed = ("seed", "width", "height", "n_frames", "sequence")
    else:
        from ..render.town import town_scene as make
        fixed = ("seed", "n_frames", "width", "height", "rig")
    allowed = [n for n in inspect.signature(make).parameters if n not in fixed]
    unknown = sorted(set(cfg.scene) - set(allowed))
    if unknown:
        raise ValueError(f"key 'scene': unknown key(s) {unknown} for source {cfg.source!r}; known keys are {allowed}")
    try:
        if cfg.source == "analytic":
            make(seed, w, h, cfg.frames, sequence=sequence_name(cfg, 0), **cfg.scene)
        else:
            scene = make(seed, n_frames=cfg.frames, width=w, height=h, rig=cfg.rig, **cfg.scene)
    except (TypeError, ValueError) as exc:
        msg = exc.message if isinstance(exc, InputError) else str(exc)
        raise ValueError(f"key 'scene': {msg}") from None
    if cfg.source == "analytic":
        return
    try:
        scene = scene.with_overrides(baseline=cfg.baseline)
    except ValueError as exc:
        raise ValueError(f"key 'baseline': {exc}") from None
    try:
        scene.with_overrides(cameras=list(cfg.cameras))
    except (TypeError, ValueError) as exc:
        msg = exc.message if isinstance(exc, InputError) else str(exc)
        raise ValueError(f"key '{'cameras' if 'camera' in msg and 'unknown camera' in msg else 'scene'}': {msg}") from None


#: the repository's split files (a checkout's ``pipelines/splits/*.yaml``)
SPLITS_DIR = Path(__file__).resolve().parents[2] / "pipelines" / "splits"


def _where_splits_live(path: Path) -> str:
    """Where split files live, for a split name that is not a file: the repository's
    ``pipelines/splits/`` folder and the splits it holds (the one of that name first)."""
    folder = SPLITS_DIR
    try:
        shown = folder.relative_to(Path.cwd())
    except ValueError:
        shown = folder
    names = sorted(p.stem for p in folder.glob("*.yaml")) if folder.is_dir() else []
    if not names:
        return "a split is a YAML file (the repository's pipelines/splits/ folder holds the project's splits)"
    if path.stem in names and path.resolve() != (folder / f"{path.stem}.yaml"):
        return f"did you mean {shown / (path.stem + '.yaml')}? (split files live in {shown}/: {', '.join(names)})"
    return f"give a split's YAML file: the project's live in {shown}/ ({', '.join(names)})"


def load_split(path) -> SplitConfig:
    """Read a split YAML file; errors name the file and the key."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"split file is missing; {_where_splits_live(path)}", path)
    raw = load_yaml(path)
    if raw is None:
        raise InputError("the split file is empty (expected a mapping of split settings: name, seed, sequences, ...)",
                         path)
    if not isinstance(raw, dict):
        raise InputError(f"expected a mapping of split settings, got {type(raw).__name__}", path)
    if raw.get("format", SPLIT_FORMAT) != SPLIT_FORMAT:
        raise InputError(f"key 'format': expected {SPLIT_FORMAT!r}, got {raw.get('format')!r}", path)
    raw.pop("format", None)
    known = set(SplitConfig.__dataclass_fields__)
    unknown = sorted(set(raw) - known)
    if unknown:
        raise InputError(f"unknown key(s) {unknown}; known keys are {sorted(known)}", path)
    missing = [k for k in ("name", "seed", "sequences") if k not in raw]
    if missing:
        raise InputError(f"missing key(s) {missing} (required: name, seed, sequences)", path)
    if isinstance(raw.get("resolution"), str):
        try:
            raw["resolution"] = [int(x) for x in raw["resolution"].lower().split("x")]
        except ValueError:
            raise InputError(f"key 'resolution': expected WxH, got {raw['resolution']!r}", path) from None
    validate(raw, SPLIT_YAML, path, what="a mapping of split settings")
    try:
        cfg = SplitConfig(**raw)
        check_scene(cfg)
    except (TypeError, ValueError) as exc:
        raise InputError(exc.message if isinstance(exc, InputError) else str(exc), path) from None
    return cfg


def config_digest(cfg: SplitConfig) -> str:
    """The split's config hash (16 hex digits of its canonical JSON), recorded in every sample."""
    return short_hash(cfg.to_dict())
