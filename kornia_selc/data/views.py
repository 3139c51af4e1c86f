"""Rendering views of a photo plane: the base photo, one view through a homography, a random placement.

A photo is treated as a textured plane. :func:`make_base` resizes it so that a view fits inside with room to
spare; :func:`render_view` renders the view ``image(x) = base(view @ x)`` with :func:`cv2.warpPerspective`
(pixel centres at integer coordinates; views that shrink the photo are rendered from an area-downsampled
copy, so they do not alias; outside the photo the plane continues as its mirror image).
:class:`PhotoBank` caches the bases of a photo set for the datasets.
"""

from __future__ import annotations

import math
import os
from collections import OrderedDict
from typing import Any, Sequence, Union

import cv2
import numpy as np

from .._checks import check_bool, check_count, check_range
from ..errors import DTypeError, ShapeError, ValueRangeError
from .common import check_rng, check_size
from .photos import PhotoRef, PhotoSource, photo_refs

__all__ = ["PhotoBank", "Photos", "make_base", "random_placement", "render_view"]

#: A photo specification: ``"train"``, ``"eval"``, a photo name, a folder, or a list (see ``photo_refs``).
Photos = Union[str, "os.PathLike[str]", Sequence[PhotoSource]]
Size = tuple[int, int]


def make_base(photo: np.ndarray, image_size: Size, margin: float = 0.5) -> np.ndarray:
    """Resize a photo so that an ``image_size`` view fits inside it with ``margin`` to spare on each axis.

    The photo is scaled by ``max((1 + margin) * H / h, (1 + margin) * W / w)``: area averaging when it
    shrinks, bicubic when it grows. A photo already at that size (within 1 %) is returned unchanged.

    Args:
        photo: ``(h,w)`` or ``(h,w,3)`` float32 image in [0, 1].
        image_size: ``(H, W)`` of the views.
        margin: spare room, as a fraction of the view size.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.views import make_base
        >>> make_base(np.zeros((512, 512), np.float32), (240, 320)).shape
        (480, 480)
    """
    size = check_size(image_size)
    if not isinstance(photo, np.ndarray) or photo.ndim not in (2, 3) or min(photo.shape[:2]) < 2:
        raise ShapeError(f"photo must be an (h,w) or (h,w,3) numpy image, got {getattr(photo, 'shape', photo)}")
    if not 0.0 <= float(margin) <= 4.0:
        raise ValueRangeError(f"margin must be in [0, 4], got {margin}")
    h, w = photo.shape[:2]
    factor = max((1 + margin) * size[0] / h, (1 + margin) * size[1] / w)
    if abs(factor - 1.0) < 0.01:
        return photo
    new = (max(2, int(round(w * factor))), max(2, int(round(h * factor))))
    interpolation = cv2.INTER_AREA if factor < 1.0 else cv2.INTER_CUBIC
    out = cv2.resize(photo, new, interpolation=interpolation)
    return np.clip(out, 0.0, 1.0).reshape((new[1], new[0]) + photo.shape[2:])


def _local_scale(view: np.ndarray, size: Size) -> float:
    """Base pixels per view pixel around the view's centre (square root of the Jacobian determinant)."""
    h, w = size
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0, 1.0])
    p = view @ c
    jac = (view[:2, :2] * p[2] - np.outer(p[:2], view[2, :2])) / p[2] ** 2
    return math.sqrt(abs(float(np.linalg.det(jac))))


def render_view(base: np.ndarray, view: np.ndarray, image_size: Size) -> np.ndarray:
    """Render the view ``image(x) = base(view @ x)`` of a photo plane (mirror-extended outside the photo).

    When the view shrinks the photo by more than 1.25 (zoom-out), it is rendered from an area-downsampled
    copy of ``base`` so that it does not alias.

    Args:
        base: ``(h,w)`` or ``(h,w,C)`` float32 photo.
        view: ``(3,3)`` homography from view pixels to base pixels.
        image_size: ``(H, W)`` of the view.

    Returns:
        ``(H,W)`` or ``(H,W,C)`` float32.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.views import render_view
        >>> base = np.arange(20, dtype=np.float32).reshape(4, 5) / 20
        >>> shift = np.array([[1.0, 0, 1], [0, 1, 1], [0, 0, 1]])  # view pixel (0,0) is base pixel (1,1)
        >>> bool(render_view(base, shift, (2, 3))[0, 0] == base[1, 1])
        True
    """
    size = check_size(image_size)
    view = np.asarray(view, np.float64)
    scale = _local_scale(view, size)
    if scale > 1.25:
        bh, bw = base.shape[:2]
        lw, lh = max(2, int(round(bw / scale))), max(2, int(round(bh / scale)))
        level = cv2.resize(base, (lw, lh), interpolation=cv2.INTER_AREA).reshape((lh, lw) + base.shape[2:])
        sx, sy = lw / bw, lh / bh
        to_level = np.array([[sx, 0, 0.5 * sx - 0.5], [0, sy, 0.5 * sy - 0.5], [0, 0, 1]])
        base, view = level, to_level @ view
    out = cv2.warpPerspective(
        base,
        view,
        (size[1], size[0]),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REFLECT_101,
    )
    return np.clip(out, 0.0, 1.0).reshape(size + base.shape[2:]).astype(np.float32, copy=False)


