"""Amodal point tracks of a capture: ``tracks`` builds them from the capture's depth, instance ids,
poses and non-rigid motion, ``files`` writes and reads ``tracks.npz``, ``layouts`` writes the
trackers' own layouts. See docs/point-tracks.md."""
from .files import TRACKS_FILE, TRACKS_FORMAT, read_tracks, tracks_bytes, tracks_path, write_tracks
from .tracks import METHODS, QUERY_MODES, RASTER_OFFSET, PointTracks, point_tracks

__all__ = ["METHODS", "QUERY_MODES", "RASTER_OFFSET", "TRACKS_FILE", "TRACKS_FORMAT", "PointTracks", "point_tracks",
           "read_tracks", "tracks_bytes", "tracks_path", "write_tracks"]
