"""Split files: the :class:`SplitConfig` record, its YAML reader and its digest."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import yaml

from ..errors import InputError
from ..flow import FlowOptions
from ..io import short_hash
from ..io.exr import COMPRESSION
from ..sample import DEFAULT_COMPRESSION, DEFAULT_LAYOUT, LAYOUTS
from ..schema import check_direction

__all__ = ["RIGS", "RIG_SIZES", "SOURCES", "SPLIT_FORMAT", "SplitConfig", "config_digest", "load_split"]

SPLIT_FORMAT = "asdflow-split/1"
#: where a split's captures come from: the procedural town (rendered) or analytic scenes
SOURCES = ("town", "analytic")
#: rig presets a split may name (see :mod:`asdflow_gt.render.rigs`) and their image sizes
RIGS = ("paper", "kitti")
RIG_SIZES = {"kitti": (1242, 375)}


@dataclass(frozen=True)
class SplitConfig:
    """A split: ``sequences`` sequences of ``frames`` frames from ``source`` (see the README)."""
    name: str
    seed: int
    sequences: int
    frames: int = 4
    cameras: tuple | None = None       # None: front and back (rig paper), front (rig kitti)
    resolution: tuple | None = None    # None: 480x270 (rig paper), the preset's own size otherwise
    source: str = "town"
    direction: str = "forward"
    shard_size: str = "1GB"
    compression: str = DEFAULT_COMPRESSION
    layout: str = DEFAULT_LAYOUT
    flow: dict = field(default_factory=dict)
    scene: dict = field(default_factory=dict)
    rig: str = "paper"                 # a rig preset of asdflow_gt.render.rigs (town source only)

    def __post_init__(self):
        if not self.name or "/" in self.name:
            raise ValueError(f"name must be a non-empty word, got {self.name!r}")
        if self.sequences < 1 or self.frames < 2:
            raise ValueError("sequences must be >= 1 and frames >= 2")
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
        if self.cameras is None:
            object.__setattr__(self, "cameras", ("front", "back") if self.rig == "paper" else ("front",))
        if self.resolution is None:
            object.__setattr__(self, "resolution", (480, 270) if self.rig == "paper" else RIG_SIZES[self.rig])
        object.__setattr__(self, "cameras", tuple(self.cameras))
        object.__setattr__(self, "resolution", tuple(int(x) for x in self.resolution))
        FlowOptions(**self.flow)

    def to_dict(self) -> dict:
        """Plain dict (the config hash's input); ``rig`` is left out while it is ``paper``, so
        splits written before the key existed keep their hash."""
        d = asdict(self)
        d["cameras"], d["resolution"] = list(self.cameras), list(self.resolution)
        if d["rig"] == "paper":
            del d["rig"]
        return d


def load_split(path) -> SplitConfig:
    """Read a split YAML file; errors name the file and the key."""
    path = Path(path)
    if not path.is_file():
        raise InputError("split file is missing", path)
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise InputError(f"not valid YAML ({exc})", path) from None
    if not isinstance(raw, dict):
        raise InputError("expected a mapping of split settings", path)
    if raw.get("format", SPLIT_FORMAT) != SPLIT_FORMAT:
        raise InputError(f"key 'format': expected {SPLIT_FORMAT!r}, got {raw.get('format')!r}", path)
    raw.pop("format", None)
    known = set(SplitConfig.__dataclass_fields__)
    unknown = sorted(set(raw) - known)
    if unknown:
        raise InputError(f"unknown key(s) {unknown}; known keys are {sorted(known)}", path)
    if isinstance(raw.get("resolution"), str):
        try:
            raw["resolution"] = tuple(int(x) for x in raw["resolution"].lower().split("x"))
        except ValueError:
            raise InputError(f"key 'resolution': expected WxH, got {raw['resolution']!r}", path) from None
    try:
        return SplitConfig(**raw)
    except (TypeError, ValueError) as exc:
        raise InputError(str(exc), path) from None


def config_digest(cfg: SplitConfig) -> str:
    """The split's config hash (16 hex digits of its canonical JSON), recorded in every sample."""
    return short_hash(cfg.to_dict())
