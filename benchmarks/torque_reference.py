"""Independent torque reference for torque-limited cases (issue 11).

Shares no code with the planner, so that it can check it:

- the case is read with ``tomllib`` here, not with `hstraj.load_case`;
- the payload is added to the URDF text as a fixed child link of the tip link, and
  Pinocchio's URDF parser merges its inertia into the body that carries it (hstraj instead
  appends a `pinocchio.Inertia` to the model);
- torques are ``pinocchio.rnea`` called once per sample (hstraj batches them);
- the spline is ``scipy.interpolate.make_interp_spline`` (quintic, clamped, rest to rest);
- peaks are dense samples refined by ``scipy.optimize.minimize_scalar`` (hstraj: exact
  polynomial peaks, and its own sampling and refinement for torque);
- the optimum is the best of many SLSQP starts on min sum(dt) subject to every sampled
  kinematic and torque ratio <= 1, finished by a bisection on the time-scaling factor
  against the dense, refined check.

Run ``python benchmarks/torque_reference.py`` to rebuild
``benchmarks/results/torque_reference.json`` (a few minutes); the tests read that file.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.interpolate import BSpline, make_interp_spline
from scipy.optimize import minimize, minimize_scalar

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

FloatArray = NDArray[np.float64]

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path(__file__).resolve().parent / "results"
CASE = ROOT / "hstraj" / "data" / "ur5_torque.toml"
ERD = "example-robot-data:"


@dataclass(frozen=True)
class RefCase:
    """What the reference needs of a case (radians, seconds, N m)."""

    name: str
    urdf_text: str
    tip_link: str
    joint_names: tuple[str, ...]
    q_via: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray
    torque: FloatArray
    payload_mass: float
    payload_com: FloatArray
    payload_inertia: FloatArray  # ixx, ixy, ixz, iyy, iyz, izz


def _urdf_path(spec: str, case_file: Path) -> Path:
    if spec.startswith(ERD):
        # Only the file's location comes from hstraj (the example-robot-data package ships
        # URDFs, no loaders); the reference reads and models the URDF on its own.
        from hstraj.kinematics.example_robots import example_robot_urdf

        return example_robot_urdf(spec[len(ERD):])[0]
    path = Path(spec)
    return path if path.is_absolute() else (case_file.parent / path)


def read_case(path: Path = CASE) -> RefCase:
    """Read a torque case with tomllib (joint via points only)."""
    data = tomllib.loads(path.read_text())
    ang = math.pi / 180.0 if data["angle_unit"] == "deg" else 1.0
    lim = data["limits"]
    urdf = _urdf_path(data["robot"]["urdf"], path).read_text()
    pay = data.get("payload", {})
    names = tuple(data["robot"]["joint_names"])
    torque = lim["torque"]
    if torque == "urdf":
        model = pin.buildModelFromXML(urdf)
        torque = [model.effortLimit[model.joints[model.getJointId(n)].idx_v] for n in names]
    return RefCase(
        name=data["name"],
        urdf_text=urdf,
        tip_link=data["robot"]["tip_frame"],
        joint_names=names,
        q_via=np.array([v["q"] for v in data["via_points"]], dtype=float) * ang,
        velocity=np.array(lim["velocity"], dtype=float) * ang,
        acceleration=np.array(lim["acceleration"], dtype=float) * ang,
        jerk=np.array(lim["jerk"], dtype=float) * ang,
        torque=np.array(torque, dtype=float),
        payload_mass=float(pay.get("mass", 0.0)),
        payload_com=np.array(pay.get("com", [0.0, 0.0, 0.0]), dtype=float),
        payload_inertia=np.array(pay.get("inertia", [0.0] * 6), dtype=float),
    )


def urdf_with_payload(
    text: str, tip_link: str, mass: float, com: FloatArray, inertia: FloatArray
) -> str:
    """The URDF text with a payload link fixed to ``tip_link`` (inertial at ``com``)."""
    if mass <= 0:
        return text
    ixx, ixy, ixz, iyy, iyz, izz = (float(x) for x in inertia)
    x, y, z = (float(c) for c in com)
    block = f"""
  <link name="reference_payload">
    <inertial>
      <origin xyz="{x!r} {y!r} {z!r}" rpy="0 0 0"/>
      <mass value="{mass!r}"/>
      <inertia ixx="{ixx!r}" ixy="{ixy!r}" ixz="{ixz!r}" iyy="{iyy!r}" iyz="{iyz!r}"
               izz="{izz!r}"/>
    </inertial>
  </link>
  <joint name="reference_payload_joint" type="fixed">
    <parent link="{tip_link}"/>
    <child link="reference_payload"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
