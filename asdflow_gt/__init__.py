"""asdflow-gt: ground truth for amodal optical flow.

The package follows the pipeline: capture -> unproject -> move -> reproject (``flow``) ->
stratify -> write (``sample``) -> shards / statistics / evaluation.
"""
__version__ = "0.1.0"
GENERATOR = "asdflow-gt"
