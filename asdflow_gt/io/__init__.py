"""The project's file-system layer: atomic writes and folder swaps, staged output, canonical
JSON, OpenEXR channels, PNG, and the output of native libraries kept off the terminal.

Every writer goes through here, so the rules hold everywhere: no reader sees a half-written file,
a failed run leaves nothing behind, the same content gives the same bytes.
"""
from .files import (AtomicFile, atomic_path, make_folder, read_png, swap_folder, write_file, write_files, write_image,
                    write_png)
from .jsonio import json_bytes, read_json, short_hash, to_dict, write_json
from .staging import (MARKER, check_output_dir, check_replaceable, check_writable, find_leftovers, first_missing, foreign_entries,
                      remove_leftovers, staged_output, staged_replacement, write_marker)

__all__ = ["MARKER", "AtomicFile", "atomic_path", "check_output_dir", "check_replaceable", "check_writable", "find_leftovers",
           "first_missing", "foreign_entries", "json_bytes", "make_folder", "read_json", "read_png", "remove_leftovers",
           "short_hash", "staged_output", "staged_replacement", "swap_folder", "to_dict", "write_file",
           "write_files", "write_image", "write_json", "write_marker", "write_png"]
