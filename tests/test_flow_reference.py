"""The fast flow stage equals the obvious dense version (full-frame arrays per object)."""
from __future__ import annotations

import pytest

from asdflow_gt.analytic import default_capture
from asdflow_gt.flow import compute_sample
from flow_helpers import assert_equals_dense_reference


@pytest.mark.parametrize("camera,f0,f1", [("front", "000000", "000001"), ("back", "000001", "000002"),
                                          ("front", "000002", "000001")])
def test_fast_path_equals_dense_reference(camera, f0, f1):
    cap = default_capture(128, 96, 3)
    assert_equals_dense_reference(cap, f0, f1, camera)


def test_reused_buffers_give_the_same_samples_as_new_arrays():
    """A stream of samples through one SampleBuffers (as the pipeline computes them) equals each
    sample computed with new arrays: level arrays are cleared where the previous sample wrote,
    across scenes, sizes, cameras and directions."""
    from asdflow_gt.analytic import AnalyticCapture, random_street
    from asdflow_gt.flow import SampleBuffers
    caps = [AnalyticCapture(random_street(seed, 160, 120, 3, n_objects=12)) for seed in (1, 2)]
    caps.insert(1, AnalyticCapture(random_street(3, 96, 64, 3, n_objects=6)))
    caps.append(caps[0])
    buffers = SampleBuffers()
    previous_m1 = None
    changed_m1 = 0
    for cap in caps:
        for camera, f0, f1, d in (("front", "000000", "000001", "forward"), ("back", "000002", "000001", "backward"),
                                  ("front", "000001", "000002", "forward")):
            reused = compute_sample(cap, f0, f1, camera, direction=d, buffers=buffers)
            new = compute_sample(cap, f0, f1, camera, direction=d)
            assert sorted(reused.channels) == sorted(new.channels)
            for k, a in new.channels.items():
                assert a.tobytes() == reused.channels[k].tobytes(), (cap.info.sequence, camera, f0, k)
            assert reused.meta == new.meta
            m1 = new.channels.get("M1.mask")
            if m1 is not None and previous_m1 is not None and m1.shape == previous_m1.shape:
                changed_m1 += int((m1 != previous_m1).any())
            previous_m1 = m1
    assert changed_m1 >= 2          # level 1 arrays were reused with other objects in them
