"""Robot kinematics: the URDF checks, the Pinocchio robot, inverse kinematics, D-H tables.

Modules: :mod:`~hstraj.kinematics.urdf` (URDF safety and source resolution),
:mod:`~hstraj.kinematics.robot` (`Robot`, `load_robot`), :mod:`~hstraj.kinematics.ik`
(`solve_ik`, `pose_from_xyz_rpy`), :mod:`~hstraj.kinematics.dh` (plain D-H forward
kinematics). Only this package imports Pinocchio.
"""