def random_placement(
    rng: np.random.Generator, base_shape: tuple[int, ...], size: Size, spread: float = 0.8
) -> np.ndarray:
    """A view-to-base translation that puts an ``size`` view at a random place inside a base photo.

    The view's centre is drawn uniformly within ``spread`` of the room the base leaves around it on each
    axis (0: the base's centre).

    Args:
        rng: random generator.
        base_shape: shape of the base photo (``(h, w)`` or ``(h, w, C)``).
        size: ``(H, W)`` of the view.
        spread: in [0, 1].

    Returns:
        ``(3,3)`` float64 translation from view pixels to base pixels.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.views import random_placement
        >>> random_placement(np.random.default_rng(0), (100, 200), (50, 80), spread=0.0)[:2, 2].tolist()
        [60.0, 25.0]
    """
    check_rng(rng)
    if (
        not isinstance(base_shape, (tuple, list))
        or len(base_shape) < 2
        or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in base_shape)
    ):
        raise DTypeError(f"base_shape must be (h, w) or (h, w, C) as ints, got {base_shape!r}")
    if min(int(base_shape[0]), int(base_shape[1])) < 1:
        raise ValueRangeError(f"base_shape must be at least (1, 1), got {base_shape!r}")
    h, w = check_size(size, "size")
    spread = check_range(spread, "spread", 0.0, 1.0)
    bh, bw = int(base_shape[0]), int(base_shape[1])
    cx = (bw - 1) / 2.0 + rng.uniform(-1, 1) * spread * max(0.0, (bw - w) / 2.0)
    cy = (bh - 1) / 2.0 + rng.uniform(-1, 1) * spread * max(0.0, (bh - h) / 2.0)
    return np.array([[1.0, 0, cx - (w - 1) / 2.0], [0, 1.0, cy - (h - 1) / 2.0], [0, 0, 1]])


class PhotoBank:
    """Photo references with a small cache of their bases resized for one view size (one cache per process).

    Args:
        photos: a photo specification (see :func:`~kornia_selc.data.photos.photo_refs`).
        color: load RGB instead of grayscale.
        image_size: ``(H, W)`` of the views the bases serve (see :func:`make_base`).
        margin: spare room around a view (see :func:`make_base`).
        cache: bases kept in memory (least recently used ones are dropped).

    Example:
        >>> from kornia_selc.data.views import PhotoBank
        >>> bank = PhotoBank(["coins", "gravel"], color=False, image_size=(60, 80), margin=0.5)
        >>> len(bank), bank.name(1), bank.base(0).shape
        (2, 'gravel', (95, 120))
    """

    def __init__(self, photos: Photos, color: bool, image_size: Size, margin: float, cache: int = 16) -> None:
        self.color = check_bool(color, "color")
        self.image_size = check_size(image_size)
        self.margin = check_range(margin, "margin", 0.0, 4.0)
        self.cache = check_count(cache, "cache", minimum=0)
        self.refs: list[PhotoRef] = photo_refs(photos)
        self._bases: OrderedDict[int, np.ndarray] = OrderedDict()

    def __len__(self) -> int:
        return len(self.refs)

    def name(self, index: int) -> str:
        """Name of photo ``index``."""
        return self.refs[index].name

    def base(self, index: int) -> np.ndarray:
        """Photo ``index`` resized by :func:`make_base` (read-only, cached)."""
        if index in self._bases:
            self._bases.move_to_end(index)
            return self._bases[index]
        base = make_base(self.refs[index].load(self.color), self.image_size, self.margin)
        base.setflags(write=False)
        self._bases[index] = base
        while len(self._bases) > self.cache:
            self._bases.popitem(last=False)
        return base

    def __getstate__(self) -> dict[str, Any]:  # workers rebuild their own cache
        state = dict(self.__dict__)
        state["_bases"] = OrderedDict()
        return state
