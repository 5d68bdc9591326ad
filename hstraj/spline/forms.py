"""The spline forms by name: "quintic", "cubic" (with end knots) and "cubic-paper".

A form is a degree and where its knots are: at the via points only (the paper's, Eq. 6),
or, for the default cubic, also in the middle of the first and last intervals
(:mod:`hstraj.spline.endknots`), so that it meets the boundary accelerations as well as the
velocities. Every form is optimised over the same via-point intervals.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["BOUNDARY_MET", "FORMS", "spline_name", "unmet_boundary"]

#: name -> (degree, extra knots in the first and last intervals)
FORMS: dict[str, tuple[int, bool]] = {
    "quintic": (5, False),
    "cubic": (3, True),
    "cubic-paper": (3, False),
}
#: The boundary quantities each form meets (the others are whatever comes out).
BOUNDARY_MET: dict[str, tuple[str, ...]] = {
    "quintic": ("velocity", "acceleration"),
    "cubic": ("velocity", "acceleration"),
    "cubic-paper": ("velocity",),
}


def spline_name(degree: int, extra_knots: bool) -> str:
    """The name of the form of a degree and knot choice ("degree-p" if it has none)."""
    for name, form in FORMS.items():
        if form == (degree, bool(extra_knots) and degree == 3):
            return name
    return f"degree-{degree}"


def unmet_boundary(name: str, traj: Any) -> str:
    """What the form does not meet at the ends of ``traj`` (a sentence), or "" if nothing.

    Args:
        name: the form's name.
        traj: the trajectory, ``traj(t (N,), order) -> (N, n_joints)``, with ``duration``.
    """
    if "acceleration" in BOUNDARY_MET.get(name, ("velocity", "acceleration")):
        return ""
    ends = np.abs(traj(np.array([0.0, traj.duration]), 2)).max(axis=1)
    return (
        f"{name} meets the boundary velocities only: it starts with |acceleration| up to "
        f"{ends[0]:.3g} rad/s^2 and ends with {ends[1]:.3g} rad/s^2, whatever the boundary "
        "states (spline='cubic' meets both)"
    )
