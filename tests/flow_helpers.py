"""Assertions shared by the flow tests."""
from __future__ import annotations

import numpy as np

from asdflow_gt.flow import compute_sample
from asdflow_gt.reference import dense_layers


def assert_equals_dense_reference(cap, f0: str, f1: str, camera: str, *, direction: str = "forward",
                                  atol: float = 2e-4):
    """The fast flow stage's sample of one frame pair equals the dense reference
    (:func:`asdflow_gt.reference.dense_layers`) on every channel: flow within ``atol`` px, depth at t
    exactly (the capture's), depth at t+1 to 1e-4 relative, masks, ids and classes exactly.
    Returns the sample."""
    fast = compute_sample(cap, f0, f1, camera, direction=direction)
    dense = dense_layers(cap, f0, f1, camera)
    assert sorted(fast.channels) == sorted(dense)
    for k, a in fast.channels.items():
        if k.endswith((".u", ".v")):
            np.testing.assert_allclose(a, dense[k], atol=atol, err_msg=k)
        elif k.endswith(".depth"):
            assert np.array_equal(a, dense[k]), k
        elif k.endswith(".depth1"):
            np.testing.assert_allclose(a, dense[k], rtol=1e-4, atol=0, err_msg=k)
            assert np.array_equal(a > 0, dense[k] > 0), k
        else:
            assert np.array_equal(a.astype(np.int64), dense[k].astype(np.int64)), k
    return fast
