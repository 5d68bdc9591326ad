"""A payload carried by the tool: mass, centre of mass in the tip frame, optional inertia."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hstraj.errors import CaseError

FloatArray = NDArray[np.float64]

__all__ = ["Payload"]

#: Order of the six inertia values, the URDF ``<inertia>`` order.
INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


@dataclass(frozen=True)
class Payload:
    """A rigid payload fixed to the tip frame (a gun, a gripper and its part).

    Attributes:
        mass: payload mass [kg], >= 0.
        com: centre of mass in the tip frame (3,) [m].
        inertia: rotational inertia about the centre of mass, axes of the tip frame, as the
            six values ``ixx, ixy, ixz, iyy, iyz, izz`` (the URDF order) [kg m^2]; None for
            a point mass.
    """

    mass: float
    com: FloatArray = None  # type: ignore[assignment]  # None becomes zeros
    inertia: FloatArray | None = None

    def __post_init__(self) -> None:
        mass = self.mass
        if isinstance(mass, bool) or not isinstance(mass, (int, float, np.floating)):
            raise CaseError(f"must be a number [kg], got {mass!r}", key="payload.mass")
        if not (math.isfinite(mass) and mass >= 0):
            raise CaseError(f"must be a finite mass >= 0 [kg], got {mass}", key="payload.mass")
        object.__setattr__(self, "mass", float(mass))
        com = np.zeros(3) if self.com is None else np.array(self.com, dtype=float)
        if com.shape != (3,) or not np.all(np.isfinite(com)):
            raise CaseError(
                f"must be 3 finite numbers (x, y, z in the tip frame) [m], got {self.com!r}",
                key="payload.com",
            )
        com.setflags(write=False)
        object.__setattr__(self, "com", com)
        if self.inertia is not None:
            inertia = _checked_inertia(self.inertia)
            object.__setattr__(self, "inertia", inertia)

    @property
    def inertia_matrix(self) -> FloatArray:
        """Rotational inertia about the centre of mass (3, 3) [kg m^2] (zeros: point mass)."""
        if self.inertia is None:
            return np.zeros((3, 3))
        return _matrix(self.inertia)


def _matrix(six: ArrayLike) -> FloatArray:
    ixx, ixy, ixz, iyy, iyz, izz = np.asarray(six, dtype=float)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def _checked_inertia(value: ArrayLike) -> FloatArray:
    arr = np.array(value, dtype=float)
    key = "payload.inertia"
    if arr.shape != (6,) or not np.all(np.isfinite(arr)):
        raise CaseError(
            "must be 6 finite numbers ixx, ixy, ixz, iyy, iyz, izz [kg m^2] about the centre "
            f"of mass, got {value!r}",
            key=key,
        )
    eig = np.linalg.eigvalsh(_matrix(arr))
    scale = max(float(np.abs(eig).max()), 1e-300)
    # A physical inertia is positive semi-definite and its principal moments obey the
    # triangle inequality (each <= the sum of the other two).
    if eig[0] < -1e-12 * scale or eig[2] > eig[0] + eig[1] + 1e-12 * scale:
        raise CaseError(
            f"is not a physical inertia (principal moments {', '.join(f'{e:.4g}' for e in eig)} "
            "must be >= 0 and each at most the sum of the other two); check the values and "
            "their order ixx, ixy, ixz, iyy, iyz, izz",
            key=key,
        )
    arr.setflags(write=False)
    return arr
