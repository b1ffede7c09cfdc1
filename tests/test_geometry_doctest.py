"""The examples in :mod:`asdflow_gt.geometry`'s docstrings run and hold (pytest does not collect
doctests here: ``--doctest-modules`` is not set)."""
import doctest

import numpy as np
import pytest

import asdflow_gt.geometry


def test_geometry_docstring_examples():
    result = doctest.testmod(asdflow_gt.geometry, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 10
    assert result.failed == 0


@pytest.mark.parametrize("name,broken", [
    ("project", lambda p, K: (p[..., 0] * K[0, 0] / p[..., 2] + K[0, 2] + 0.5, p[..., 1] * K[1, 1] / p[..., 2] + K[1, 2],
                              p[..., 2])),                                # pixel centres off by half a pixel
    ("unproject", lambda u, v, z, K: np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[0, 0] * z, z], -1) * 1.001),
    ("rot_z", lambda a: asdflow_gt.geometry.rot_z(-a)),                      # the other sense of rotation
    ("transform_points", lambda M, p: p @ M[:3, :3] + M[:3, 3]),              # R transposed
])
def test_the_examples_catch_a_broken_function(name, broken):
    """The examples check results, not only that they run: each broken version fails one."""
    result = doctest.testmod(asdflow_gt.geometry, optionflags=doctest.ELLIPSIS, extraglobs={name: broken},
                             report=False)
    assert result.failed > 0, name


def test_analytic_takes_its_rotations_from_geometry():
    from asdflow_gt import analytic, geometry
    assert analytic.rot_z is geometry.rot_z and analytic.CAMERA_AXES_FORWARD is geometry.CAMERA_AXES_FORWARD
