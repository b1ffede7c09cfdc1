"""File-system plumbing shared by every writer: staged output trees."""
from .staging import check_output_dir, first_missing, staged_output, staged_replacement

__all__ = ["check_output_dir", "first_missing", "staged_output", "staged_replacement"]
