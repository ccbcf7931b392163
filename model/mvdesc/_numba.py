"""numba, imported on first use and configured once.

Importing numba costs 0.3-0.5 s per process (measured on this project's machines), which a
process that compiles nothing (a few keypoints described in numpy, ``mvdesc --help``) need not
pay; the modules with compiled kernels keep them in modules of their own, imported when a
kernel is first needed. :func:`available` answers without importing.
"""

from __future__ import annotations

import importlib.util
import os

_ERROR: str | None = None


def available() -> bool:
    """Whether numba can be used here: installed, and not known to fail on import."""
    return _ERROR is None and importlib.util.find_spec("numba") is not None


def error() -> str:
    """Why numba cannot be used here (for messages)."""
    return _ERROR or ("not installed" if importlib.util.find_spec("numba") is None else "")


def launch_threads() -> None:
    """Start numba's parallel thread pool now, where numba imports. Its OpenMP layer sets the
    process's OpenMP thread count when the pool starts, torch's included (they share libgomp), so
    a process that fixes torch's threads starts numba's pool first, then sets them: otherwise the
    first parallel kernel changes torch's threads mid-run (and with them its float sums)."""
    if not available():
        return
    try:
        get()
        from numba.np.ufunc import parallel

        parallel._launch_threads()
    except (ImportError, AttributeError):  # pragma: no cover - a numba without this entry point
        pass


def get():
    """The numba module (imported now if it was not), with OpenMP preferred as its threading
    layer: thread-safe for concurrent callers (a server's worker pool), and it avoids numba's
    warning about an old TBB when one is installed. Raises ImportError where numba is missing
    or broken."""
    global _ERROR
    try:
        import numba
    except Exception as exc:  # pragma: no cover - exercised only where numba is broken
        _ERROR = f"{type(exc).__name__}: {exc}"
        raise ImportError(f"numba cannot be imported ({_ERROR})") from exc
    if "NUMBA_THREADING_LAYER" not in os.environ and getattr(numba.config, "_mvdesc_configured", False) is False:
        numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]
        numba.config._mvdesc_configured = True
    return numba
