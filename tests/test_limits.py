"""Tests of `hstraj.timing.limits` (Boundary.is_rest_for) and of the rest test of a form."""

from __future__ import annotations

import numpy as np
import pytest

from hstraj.errors import LimitError
from hstraj.spline.hermite import boundary_is_rest
from hstraj.timing.limits import Boundary

Z = np.zeros(3)
A = np.array([0.0, 0.4, 0.0])


@pytest.mark.parametrize(
    ("boundary", "velocity_only", "both"),
    [
        (Boundary(Z, Z, Z, Z), True, True),
        (Boundary(Z, Z, A, Z), True, False),  # acceleration at the start only
        (Boundary(Z, Z, Z, -A), True, False),
        (Boundary(A, Z, Z, Z), False, False),  # a start velocity
        (Boundary(Z, A, A, A), False, False),
    ],
)
def test_is_rest_for_asks_only_the_honoured_quantities(boundary, velocity_only, both) -> None:
    assert boundary.is_rest_for({"velocity"}) is velocity_only
    assert boundary.is_rest_for(("velocity", "acceleration")) is both
    assert boundary.is_rest is both
    assert boundary.is_rest_for(()) is True  # a form that honours nothing is always "at rest"


def test_is_rest_for_refuses_unknown_quantities() -> None:
    with pytest.raises(LimitError, match="jerk"):
        Boundary(Z, Z).is_rest_for({"velocity", "jerk"})


def test_rest_test_of_each_spline_form() -> None:
    # Eq. (9): the cubic honours end velocities only, the quintic velocities and accelerations.
    b = Boundary(Z, Z, A, A)
    assert boundary_is_rest(b, 3) is True
    assert boundary_is_rest(b, 5) is False
    assert boundary_is_rest(b, 3, extra_knots=True) is False  # the default cubic honours a
    assert boundary_is_rest(None, 3) and boundary_is_rest(None, 5)
    assert not boundary_is_rest(Boundary(A, Z), 3)
