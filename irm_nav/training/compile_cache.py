"""JAX's persistent compilation cache, on by default for `train`, `evaluate` and `sweep`.

A compiled program is written to the cache folder, keyed by its computation, the compiler
options and the device; a later run that builds the same program (same config, same
shapes) loads it instead of compiling it, so a second identical run starts in seconds.
Every program is cached, however quick it compiled (min compile time 0), so that nothing
compiled before is compiled again. What it costs on disk is in docs/PERFORMANCE.md.

The folder: `CACHE=<folder>` on the command line, else the IRM_NAV_CACHE variable, else
~/.cache/irm_nav/jax (under $XDG_CACHE_HOME when set); `CACHE=off` (or IRM_NAV_CACHE=off)
turns it off. `CompileCounter` counts, while it is open, the programs compiled and those
loaded from the cache (JAX's monitoring events), for the logs and the tests.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import jax

ENV_VAR = "IRM_NAV_CACHE"
OFF = "off"


def default_folder() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "irm_nav" / "jax"


def enable(setting: str | None = None) -> Path | None:
    """Turns the cache on in `setting` (a folder), or off ("off"); None: IRM_NAV_CACHE, else
    the default folder. Returns the folder, or None when off. Call before compiling."""
    setting = setting or os.environ.get(ENV_VAR) or str(default_folder())
    if setting.lower() == OFF:
        jax.config.update("jax_enable_compilation_cache", False)
        return None
    folder = Path(setting).expanduser()
    folder.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder


@contextlib.contextmanager
def disabled():
    """The cache off inside the block (a benchmark of compile times), as it was after."""
    was = jax.config.jax_enable_compilation_cache
    jax.config.update("jax_enable_compilation_cache", False)
    try:
        yield
    finally:
        jax.config.update("jax_enable_compilation_cache", was)


def active_folder() -> str | None:
    """The folder in use, or None when the cache is off."""
    if not jax.config.jax_enable_compilation_cache:
        return None
    return jax.config.jax_compilation_cache_dir


def folder_size(folder: Path | None) -> int:
    """Bytes the cache folder holds (0 when off)."""
    if folder is None or not Path(folder).is_dir():
        return 0
    return sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file())


class CompileCounter:
    """Counts programs that went through the persistent cache while open: `requests`
    (compilations that looked in the cache) and `hits` (loaded from it); `compiled` =
    requests - hits were compiled now."""

    _EVENTS = {"/jax/compilation_cache/compile_requests_use_cache": "requests", "/jax/compilation_cache/cache_hits": "hits"}

    def __init__(self):
        self.requests = self.hits = 0
        self._open = False

    def __enter__(self) -> "CompileCounter":
        self._open = True
        if not getattr(CompileCounter, "_registered", False):
            jax.monitoring.register_event_listener(CompileCounter._dispatch)
            CompileCounter._registered = True
        CompileCounter._active = [*getattr(CompileCounter, "_active", []), self]
        return self

    def __exit__(self, *exc) -> None:
        self._open = False
        CompileCounter._active = [c for c in CompileCounter._active if c is not self]

    @staticmethod
    def _dispatch(event: str, **kwargs) -> None:
        name = CompileCounter._EVENTS.get(event)
        if name:
            for counter in getattr(CompileCounter, "_active", []):
                setattr(counter, name, getattr(counter, name) + 1)

    @property
    def compiled(self) -> int:
        return self.requests - self.hits

    def summary(self) -> dict:
        return {"programs": self.requests, "from_cache": self.hits, "compiled": self.compiled}
