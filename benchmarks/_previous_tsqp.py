"""Run tsqp from another commit of hstraj in a child process (`benchmarks/scale.py`'s peer).

``scale.py --previous REV`` exports the package at git revision REV into a temporary folder
(``git archive``) and runs this script there with that folder first on ``sys.path``, so the
previous default method runs side by side with this tree's in one benchmark run, on the same
problems. Input on stdin, one JSON object: ``q`` (n_via, n) [rad], ``degree``, ``limits``
(velocity, acceleration, jerk lists), ``max_evals``, ``time_limit`` [s]. Output on stdout:
``x``, ``nfev``, ``message``, ``wall_time`` [s].
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def main() -> None:
    job = json.load(sys.stdin)
    from hstraj.optimize.tsqp import time_scaled_sqp
    from hstraj.timing.limits import Limits
    from hstraj.timing.problem import TimingProblem

    limits = Limits(*(np.asarray(v, dtype=float) for v in job["limits"]))
    problem = TimingProblem(np.asarray(job["q"], dtype=float), limits, int(job["degree"]))
    problem.segment_ratios(problem.lower[None, :])  # compile the kernel outside the clock
    t0 = time.perf_counter()
    deadline = t0 + float(job["time_limit"])

    def stop(_: object) -> None:
        if time.perf_counter() > deadline:
            raise StopIteration

    res = time_scaled_sqp(problem, max_evals=int(job["max_evals"]), callback=stop)
    json.dump({"x": np.asarray(res.x).tolist(), "nfev": int(res.nfev),
               "message": str(res.message), "wall_time": time.perf_counter() - t0}, sys.stdout)


if __name__ == "__main__":
    main()
