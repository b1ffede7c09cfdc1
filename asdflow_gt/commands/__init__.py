"""One module per CLI command (argument parsing only)."""


__all__ = []