"""
    end = text.rindex("</robot>")
    return text[:end] + block + text[end:]


class ReferenceDynamics:
    """``pinocchio.rnea`` per sample on a model built from the payload-carrying URDF.

    Args:
        case: the case (its URDF text, payload and planned joints).
    """

    def __init__(self, case: RefCase) -> None:
        text = urdf_with_payload(
            case.urdf_text, case.tip_link, case.payload_mass, case.payload_com,
            case.payload_inertia,
        )
        self.model = pin.buildModelFromXML(text)
        self.data = self.model.createData()
        joints = [self.model.joints[self.model.getJointId(n)] for n in case.joint_names]
        if any(j.nq != 1 for j in joints):
            raise ValueError("the reference handles 1-coordinate joints only")
        self.iq = np.array([j.idx_q for j in joints])
        self.iv = np.array([j.idx_v for j in joints])
        self.neutral = pin.neutral(self.model)

    def __call__(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
        """Torques (N, n) of samples (N, n) of the planned joints."""
        out = np.empty_like(q)
        qf = self.neutral.copy()
        vf = np.zeros(self.model.nv)
        af = np.zeros(self.model.nv)
        for k in range(q.shape[0]):
            qf[self.iq], vf[self.iv], af[self.iv] = q[k], qd[k], qdd[k]
            out[k] = pin.rnea(self.model, self.data, qf, vf, af)[self.iv]
        return out


def reference_spline(q_via: FloatArray, dt: FloatArray) -> BSpline:
    """Quintic clamped interpolating spline, rest to rest (scipy)."""
    t = np.concatenate([[0.0], np.cumsum(dt)])
    zero = np.zeros(q_via.shape[1])
    bc = ([(1, zero), (2, zero)], [(1, zero), (2, zero)])
    return make_interp_spline(t, q_via, k=5, bc_type=bc)


class Checker:
    """Sampled kinematic and torque ratios of a timing, per segment and joint."""

    def __init__(self, case: RefCase, samples: int = 120) -> None:
        self.case = case
        self.dyn = ReferenceDynamics(case)
        self.u = np.linspace(0.0, 1.0, samples)
        self.limits = np.stack([case.velocity, case.acceleration, case.jerk, case.torque])

    def _fields(self, spl: BSpline, t: FloatArray) -> FloatArray:
        q, v, a, j = (spl(t, nu) for nu in range(4))
        tau = self.dyn(q, v, a)
        return np.abs(np.stack([v, a, j, tau])) / self.limits[:, None, :]  # (4, N, n)

    def ratios(self, dt: FloatArray) -> FloatArray:
        """Sampled ratios (m, 4, n): velocity, acceleration, jerk, torque."""
        spl = reference_spline(self.case.q_via, dt)
        t0 = np.concatenate([[0.0], np.cumsum(dt)[:-1]])
        t = (t0[:, None] + self.u[None, :] * dt[:, None]).ravel()
        f = self._fields(spl, t).reshape(4, dt.size, self.u.size, -1)
        return f.max(axis=2).transpose(1, 0, 2)

    def exact_max(self, dt: FloatArray, samples: int = 2000) -> FloatArray:
        """Refined maxima (4,) over the whole trajectory: dense samples, then minimize_scalar."""
        spl = reference_spline(self.case.q_via, dt)
        t = np.linspace(0.0, float(dt.sum()), samples * dt.size)
        f = self._fields(spl, t)
        out = f.max(axis=(1, 2))
        h = t[1] - t[0]
        for kind in range(4):
            for joint in range(f.shape[2]):
                k = int(np.argmax(f[kind, :, joint]))

                def neg(x: float, kind: int = kind, joint: int = joint) -> float:
                    return -float(self._fields(spl, np.array([x]))[kind, 0, joint])

                lo, hi = max(0.0, t[k] - h), min(t[-1], t[k] + h)
                r = minimize_scalar(neg, bounds=(lo, hi), method="bounded",
                                    options={"xatol": 1e-12})
                out[kind] = max(out[kind], -float(r.fun))
        return out


def _stretch_onto_limits(check: Checker, dt: FloatArray) -> tuple[FloatArray, float]:
    """Bisect the scale s so that the refined check of s * dt is <= 1 (just)."""
    def worst(s: float) -> float:
        return float(check.exact_max(dt * s).max())

    lo, hi = 0.5, 2.0
    while worst(hi) > 1.0:
        hi *= 2.0
    while worst(lo) <= 1.0:
        lo /= 2.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if worst(mid) > 1.0:
            lo = mid
        else:
            hi = mid
    return dt * hi, worst(hi)


def reference_optimum(case: RefCase, starts: int = 12, seed: int = 0) -> dict[str, Any]:
    """Many-start SLSQP on the sampled constraints, then an exact-check stretch."""
    check = Checker(case)
    rng = np.random.default_rng(seed)
    m = case.q_via.shape[0] - 1
    lb = np.maximum(np.abs(np.diff(case.q_via, axis=0)).max(axis=1) / case.velocity.max(), 1e-3)
    best: tuple[float, FloatArray] = (np.inf, lb)
    runs = []
    for k in range(starts):
        x0 = lb * rng.uniform(1.5, 4.0, m) if k else lb * 2.5
        res = minimize(
            lambda x: float(np.sum(x)), x0, jac=lambda x: np.ones_like(x),
            constraints=[{"type": "ineq", "fun": lambda x: 1.0 - check.ratios(x).ravel()}],
            bounds=[(float(b), None) for b in lb], method="SLSQP",
            options={"maxiter": 300, "ftol": 1e-12},
        )
        ok = bool(check.ratios(res.x).max() <= 1.0 + 1e-6)
        runs.append({"start": x0.tolist(), "T": float(np.sum(res.x)), "sampled_ok": ok})
        if ok and res.x.sum() < best[0]:
            best = (float(res.x.sum()), np.asarray(res.x, dtype=float))
    dt, worst = _stretch_onto_limits(check, best[1])
    final = check.exact_max(dt)
    return {
        "total_time": float(dt.sum()),
        "intervals": dt.tolist(),
        "max_ratio": {k: float(v) for k, v in zip(("velocity", "acceleration", "jerk",
                                                   "torque"), final, strict=True)},
        "sampled_optimum": best[0],
        "starts": runs,
    }


def csv_torque_ratio(case: RefCase, path: Path) -> tuple[float, FloatArray]:
    """Worst |tau| / limit over the samples of an exported CSV, and per joint (n,)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    col = {name: i for i, name in enumerate(header)}
    pick = [[col[f"{j}_{s}"] for j in case.joint_names] for s in ("pos", "vel", "acc")]
    q, qd, qdd = (body[:, idx] for idx in pick)
    per_joint = (np.abs(ReferenceDynamics(case)(q, qd, qdd)) / case.torque).max(axis=0)
    return float(per_joint.max()), per_joint


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", type=Path, default=CASE)
    parser.add_argument("--starts", type=int, default=12)
    parser.add_argument("--out", type=Path, default=RESULTS / "torque_reference.json")
    args = parser.parse_args(argv)
    case = read_case(args.case)
    start = time.perf_counter()
    result = reference_optimum(case, starts=args.starts)
    result.update(
        case=case.name,
        case_file=str(args.case.relative_to(ROOT)) if args.case.is_relative_to(ROOT)
        else str(args.case),
        method="many-start SLSQP on 120 samples per segment (scipy make_interp_spline, "
        "pinocchio.rnea per sample), stretched onto the limits by bisection against 2000 "
        "samples per segment refined by minimize_scalar",
        wall_time=time.perf_counter() - start,
        script="benchmarks/torque_reference.py",
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"{case.name}: reference T = {result['total_time']:.6f} s "
          f"(max ratios {result['max_ratio']}) in {result['wall_time']:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
