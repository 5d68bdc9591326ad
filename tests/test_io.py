"""Tests of hstraj.io.atomic: atomic writes leave either the complete new file or nothing."""

from __future__ import annotations

import os
import stat

import pytest

from hstraj.errors import OutputError
from hstraj.io.atomic import atomic_path, atomic_write_bytes, atomic_write_text


def test_text_and_bytes_written_completely(tmp_path):
    target = tmp_path / "a.txt"
    assert atomic_write_text(target, "héllo\r\nworld\n") == target
    assert target.read_bytes() == "héllo\r\nworld\n".encode()
    atomic_write_bytes(target, b"\x00\x01")  # replaces
    assert target.read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_new_file_gets_normal_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "p.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "p.txt").stat().st_mode) == 0o644


def test_writer_raising_midway_leaves_no_file_and_no_temp(tmp_path):
    target = tmp_path / "plot.png"
    with pytest.raises(OutputError, match="plot.png") as info:
        with atomic_path(target) as temp:
            assert temp.parent == tmp_path and temp.suffix == ".png"
            temp.write_bytes(b"half a file")
            raise RuntimeError("disk on fire")
    assert "disk on fire" in str(info.value)
    assert isinstance(info.value.__cause__, RuntimeError)
    assert list(tmp_path.iterdir()) == []


def test_writer_raising_keeps_old_content(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old")
    with pytest.raises(OutputError):
        with atomic_path(target) as temp:
            temp.write_text("new but broken")
            raise ValueError("boom")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_keyboard_interrupt_cleans_up_and_propagates(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(tmp_path / "k.txt") as temp:
            temp.write_text("x")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_parent_is_a_regular_file(tmp_path):
    # works as root too (chmod does not stop root; a file cannot hold children for anyone)
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OutputError, match="regular file") as info:
        atomic_write_text(blocker / "x.json", "{}")
    assert str(blocker / "x.json") in str(info.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_missing_folder_says_create_it(tmp_path):
    with pytest.raises(OutputError, match="does not exist; create it"):
        atomic_write_text(tmp_path / "missing" / "x.txt", "x")


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores folder permissions")
def test_read_only_folder_says_how_to_fix(tmp_path):  # pragma: no cover - non-root only
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        with pytest.raises(OutputError, match="not writable; change its permissions"):
            atomic_write_text(folder / "x.txt", "x")
    finally:
        folder.chmod(0o700)


def test_target_is_a_folder(tmp_path):
    with pytest.raises(OutputError, match="existing folder"):
        atomic_write_text(tmp_path, "x")
    assert list(tmp_path.iterdir()) == []


def test_bad_data_types_and_encoding(tmp_path):
    with pytest.raises(OutputError, match="must be bytes"):
        atomic_write_bytes(tmp_path / "b", "text")  # type: ignore[arg-type]
    with pytest.raises(OutputError, match="must be str"):
        atomic_write_text(tmp_path / "t", b"bytes")  # type: ignore[arg-type]
    with pytest.raises(OutputError, match="cannot encode"):
        atomic_write_text(tmp_path / "t", "ü", encoding="ascii")
    assert list(tmp_path.iterdir()) == []


def test_permission_denied_message_as_root_too(tmp_path, monkeypatch):
    """Root cannot be denied by chmod, so the kernel's EACCES is simulated at os.open."""
    import errno

    real_open = os.open

    def denied(path, flags, *args, **kwargs):
        if flags & os.O_CREAT:
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", denied)
    with pytest.raises(OutputError, match=r"not writable; change its permissions \(e\.g\. chmod"):
        atomic_write_text(tmp_path / "x.txt", "x")
    monkeypatch.undo()
    assert list(tmp_path.iterdir()) == []
