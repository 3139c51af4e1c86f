"""CPU thread counts of the commands and of training: one default, one bound, one place that sets them.

The work of one frame (a few hundred small patches) or one training step is small, so extra intra-op threads
gain little on an idle machine and lose a lot on a busy one: OpenMP threads spin-wait for each other, and when
another process holds a core the whole frame waits for the slowest one. Measured on 2 cores beside other
jobs, ``kornia-selc demo`` took 387 ms per frame with one thread and 3,888 ms with two. The commands and
training therefore run one thread unless told otherwise (``--threads N``, the training setting ``threads``, or
``OMP_NUM_THREADS`` in the environment, as ``torchrun`` sets it).
"""

from __future__ import annotations

import contextlib
import os
from typing import Iterator, Optional

from ._checks import check_range

__all__ = ["check_threads", "default_threads", "max_threads", "set_threads", "torch_threads"]


def max_threads() -> int:
    """The most threads a command may ask for: the CPUs this process may run on.

    Example:
        >>> max_threads() >= 1
        True
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS / Windows
        return max(1, os.cpu_count() or 1)


def default_threads() -> int:
    """``OMP_NUM_THREADS`` when it is a whole number in ``[1, max_threads()]``, else 1.

    Example:
        >>> 1 <= default_threads() <= max_threads()
        True
    """
    text = os.environ.get("OMP_NUM_THREADS", "").strip()
    if text.isdigit() and 1 <= int(text) <= max_threads():
        return int(text)
    return 1


def check_threads(threads: object, name: str) -> int:
    """Check a thread count: a whole number in ``[1, max_threads()]`` (more threads than CPUs only slow the work
    down, and a huge count crashes OpenMP). Returns it as an int.

    Example:
        >>> check_threads(1, "threads")
        1
    """
    return int(check_range(threads, name, 1, max_threads(), integer=True))


def set_threads(threads: Optional[int], name: str = "threads") -> int:
    """Set torch's intra-op and OpenCV's thread counts to ``threads`` (``None``: :func:`default_threads`).

    Args:
        threads: the count, in ``[1, max_threads()]``.
        name: the argument's name in the error message.

    Returns:
        the count set.

    Raises:
        ValueRangeError: ``threads`` is outside ``[1, max_threads()]`` (more threads than CPUs only slow the
            work down, and a huge count crashes OpenMP).
        DTypeError: ``threads`` is not a whole number.

    Example:
        >>> import torch
        >>> before = torch.get_num_threads()
        >>> set_threads(1), torch.get_num_threads()
        (1, 1)
        >>> _ = set_threads(before)
    """
    import cv2
    import torch

    count = check_threads(default_threads() if threads is None else threads, name)
    torch.set_num_threads(count)
    cv2.setNumThreads(count)
    return count


@contextlib.contextmanager
def torch_threads(threads: Optional[int]) -> Iterator[None]:
    """torch's intra-op thread count set to ``threads`` inside the block and restored after it (``None``: left as
    it is). The count is process-wide: torch work of other threads during the block runs with it too.

    Example:
        >>> import torch
        >>> before = torch.get_num_threads()
        >>> with torch_threads(1):
        ...     torch.get_num_threads()
        1
        >>> torch.get_num_threads() == before
        True
    """
    import torch

    if threads is None or int(threads) == torch.get_num_threads():
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(int(threads))
    try:
        yield
    finally:
        torch.set_num_threads(before)
