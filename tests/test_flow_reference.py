"""The fast flow stage equals the obvious dense version (full-frame arrays per object)."""
from __future__ import annotations

import numpy as np
import pytest

from asdflow_gt.analytic import default_capture
from asdflow_gt.flow import compute_sample
from asdflow_gt.reference import dense_layers


@pytest.mark.parametrize("camera,f0,f1", [("front", "000000", "000001"), ("back", "000001", "000002"),
                                          ("front", "000002", "000001")])
def test_fast_path_equals_dense_reference(camera, f0, f1):
    cap = default_capture(128, 96, 3)
    fast = compute_sample(cap, f0, f1, camera)
    dense = dense_layers(cap, f0, f1, camera)
    assert sorted(fast.channels) == sorted(dense)
    for k, a in fast.channels.items():
        b = dense[k]
        if k.endswith((".u", ".v")):
            np.testing.assert_allclose(a, b, atol=2e-4, err_msg=k)
        else:
            assert (a.astype(np.int64) != b.astype(np.int64)).sum() == 0, k
