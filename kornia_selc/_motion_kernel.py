"""The geometric check of the tracker (:class:`~kornia_selc.tracker.acceptance.LocalMotionCheck`) as one compiled
loop (numba).

The check runs some forty small tensor operations per frame on ``K`` tracks and their ``k`` nearest neighbours
(distances, the neighbours' search, their motions, the ranked disagreements and the frame's adaptive
threshold), each with a fixed cost; on the ONNX Runtime backend, where numba is installed (the ``onnx`` extra),
the check runs this loop instead, which reads each track's neighbours once. It computes what the torch check
computes, in float64 arithmetic: the neighbours are the ``k`` nearest by exact distance (a tie goes to the
lower row), where the torch check ranks ``torch.cdist``'s float32 distances, so two neighbours at equal
distance may be chosen otherwise; the torch check stays the definition, and the tests hold the two together.

The loop is compiled at its first call and cached on disk by numba (:class:`~kornia_selc._compiled.FirstCall`).
Importing this module imports numba.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import torch

from ._compiled import FirstCall, host_array

__all__ = ["local_motion"]


@numba.njit(cache=True, nogil=True)
def _before(a: float, b: float) -> bool:
    """Whether ``a`` sorts before ``b`` ascending with NaN last (the order of :func:`torch.sort`)."""
    if math.isnan(a):
        return False
    if math.isnan(b):
        return True
    return a < b


# fastmath stays off: a row whose motion is not finite keeps IEEE semantics
@numba.njit(cache=True, nogil=True)
def _local_motion(
    previous: Any,
    motion: Any,
    ok: Any,
    neighbours: int,
    radius: float,
    min_neighbours: int,
    min_agree: int,
    threshold: float,
    relative: float,
    adaptive: float,
    max_growth: float,
    residual: Any,
    reject: Any,
) -> float:
    """``residual (K,)`` (NaN where not judged) and ``reject (K,)`` of the check; returns the frame's threshold."""
    k_rows = previous.shape[0]
    k = min(neighbours, k_rows - 1)
    near = np.empty(k)
    idx = np.empty(k, np.int64)
    idx_all = np.empty((k_rows, k), np.int64)
    accepted = np.zeros((k_rows, k), np.bool_)  # each row's neighbours within the radius that are accepted
    diff = np.empty((k_rows, k))  # the row's motion against theirs
    speed = np.empty(k_rows)
    for i in range(k_rows):
        speed[i] = math.sqrt(motion[i, 0] * motion[i, 0] + motion[i, 1] * motion[i, 1])
    judged = np.zeros(k_rows, np.bool_)
    n_close = np.zeros(k_rows, np.int64)
    kth = np.empty(k_rows)
    ranked = np.empty(k)
    agree_rank = min(min_agree, k) - 1
    order = np.argsort(previous[:, 0], kind="mergesort")  # by x: the search sweeps outwards from each row
    rank = np.empty(k_rows, np.int64)
    for r in range(k_rows):
        rank[order[r]] = r
    for i in range(k_rows):
        # the k nearest other rows by squared distance, a tie to the lower row (a sorted list of k, filled by a
        # sweep outwards in x that stops where the x gap alone exceeds the k-th distance)
        filled = 0
        left, right = rank[i] - 1, rank[i] + 1
        while left >= 0 or right < k_rows:
            gap_left = previous[i, 0] - previous[order[left], 0] if left >= 0 else math.inf
            gap_right = previous[order[right], 0] - previous[i, 0] if right < k_rows else math.inf
            if gap_left <= gap_right:
                j, gap = order[left], gap_left
                left -= 1
            else:
                j, gap = order[right], gap_right
                right += 1
            if filled == k and gap * gap > near[k - 1]:
                break
            dx = previous[i, 0] - previous[j, 0]
            dy = previous[i, 1] - previous[j, 1]
            d = dx * dx + dy * dy
            if filled == k and (d > near[k - 1] or (d == near[k - 1] and j > idx[k - 1])):
                continue
            pos = filled if filled < k else k - 1
            while pos > 0 and (d < near[pos - 1] or (d == near[pos - 1] and j < idx[pos - 1])):
                near[pos] = near[pos - 1]
                idx[pos] = idx[pos - 1]
                pos -= 1
            near[pos] = d
            idx[pos] = j
            if filled < k:
                filled += 1
        n_ok = 0
        count = 0
        for t in range(k):
            j = idx[t]
            idx_all[i, t] = j
            if math.sqrt(near[t]) <= radius:
                count += 1
                if ok[j]:
                    accepted[i, t] = True
                    n_ok += 1
                    ex = motion[i, 0] - motion[j, 0]
                    ey = motion[i, 1] - motion[j, 1]
                    diff[i, t] = math.sqrt(ex * ex + ey * ey)
        n_close[i] = count
        judged[i] = n_ok >= min_neighbours
        # the disagreement with the min_agree-th closest accepted neighbour motion (inf for the others)
        for t in range(k):
            value = diff[i, t] if accepted[i, t] else math.inf
            pos = t
            while pos > 0 and _before(value, ranked[pos - 1]):
                ranked[pos] = ranked[pos - 1]
                pos -= 1
            ranked[pos] = value
        kth[i] = ranked[agree_rank]
        residual[i] = kth[i] if judged[i] else math.nan
    limit = threshold
    if adaptive > 0:
        chosen = np.empty(k_rows)
        m = 0
        for i in range(k_rows):
            if judged[i] and ok[i]:
                chosen[m] = kth[i]
                m += 1
        if m > 0:
            values = np.sort(chosen[:m])  # NaN last
            if not math.isnan(values[m - 1]):  # torch.median of values with a NaN is NaN, which keeps the threshold
                noise = adaptive * values[(m - 1) // 2]  # torch.median: the lower of the two middle values
                limit = min(max(threshold, noise), max_growth * threshold)
    for i in range(k_rows):
        agree = 0
        for t in range(k):
            if accepted[i, t] and diff[i, t] <= limit + relative * max(speed[i], speed[idx_all[i, t]]):
                agree += 1
        if judged[i]:
            reject[i] = agree < min_agree
        else:
            reject[i] = n_close[i] >= min_neighbours
    return limit


_loop = FirstCall(_local_motion, "the geometric check")


def local_motion(
    check: Any, previous: torch.Tensor, motion: torch.Tensor, ok: torch.Tensor, radius: float
) -> tuple[torch.Tensor, torch.Tensor, float]:
    """The rejections :math:`(K,)` bool, the residuals :math:`(K,)` (NaN where a row has too few accepted
    neighbours) and the frame's threshold of ``check`` (a :class:`~kornia_selc.tracker.acceptance.LocalMotionCheck`,
    whose settings it takes) with neighbours within ``radius`` pixels, for rows at ``previous (K,2)`` that moved
    by ``motion (K,2)``, of which ``ok (K,)`` are accepted (CPU tensors, ``K`` at least 2).

    Example:
        >>> from kornia_selc.tracker.acceptance import LocalMotionCheck
        >>> previous = torch.tensor([[0.0, 0.0], [5.0, 0.0], [0.0, 5.0], [5.0, 5.0], [2.0, 2.0]])
        >>> motion = torch.tensor([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [9.0, 9.0]])
        >>> reject, residual, threshold = local_motion(LocalMotionCheck(2.0), previous, motion,
        ...                                            torch.ones(5, dtype=torch.bool), 100.0)
        >>> reject.tolist(), threshold
        ([False, False, False, False, True], 2.0)
    """
    prev = np.ascontiguousarray(host_array(previous), np.float64)
    move = np.ascontiguousarray(host_array(motion), np.float64)
    accepted = np.ascontiguousarray(ok.numpy(), np.bool_)
    k_rows = int(prev.shape[0])
    residual = np.empty(k_rows)
    reject = np.zeros(k_rows, np.bool_)
    counts = (int(check.neighbours), float(radius), int(check.min_neighbours), int(check.min_agree))
    bounds = (float(check.threshold), float(check.relative), float(check.adaptive), float(check.max_growth))
    limit = _loop(prev, move, accepted, *counts, *bounds, residual, reject)
    return torch.from_numpy(reject), torch.from_numpy(residual).to(previous.dtype), float(limit)
