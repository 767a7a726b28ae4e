"""irm_nav: TD3 with an intrinsic reward mechanism for P3DX lidar navigation in MJX."""

import contextlib as _contextlib
import io as _io
import sys as _sys


def _import_mjx_quietly() -> None:
    """MJX probes for its optional Warp backend on import and prints a line per missing
    package; the JAX backend this project uses needs neither. Those two lines are dropped,
    anything else MJX prints is passed on (and errors raise as usual)."""
    if "mujoco.mjx" in _sys.modules:
        return
    captured = _io.StringIO()
    try:
        with _contextlib.redirect_stdout(captured):
            import mujoco.mjx  # noqa: F401
    finally:
        probe = ("Failed to import warp: No module named 'warp'", "Failed to import mujoco_warp: No module named 'warp'")
        for line in captured.getvalue().splitlines():
            if line not in probe:
                print(line)


_import_mjx_quietly()
