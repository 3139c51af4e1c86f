"""The first call of a numba-compiled loop of the ONNX Runtime backend: once per process, under a lock, and logged.

numba compiles a loop at its first call (a few seconds) and caches it on disk (``__pycache__`` beside the
module, or numba's cache folder where that is read-only), so a later process loads it instead. Either is said
once on the ``kornia_selc.backends`` logger (level INFO), as the exports of the graphs are. Importing this
module does not import numba.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any, Callable

__all__ = ["FirstCall"]

logger = logging.getLogger("kornia_selc.backends")


class FirstCall:
    """A numba dispatcher whose first call (compilation, or loading from numba's cache) runs once, under a lock,
    and is logged as ``"<what>'s loop compiled by numba ..."`` or ``"... loaded from numba's cache ..."``.

    Args:
        loop: the ``numba.njit(cache=True)`` function.
        what: what the log names, e.g. ``"the photometric step"``.

    Example:
        >>> import numba
        >>> double = FirstCall(numba.njit(cache=False)(lambda x: 2 * x), "the doubling")
        >>> double(21), double.ready
        (42, True)
    """

    def __init__(self, loop: Callable[..., Any], what: str) -> None:
        self.loop = loop
        self.what = what
        self.ready = False
        self._lock = threading.Lock()

    def __call__(self, *args: Any) -> Any:
        if self.ready:
            return self.loop(*args)
        with self._lock:
            t0 = time.perf_counter()
            out = self.loop(*args)
            if not self.ready:
                stats = getattr(self.loop, "stats", None)
                loaded = stats is not None and stats.cache_hits and not stats.cache_misses
                how = "loaded from numba's cache" if loaded else "compiled by numba (cached on disk for later runs)"
                logger.info("%s's loop %s in %.1f s", self.what, how, time.perf_counter() - t0)
                self.ready = True
        return out
