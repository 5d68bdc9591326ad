"""Robots of the example-robot-data package by name, read from its files (no loaders needed).

example-robot-data installs its URDFs and meshes under ``<prefix>/share/example-robot-data/
robots/``; its Python loaders (the separate ``example-robot-data-loaders`` package, which pins
one example-robot-data version and so made pip download two) only add a name table on top.
This module keeps that table: a name is one of the loaders' names below (``ur5``, ``panda``,
...), the stem of any URDF of the package (``ur5_robot``), or a path inside its robots folder
(``ur_description/urdf/ur5_robot.urdf``). Nothing here imports Pinocchio: `load_robot`
builds the model from the file.
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

from hstraj.errors import RobotError

__all__ = ["example_robot_names", "example_robot_urdf"]

_DIST = "example-robot-data"
_ROBOTS = Path("cmeel.prefix") / "share" / "example-robot-data" / "robots"
_INSTALL_HINT = "pip install 'hstraj[examples]' (or pip install example-robot-data)"

# The names of example-robot-data-loaders 5.0.0 (robots_loader.ROBOTS) for URDF robots, and
# their files relative to the robots folder. A name whose file the installed version lacks is
# not offered.
_NAMES = {
    "a1": "a1_description/urdf/a1.urdf",
    "alex_nub_hands": "alex_description/urdf/alex_nub_hands.urdf",
    "alex_psyonic_hands": "alex_description/urdf/alex_psyonic_hands.urdf",
    "alex_sake_hands": "alex_description/urdf/alex_sake_hands.urdf",
    "alexander": "alexander_description/urdf/alexander_v1.lowerBodyOnly.urdf",
    "allegro_left_hand": "allegro_hand_description/urdf/allegro_left_hand.urdf",
    "allegro_right_hand": "allegro_hand_description/urdf/allegro_right_hand.urdf",
    "anymal": "anymal_b_simple_description/robots/anymal.urdf",
    "anymal_c": "anymal_c_simple_description/urdf/anymal.urdf",
    "anymal_kinova": "anymal_b_simple_description/robots/anymal-kinova.urdf",
    "asr_twodof": "asr_twodof_description/urdf/TwoDofs.urdf",
    "b1": "b1_description/urdf/b1.urdf",
    "b1_z1": "b1_description/urdf/b1-z1.urdf",
    "baxter": "baxter_description/urdf/baxter.urdf",
    "bluevolta_bravo7_gripper": "bluevolta_description/urdf/bluevolta_bravo7_gripper.urdf",
    "bluevolta_bravo7_no_ee": "bluevolta_description/urdf/bluevolta_bravo7_no_ee.urdf",
    "bolt": "bolt_description/robots/bolt.urdf",
    "borinot": "borinot_description/urdf/borinot_flying_arm_2.urdf",
    "bravo7_gripper": "bravo7_description/urdf/bravo7_gripper.urdf",
    "bravo7_no_ee": "bravo7_description/urdf/bravo7_no_ee.urdf",
    "centauro": "centauro_description/urdf/centauro.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
    "double_pendulum_continuous": (
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf"
    ),
    "double_pendulum_simple": "double_pendulum_description/urdf/double_pendulum_simple.urdf",
    "falcon_bravo7_gripper": "falcon_description/urdf/falcon_bravo7_gripper.urdf",
    "falcon_bravo7_no_ee": "falcon_description/urdf/falcon_bravo7_no_ee.urdf",
    "finger_edu": "finger_edu_description/robots/finger_edu.urdf",
    "g1": "g1_description/urdf/g1_29dof_rev_1_0.urdf",
    "g1_with_hands": "g1_description/urdf/g1_29dof_with_hand_rev_1_0.urdf",
    "go1": "go1_description/urdf/go1.urdf",
    "go2": "go2_description/urdf/go2.urdf",
    "hector": "hector_description/robots/quadrotor_base.urdf",
    "hextilt": "hextilt_description/urdf/hextilt_flying_arm_5.urdf",
    "human": "human_description/robots/human.urdf",
    "hyq": "hyq_description/robots/hyq_no_sensors.urdf",
    "icub": "icub_description/robots/icub.urdf",
    "icub_reduced": "icub_description/robots/icub_reduced.urdf",
    "iris": "iris_description/robots/iris_simple.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "laikago": "laikago_description/urdf/laikago.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    "panda_collision": "panda_description/urdf/panda_collision.urdf",
    "pr2": "pr2_description/urdf/pr2.urdf",
    "quadruped": "quadruped_description/urdf/quadruped.urdf",
    "romeo": "romeo_description/urdf/romeo.urdf",
    "simple_humanoid": "simple_humanoid_description/urdf/simple_humanoid.urdf",
    "simple_humanoid_classical": "simple_humanoid_description/urdf/simple_humanoid_classical.urdf",
    "so100": "so_arm_description/urdf/so100.urdf",
    "so101": "so_arm_description/urdf/so101.urdf",
    "solo12": "solo_description/robots/solo12.urdf",
    "solo8": "solo_description/robots/solo.urdf",
    "talos": "talos_data/robots/talos_reduced.urdf",
    "talos_arm": "talos_data/robots/talos_left_arm.urdf",
    "talos_box": "talos_data/robots/talos_reduced_box.urdf",
    "talos_full": "talos_data/robots/talos_full_v2.urdf",
    "talos_full_box": "talos_data/robots/talos_full_v2_box.urdf",
    "talos_legs": "talos_data/robots/talos_reduced.urdf",
    "tiago": "tiago_description/robots/tiago.urdf",
    "tiago_dual": "tiago_description/robots/tiago_dual.urdf",
    "tiago_no_hand": "tiago_description/robots/tiago_no_hand.urdf",
    "tiago_pro": "tiago_pro_description/robots/tiago_pro.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "ur10_limited": "ur_description/urdf/ur10_joint_limited_robot.urdf",
    # The loaders map "ur3" to the UR5 file (a copy-paste slip); the UR3's own file it is.
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur3_gripper": "ur_description/urdf/ur3_gripper.urdf",
    "ur3_limited": "ur_description/urdf/ur3_joint_limited_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur5_gripper": "ur_description/urdf/ur5_gripper.urdf",
    "ur5_limited": "ur_description/urdf/ur5_joint_limited_robot.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "z1": "z1_description/urdf/z1.urdf",
}


def _robots_dir() -> Path:
    """The installed ``.../share/example-robot-data/robots`` folder."""
    try:
        dist = importlib.metadata.distribution(_DIST)
    except importlib.metadata.PackageNotFoundError:
        raise RobotError(
            f"'example-robot-data:' robots need the example-robot-data package: {_INSTALL_HINT}"
        ) from None
    folder = Path(str(dist.locate_file(_ROBOTS)))
    if not folder.is_dir():
        raise RobotError(
            f"example-robot-data {dist.version} has no robots folder at {folder}; reinstall it: "
            f"{_INSTALL_HINT}"
        )
    return folder


def example_robot_names() -> list[str]:
    """Names of the example-robot-data robots installed (the loaders' names), sorted."""
    robots = _robots_dir()
    return sorted(name for name, rel in _NAMES.items() if (robots / rel).is_file())


def example_robot_urdf(name: str) -> tuple[Path, list[Path]]:
    """URDF file and package folder of an example-robot-data robot.

    Args:
        name: a loaders' name (``ur5``, ``panda``), a URDF file stem of the package
            (``ur5_robot``) or a path inside its robots folder.

    Returns:
        The URDF path, and the folders ``package://`` mesh names resolve in (its URDFs name
        ``package://example-robot-data/robots/...``: the folder above the package's).

    Raises:
        RobotError: the package is not installed, or no robot has that name (the message
            lists the names there are).
    """
    robots = _robots_dir()
    package_dirs = [robots.parent.parent.resolve()]
    candidates: list[Path] = []
    if name in _NAMES:
        candidates.append(robots / _NAMES[name])
    if name.endswith(".urdf") and ".." not in Path(name).parts and not Path(name).is_absolute():
        candidates.append(robots / name)
    for path in candidates:
        if path.is_file():
            return path, package_dirs
    if name and "/" not in name:
        by_stem = sorted(robots.glob(f"*/*/{name}.urdf"))
        if len(by_stem) == 1:
            return by_stem[0], package_dirs
    raise RobotError(
        f"example-robot-data has no robot '{name}'; it has: {', '.join(example_robot_names())} "
        "(or name any of its URDF files, e.g. 'ur_description/urdf/ur5_robot.urdf')"
    )
