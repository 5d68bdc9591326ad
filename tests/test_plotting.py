"""Tests of hstraj.viz.plotting: files, layout, limit lines, via markers, literal names."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from types import SimpleNamespace

import numpy as np
import pytest

from hstraj.errors import OutputError
from hstraj.timing.limits import Limits
from hstraj.trajectory import Trajectory
from hstraj.viz.plotting import plot_comparison, plot_profiles

from .test_trajectory import NAMES, make_spline

V = np.array([100.0, 95.0, 100.0, 150.0, 130.0, 110.0])  # deg/s
A = np.array([60.0, 60.0, 75.0, 70.0, 90.0, 80.0])
J = np.array([60.0, 66.0, 85.0, 70.0, 75.0, 70.0])
LO = np.array([-185.0, -60.0, -132.0, -360.0, -125.0, -360.0])
HI = np.array([185.0, 76.0, 180.0, 360.0, 125.0, 360.0])
LIMITS = Limits(np.radians(V), np.radians(A), np.radians(J), np.radians(LO), np.radians(HI))


@pytest.fixture(scope="module")
def trajs():
    (cubic, _, _), (quintic, q_via, _) = make_spline(3), make_spline(5)
    return Trajectory(cubic, NAMES), Trajectory(quintic, NAMES), q_via


def _lines(ax, gid):
    """Lines whose gid is ``gid``, or starts with it when it ends with ':'."""
    return [
        ln
        for ln in ax.get_lines()
        if (str(ln.get_gid()).startswith(gid) if gid.endswith(":") else ln.get_gid() == gid)
    ]


def _check_png_svg(stem):
    from PIL import Image

    png, svg = stem.with_name(stem.name + ".png"), stem.with_name(stem.name + ".svg")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(png) as img:
        img.verify()
    with Image.open(png) as img:
        assert img.size[0] > 1000 and img.size[1] > 600
    root = ET.parse(svg).getroot()
    assert root.tag.endswith("svg")
    leftovers = [p for p in png.parent.iterdir() if p.name.startswith(".")]
    assert leftovers == []


def test_profiles_layout_limits_and_files(trajs, tmp_path):
    _, quintic, q_via = trajs
    result = SimpleNamespace(
        trajectory=quintic, limits=LIMITS, case_name="qh165", spline="quintic", method="nhs"
    )
    fig = plot_profiles(result, path=tmp_path / "profiles.png", formats=("png", "svg"))
    _check_png_svg(tmp_path / "profiles")
    assert len(fig.axes) == 4 * 6
    axes = np.array(fig.axes).reshape(4, 6)
    assert f"T = {quintic.duration:.4f} s" in fig.get_suptitle()
    assert "qh165" in fig.get_suptitle() and "nhs" in fig.get_suptitle()
    for i, (quantity, limit) in enumerate((("velocity", V), ("acceleration", A), ("jerk", J))):
        assert "°" in axes[i + 1, 0].get_ylabel()
        for j in range(6):
            lines = _lines(axes[i + 1, j], f"limit:{quantity}")
            assert len(lines) == 2
            assert all(ln.get_linestyle() == "--" for ln in lines)
            values = sorted(float(ln.get_ydata()[0]) for ln in lines)
            np.testing.assert_allclose(values, [-limit[j], limit[j]], rtol=1e-12)
    for j in range(6):
        pos = axes[0, j]
        values = sorted(float(ln.get_ydata()[0]) for ln in _lines(pos, "limit:position"))
        np.testing.assert_allclose(values, [LO[j], HI[j]], rtol=1e-12)
        (via,) = _lines(pos, "via_points")
        np.testing.assert_allclose(via.get_xdata(), quintic.via_times, atol=1e-12)
        np.testing.assert_allclose(via.get_ydata(), np.degrees(q_via[:, j]), atol=1e-8)
        for row in range(4):
            (via_lines,) = [c for c in axes[row, j].collections if c.get_gid() == "via"]
            xs = sorted(float(seg[0, 0]) for seg in via_lines.get_segments())
            np.testing.assert_allclose(xs[: len(quintic.via_times)], quintic.via_times)
        # the drawn curve is the trajectory in degrees
        (profile,) = _lines(axes[2, j], "profile")
        t = np.asarray(profile.get_xdata())
        np.testing.assert_allclose(
            profile.get_ydata(), np.degrees(quintic(t, 2)[:, j]), rtol=1e-12, atol=1e-12
        )
        assert t[0] == 0.0 and t[-1] == quintic.duration
    assert axes[0, 0].get_ylabel() == "position [°]"
    assert axes[3, 0].get_ylabel() == "jerk [°/s³]"


def test_profiles_of_bare_trajectory_without_limits(trajs):
    cubic, _, _ = trajs
    fig = plot_profiles(cubic)
    assert len(fig.axes) == 24
    assert all(not _lines(ax, "limit:") for ax in fig.axes)
    assert "cubic" in fig.get_suptitle()


def test_cubic_jerk_drawn_as_steps(trajs):
    cubic, _, _ = trajs
    fig = plot_profiles(cubic, LIMITS)
    (jerk,) = _lines(fig.axes[3 * 6], "profile")
    y = np.asarray(jerk.get_ydata())
    pieces = np.unique(np.round(y, 6))
    # piecewise constant: one value per knot interval, no ramps between them
    assert len(pieces) == len(cubic.via_times) - 1


def test_names_are_plain_text_not_mathtext(trajs, tmp_path):
    import matplotlib

    spline, _, _ = make_spline(5)
    names = ("$\\alpha$", "a_b", "j3", "j4", "j5", "$x")
    traj = Trajectory(spline, names)
    fig = plot_profiles(traj, LIMITS, title="case $T$")
    with matplotlib.rc_context({"svg.fonttype": "none"}):
        fig.savefig(tmp_path / "n.svg", format="svg")
    text = (tmp_path / "n.svg").read_text()
    assert "$\\alpha$" in text and "case $T$" in text and "$x" in text


def test_comparison_two_styles_and_legend(trajs, tmp_path):
    cubic, quintic, _ = trajs
    results = [
        SimpleNamespace(trajectory=cubic, spline="cubic", limits=LIMITS, case_name="qh165"),
        SimpleNamespace(trajectory=quintic, spline="quintic", limits=LIMITS, case_name="qh165"),
    ]
    fig = plot_comparison(results, tmp_path / "comparison", formats=["png", "svg"])
    _check_png_svg(tmp_path / "comparison")
    assert len(fig.axes) == 24
    for ax in fig.axes:
        profiles = _lines(ax, "profile:")
        assert len(profiles) == 2
        assert profiles[0].get_linestyle() != profiles[1].get_linestyle()
        assert profiles[0].get_xdata()[-1] == pytest.approx(cubic.duration)
        assert profiles[1].get_xdata()[-1] == pytest.approx(quintic.duration)
    np.testing.assert_allclose(
        sorted(float(ln.get_ydata()[0]) for ln in _lines(fig.axes[6], "limit:velocity")),
        [-V[0], V[0]],
    )
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == [
        f"cubic:  T = {cubic.duration:.4f} s",
        f"quintic:  T = {quintic.duration:.4f} s",
    ]


def test_comparison_rejects_different_joints(trajs):
    cubic, _, _ = trajs
    spline, _, _ = make_spline(5)
    other = Trajectory(spline, ("a", "b", "c", "d", "e", "f"))
    with pytest.raises(OutputError, match="different joints"):
        plot_comparison([cubic, other])
    with pytest.raises(OutputError, match="1 to 4"):
        plot_comparison([])


def test_limits_of_wrong_size_and_bad_object(trajs):
    cubic, _, _ = trajs
    small = Limits(np.ones(5), np.ones(5), np.ones(5))
    with pytest.raises(OutputError, match="5 joints"):
        plot_profiles(cubic, small)
    with pytest.raises(OutputError, match="PlanResult or a Trajectory"):
        plot_profiles(object())


def test_unwritable_plot_path_leaves_nothing(trajs, tmp_path):
    cubic, _, _ = trajs
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OutputError, match="regular file"):
        plot_profiles(cubic, LIMITS, path=blocker / "p.png")
    assert [p.name for p in tmp_path.iterdir()] == ["file"]


def test_a_joint_that_barely_moves_is_a_flat_line(tmp_path):
    # issue 12 item 8: rounding noise (1e-12 rad here) is not drawn as motion with an
    # offset label; the joint is a flat line at its value.
    from hstraj.spline.piecewise import interpolate

    q_via = np.zeros((4, 6))
    q_via[:, 0] = np.radians([0.0, 40.0, -20.0, 10.0])
    q_via[:, 1] = 0.3 + np.array([0.0, 1e-12, -1e-12, 0.0])  # joint 2 barely moves
    traj = Trajectory(interpolate(q_via, [1.0, 0.7, 1.2], degree=5), NAMES)
    for limits in (LIMITS, None):
        fig = plot_profiles(traj, limits)
        fig.canvas.draw()
        for row in range(4):
            ax = fig.axes[row * 6 + 1]
            (line,) = _lines(ax, "profile")
            y = np.asarray(line.get_ydata())
            assert np.ptp(y) == 0.0, (row, np.ptp(y))
            assert ax.yaxis.get_offset_text().get_text() == "", row
            low, high = ax.get_ylim()
            assert high - low > 1e-3  # a readable scale, not one of 1e-10 degrees
        np.testing.assert_allclose(_lines(fig.axes[1], "profile")[0].get_ydata(),
                                   np.degrees(0.3), rtol=1e-12)
        # joint 1 moves: still drawn as it is
        assert np.ptp(_lines(fig.axes[0], "profile")[0].get_ydata()) > 50.0


def test_names_the_font_cannot_show_warn_nothing(trajs, tmp_path):
    # issue 12 item 8: a CJK or emoji case name: no "Glyph ... missing" warning.
    import warnings

    _, quintic, _ = trajs
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = plot_profiles(quintic, LIMITS, title="焊接-ラ 😀 case", path=tmp_path / "p.png")
    assert "case" in fig.get_suptitle() and (tmp_path / "p.png").is_file()


def test_png_by_default_svg_on_request(trajs, tmp_path):
    # issue 12 item 6: one PNG unless SVG is asked for (an SVG costs as much as the PNG).
    _, quintic, _ = trajs
    plot_profiles(quintic, LIMITS, path=tmp_path / "a.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png"]
    plot_profiles(quintic, LIMITS, path=tmp_path / "b", formats=("svg",))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png", "b.svg"]
    with pytest.raises(OutputError, match="formats"):
        plot_profiles(quintic, LIMITS, path=tmp_path / "c", formats=("pdf",))
