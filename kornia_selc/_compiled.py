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

import numpy as np
import torch

from ._graph import in_graph

__all__ = ["FirstCall", "host_array", "inference_loops"]

logger = logging.getLogger("kornia_selc.backends")


def host_array(tensor: torch.Tensor) -> np.ndarray:
    """``tensor.numpy()`` of a CPU tensor, the same memory, through ``detach`` only where the tensor keeps a
    gradient: a ``detach`` is a dispatched operation (about a microsecond), and the loops' wrappers pass some
    250 tensors a frame of the tracker, almost all of them without a gradient.

    Example:
        >>> x = torch.ones(2, requires_grad=True)
        >>> host_array(x).tolist(), host_array(torch.zeros(2)).tolist()
        ([1.0, 1.0], [0.0, 0.0])
    """
    return (tensor.detach() if tensor.requires_grad else tensor).numpy()


def inference_loops(*floats: torch.Tensor, others: tuple[torch.Tensor, ...] = ()) -> bool:
    """Whether numba's loops may stand in for the tensor code of an operation on ``floats`` (and the CPU tensors
    ``others``, e.g. integer centres): in inference mode (no gradient is kept), all of ``floats`` float32 and all
    tensors on the CPU, where :func:`~kornia_selc.backends.use_numba` holds, outside a traced graph. The tensor
    code stays the definition (gradients, other devices and dtypes, export).

    Example:
        >>> x = torch.zeros(2)
        >>> inference_loops(x)
        False
        >>> with torch.inference_mode():
        ...     inference_loops(x.double())
        False
    """
    if not torch.is_inference_mode_enabled():
        return False
    if any(t.dtype != torch.float32 or t.device.type != "cpu" for t in floats):
        return False
    if any(t.device.type != "cpu" for t in others):
        return False
    from .backends import use_numba  # here: the backends module imports the modules that call this

    return use_numba() and not in_graph()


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
