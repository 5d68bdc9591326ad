"""numba's set-up (hstraj.spline.jit): where the compiled kernels are cached, and when numba loads.

Each check runs in a fresh interpreter (numba reads its cache folder once, at import), with
the environment under test; the compiled function is a small one defined in a temporary
module, so that the test compiles in well under a second.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PROBE = textwrap.dedent(
    """
    import json, os, sys
    sys.path.insert(0, sys.argv[1])
    import hstraj.spline.jit as jit
    import numba
    import probe_module
    value = probe_module.double(2.0)
    print(json.dumps({"env": os.environ.get("NUMBA_CACHE_DIR"), "config": numba.config.CACHE_DIR,
                      "value": value}))
    """
)


def _run(tmp_path: Path, env_update: dict[str, str | None]) -> dict[str, object]:
    module_dir = tmp_path / "module"
    module_dir.mkdir(exist_ok=True)
    (module_dir / "probe_module.py").write_text(
        "from hstraj.spline.jit import njit\n\n\n@njit\ndef double(x):\n    return 2.0 * x\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    for key, value in env_update.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    proc = subprocess.run(
        [sys.executable, "-c", PROBE, str(module_dir)], env=env, capture_output=True,
        text=True, timeout=120, check=False,
    )
    assert proc.returncode == 0, proc.stderr
    out: dict[str, object] = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["value"] == 4.0
    return out


def _cached_files(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.suffix in (".nbi", ".nbc")]


def test_cache_goes_to_the_users_cache_folder(tmp_path: Path) -> None:
    home = tmp_path / "home"
    home.mkdir()
    out = _run(tmp_path, {"HOME": str(home)})
    want = home / ".cache" / "hstraj" / "numba"
    assert out["env"] == str(want)
    assert out["config"] == str(want)
    assert _cached_files(want), "nothing was cached in the user's cache folder"


def test_xdg_cache_home_is_honoured(tmp_path: Path) -> None:
    xdg = tmp_path / "xdg"
    out = _run(tmp_path, {"HOME": str(tmp_path), "XDG_CACHE_HOME": str(xdg)})
    want = xdg / "hstraj" / "numba"
    assert out["config"] == str(want)
    assert _cached_files(want)


def test_the_users_own_numba_cache_dir_wins(tmp_path: Path) -> None:
    own = tmp_path / "mine"
    out = _run(tmp_path, {"HOME": str(tmp_path / "home"), "NUMBA_CACHE_DIR": str(own)})
    assert out["env"] == str(own) and out["config"] == str(own)
    assert _cached_files(own)
    assert not (tmp_path / "home" / ".cache" / "hstraj").exists()


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0,
                    reason="root can write any folder")
def test_unwritable_home_falls_back_to_a_temporary_folder(tmp_path: Path) -> None:
    home = tmp_path / "readonly"
    home.mkdir()
    home.chmod(0o500)
    try:
        out = _run(tmp_path, {"HOME": str(home), "TMPDIR": str(tmp_path)})
    finally:
        home.chmod(0o700)
    assert str(out["config"]).startswith(str(tmp_path / "hstraj-numba-"))


def test_cache_dir_falls_back_when_the_user_folder_cannot_be_made(tmp_path: Path) -> None:
    # A file where the cache folder would go: mkdir fails even for root.
    blocker = tmp_path / "home" / ".cache"
    blocker.parent.mkdir()
    blocker.write_text("not a folder")
    out = _run(tmp_path, {"HOME": str(tmp_path / "home"), "TMPDIR": str(tmp_path)})
    assert str(out["config"]).startswith(str(tmp_path / "hstraj-numba-"))
    assert _cached_files(Path(str(out["config"])))


def test_import_hstraj_does_not_load_numba(tmp_path: Path) -> None:
    code = (
        "import sys, hstraj; hstraj.Limits; hstraj.Boundary; "
        "print('numba' in sys.modules, 'hstraj.spline.jit' in sys.modules)"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120, check=True)
    assert proc.stdout.split() == ["False", "False"]
