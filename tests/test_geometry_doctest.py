"""The examples in :mod:`asdflow_gt.geometry`'s docstrings run and hold (pytest does not collect
doctests here: ``--doctest-modules`` is not set)."""
import doctest

import asdflow_gt.geometry


def test_geometry_docstring_examples():
    result = doctest.testmod(asdflow_gt.geometry, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 10
    assert result.failed == 0


def test_analytic_takes_its_rotations_from_geometry():
    from asdflow_gt import analytic, geometry
    assert analytic.rot_z is geometry.rot_z and analytic.CAMERA_AXES_FORWARD is geometry.CAMERA_AXES_FORWARD
