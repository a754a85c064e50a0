"""P_loc / E_loc / P_dim / E_dim against hand values (paper section 5.2)."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from centerloc3d.metrics import (
    dimension_abs_errors,
    dimension_error,
    dimension_precision,
    localization_abs_errors,
    localization_error,
    localization_precision,
)


def test_localization_precision_by_hand():
    true = np.array([[3.0, 40.0, 0.7]])
    pred = true + [[0.5, 1.2, 0.3]]  # dz must not count
    # region (D_ry, D_rx) = (120, 25): 1 - (0.5 / 12.5 + 1.2 / 60) = 1 - (0.04 + 0.02) = 0.94
    assert localization_precision(pred, true, (120, 25))[0] == pytest.approx(0.94)
    assert localization_error(pred, true)[0] == pytest.approx(1.7)  # 0.5 + 1.2 m
    np.testing.assert_allclose(localization_abs_errors(pred, true), [[0.5, 1.2, 0.3]])
    # signs do not matter
    assert localization_precision(2 * true - pred, true, (120, 25))[0] == pytest.approx(0.94)


def test_localization_precision_with_a_region_per_row():
    true = np.zeros((2, 3))
    pred = np.array([[0.5, 1.2, 0.0], [1.5, 3.0, 0.0]])
    # scene A (120, 25) as above; scene C (60, 15): 1 - (1.5 / 7.5 + 3 / 30) = 1 - 0.3 = 0.7
    got = localization_precision(pred, true, np.array([[120, 25], [60, 15]]))
    np.testing.assert_allclose(got, [0.94, 0.7])


@settings(max_examples=20, deadline=None)
@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-3, 3)), min_size=1, max_size=5))
def test_precision_is_one_minus_error_for_a_2m_region(deltas):
    # with D_ry = D_rx = 2 every half-size is 1 m, so P_loc = 1 - E_loc
    d = np.array(deltas)
    true = np.zeros_like(d)
    np.testing.assert_allclose(localization_precision(d, true, (2, 2)), 1 - localization_error(d, true), atol=1e-12)


def test_dimension_precision_and_error_by_hand():
    true = np.array([[4.0, 2.0, 1.5], [10.0, 2.5, 3.0]])
    pred = np.array([[4.4, 1.8, 1.5], [10.0, 2.5, 3.0]])
    # row 0: 1 - (0.4 / 4 + 0.2 / 2 + 0 / 1.5) = 1 - 0.2 = 0.8; row 1 exact
    np.testing.assert_allclose(dimension_precision(pred, true), [0.8, 1.0])
    np.testing.assert_allclose(dimension_error(pred, true), [0.6, 0.0])
    np.testing.assert_allclose(dimension_abs_errors(pred, true), [[0.4, 0.2, 0.0], [0.0, 0.0, 0.0]])


def test_validation_messages_show_the_shape():
    with pytest.raises(ValueError, match=r"\(4, 2\)"):
        localization_precision(np.zeros((4, 2)), np.zeros((4, 2)), (120, 25))
    with pytest.raises(ValueError, match=r"\(2, 3\) and \(3, 3\)"):
        localization_error(np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="> 0"):
        localization_precision(np.zeros((1, 3)), np.zeros((1, 3)), (120, 0))
    with pytest.raises(ValueError, match=r"\(3,\)"):
        localization_precision(np.zeros((1, 3)), np.zeros((1, 3)), (120, 25, 3))
    with pytest.raises(ValueError, match="> 0"):
        dimension_precision(np.ones((1, 3)), np.array([[4.0, 0.0, 1.5]]))
    with pytest.raises(ValueError, match=r"\(3,\)"):
        dimension_error(np.ones(3), np.ones(3))
    assert localization_precision(np.zeros((0, 3)), np.zeros((0, 3)), (120, 25)).shape == (0,)
