"""``python -m asdflow_gt.cli``: the ``asdflow-gt`` executable."""
import sys

from . import entry

sys.exit(entry())
