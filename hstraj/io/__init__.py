"""Files in and out: case files, atomic writes, the output folder of a plan.

Modules: :mod:`~hstraj.io.case` (`load_case`, `Case`), :mod:`~hstraj.io.atomic` (atomic
writes), :mod:`~hstraj.io.outputs` (`write_outputs`).
"""
