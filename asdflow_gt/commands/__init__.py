"""One module per CLI command (argument parsing only)."""
