"""grinding.control.vec3: 3-vector and 3x3 math on plain numbers, against numpy's."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from grinding.control.vec3 import Cross, Inverse3

SETTINGS = settings(max_examples=150, deadline=None)
finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)


def test_cross_of_the_axes_is_the_third_axis():
    x, y, z = np.eye(3)
    np.testing.assert_array_equal(Cross(x, y), z)
    np.testing.assert_array_equal(Cross(y, x), -z)
    np.testing.assert_array_equal(Cross([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]), np.zeros(3))


@SETTINGS
@given(arrays(float, 3, elements=finite), arrays(float, 3, elements=finite))
def test_cross_is_numpys(a, b):
    np.testing.assert_allclose(Cross(a, b), np.cross(a, b), rtol=1e-12, atol=1e-9)


@SETTINGS
@given(arrays(float, (3, 3), elements=finite))
def test_inverse3_is_numpys_where_well_conditioned(A):
    if np.linalg.cond(A) > 1e8:
        return  # ill-conditioned: any two inverses differ
    np.testing.assert_allclose(Inverse3(A) @ A, np.eye(3), atol=1e-6)
    np.testing.assert_allclose(Inverse3(A), np.linalg.inv(A), rtol=1e-6,
                               atol=1e-9 * np.abs(np.linalg.inv(A)).max())


def test_inverse3_of_a_singular_or_non_finite_matrix_raises():
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        Inverse3(np.ones((3, 3)))
    for bad in (np.nan, np.inf):
        A = np.eye(3)
        A[1, 2] = bad
        with pytest.raises(np.linalg.LinAlgError, match="singular"):
            Inverse3(A)
    with pytest.raises(ValueError, match="3x3"):
        Inverse3(np.eye(2))
