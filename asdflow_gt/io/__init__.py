"""The project's file-system layer: atomic writes and folder swaps, staged output, canonical
JSON, OpenEXR channels, PNG, and the output of native libraries kept off the terminal.

Every writer goes through here, so the rules hold everywhere: no reader sees a half-written file,
a failed run leaves nothing behind, the same content gives the same bytes.
"""
from .files import AtomicFile, atomic_path, read_png, swap_folder, write_file, write_files, write_image, write_png
from .jsonio import json_bytes, read_json, short_hash, to_dict, write_json
from .staging import check_output_dir, first_missing, staged_output, staged_replacement

__all__ = ["AtomicFile", "atomic_path", "check_output_dir", "first_missing", "json_bytes", "read_json",
           "read_png", "short_hash", "staged_output", "staged_replacement", "swap_folder", "to_dict", "write_file",
           "write_files", "write_image", "write_json", "write_png"]
