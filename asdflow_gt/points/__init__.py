"""Amodal point tracks of a capture (rigid motion): ``tracks`` builds them from the capture's
depth, instance ids and poses, ``files`` writes and reads ``tracks.npz``. See docs/point-tracks.md."""
from .files import TRACKS_FILE, TRACKS_FORMAT, read_tracks, tracks_bytes, tracks_path, write_tracks
from .tracks import QUERY_MODES, RASTER_OFFSET, PointTracks, point_tracks

__all__ = ["QUERY_MODES", "RASTER_OFFSET", "TRACKS_FILE", "TRACKS_FORMAT", "PointTracks", "point_tracks",
           "read_tracks", "tracks_bytes", "tracks_path", "write_tracks"]
