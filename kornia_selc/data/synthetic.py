"""Synthetic image pairs and sequences with exact ground truth, made from real photos.

A photo is treated as a textured plane. Each image is a view of that plane rendered with
:func:`cv2.warpPerspective` (pixel centres at integer coordinates; views that shrink the photo are rendered
from an area-downsampled copy, so they do not alias), then degraded (:mod:`kornia_selc.data.degradations`).
Because the scene is a plane, one homography relates any two views exactly, everywhere; outside the photo
the plane continues as its mirror image, so even the borders keep the geometry.

- :class:`SyntheticPairs`: pairs in three splits, like HPatches plus low quality:
  ``"illumination"`` (identical geometry, strong light changes), ``"viewpoint"`` (strong random homographies,
  mild photometric change) and ``"low_quality"`` (motion blur or defocus, noise, low light, JPEG on both
  images, with moderate motion).
- :class:`SyntheticSequence`: one video of a camera moving smoothly over a photo (:class:`Trajectory`), with
  time-varying degradations (exposure drift, motion blur that follows the motion, fresh noise each frame),
  and :meth:`SyntheticSequence.ground_truth` for any point of the first frame.
- :class:`SyntheticSequences`: a :class:`torch.utils.data.Dataset` of such sequences, or of clips of them.

Every item is a pure function of ``(seed, index)``: the same on every call, in every DataLoader worker.
"""

from __future__ import annotations

import math
import os
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Optional, Sequence, Union

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from .._checks import check_floating, check_tensor
from ..errors import DTypeError, ShapeError, ValueRangeError
from .degradations import (
    Degradation,
    adjust_brightness,
    defocus_blur,
    degradation_preset,
    exposure_drift,
    jpeg_compress,
    sensor_noise,
    vignetting,
)
from .homographies import (
    HOMOGRAPHY_PRESETS,
    TRAJECTORY_PRESETS,
    HomographyStrength,
    Trajectory,
    TrajectoryStrength,
    _check_size,
    homography_overlap,
    random_homography,
    relative_homographies,
    warp_points,
)
from .photos import PhotoRef, PhotoSource, photo_refs, to_tensor

__all__ = [
    "SEQUENCE_DEGRADATIONS",
    "SPLITS",
    "SequenceDegradation",
    "SyntheticPairs",
    "SyntheticSequence",
    "SyntheticSequences",
    "make_base",
    "render_view",
    "split_degradations",
]

#: The splits of :class:`SyntheticPairs`.
SPLITS: tuple[str, ...] = ("illumination", "viewpoint", "low_quality")

Photos = Union[str, "os.PathLike[str]", Sequence[PhotoSource]]
Size = tuple[int, int]


# ----------------------------------------------------------------------------------------------- rendering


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
        >>> from kornia_selc.data import make_base
        >>> make_base(np.zeros((512, 512), np.float32), (240, 320)).shape
        (480, 480)
    """
    size = _check_size(image_size)
    if not isinstance(photo, np.ndarray) or photo.ndim not in (2, 3) or min(photo.shape[:2]) < 2:
        raise ShapeError(
            f"photo must be an (h,w) or (h,w,3) numpy image, got {getattr(photo, 'shape', photo)}"
        )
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
        >>> from kornia_selc.data import render_view
        >>> base = np.arange(20, dtype=np.float32).reshape(4, 5) / 20
        >>> shift = np.array([[1.0, 0, 1], [0, 1, 1], [0, 0, 1]])  # view pixel (0,0) is base pixel (1,1)
        >>> bool(render_view(base, shift, (2, 3))[0, 0] == base[1, 1])
        True
    """
    size = _check_size(image_size)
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


def _placement(
    rng: np.random.Generator, base_shape: tuple[int, ...], size: Size, spread: float = 0.8
) -> np.ndarray:
    """A view-to-base translation that puts the view at a random place inside the base."""
    bh, bw = base_shape[:2]
    h, w = size
    cx = (bw - 1) / 2.0 + rng.uniform(-1, 1) * spread * max(0.0, (bw - w) / 2.0)
    cy = (bh - 1) / 2.0 + rng.uniform(-1, 1) * spread * max(0.0, (bh - h) / 2.0)
    return np.array([[1.0, 0, cx - (w - 1) / 2.0], [0, 1.0, cy - (h - 1) / 2.0], [0, 0, 1]])


class _PhotoBank:
    """Photo references with a small cache of their resized bases (one cache per process)."""

    def __init__(self, photos: Photos, color: bool, image_size: Size, margin: float, cache: int = 16) -> None:
        self.refs: list[PhotoRef] = photo_refs(photos)
        self.color = bool(color)
        self.image_size = image_size
        self.margin = float(margin)
        self.cache = cache
        self._bases: OrderedDict[int, np.ndarray] = OrderedDict()

    def __len__(self) -> int:
        return len(self.refs)

    def name(self, index: int) -> str:
        return self.refs[index].name

    def base(self, index: int) -> np.ndarray:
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


def _rngs(*key: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent geometry and photometry generators for one item, fixed by ``key``."""
    return np.random.default_rng([*key, 0]), np.random.default_rng([*key, 1])


def _check_seed(seed: object) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or int(seed) < 0:
        raise ValueRangeError(f"seed must be a non-negative int, got {seed!r}")
    return int(seed)


def _check_count(value: object, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise DTypeError(f"{name} must be an int, got {type(value).__name__}")
    if int(value) < minimum:
        raise ValueRangeError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def _index(index: int, length: int) -> int:
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise DTypeError(f"index must be an int, got {type(index).__name__}")
    i = int(index) + (length if index < 0 else 0)
    if not 0 <= i < length:
        raise IndexError(f"index {index} out of range for a dataset of {length} items")
    return i


# ----------------------------------------------------------------------------------------------- pairs

_SPLIT_PRESETS = {
    "illumination": ("mild", "illumination"),
    "viewpoint": ("mild", "mild"),
    "low_quality": ("low_quality", "low_quality"),
}
_SPLIT_GEOMETRY = {"viewpoint": ("strong", 0.4), "low_quality": ("moderate", 0.5)}


def _check_split(split: object) -> str:
    if split not in SPLITS:
        raise ValueRangeError(f"split must be one of {SPLITS}, got {split!r}")
    return str(split)


def _render_group(
    base: np.ndarray,
    split: str,
    factors: Sequence[float],
    rng_geo: np.random.Generator,
    rng_photo: np.random.Generator,
    image_size: Size,
    strength: Optional[HomographyStrength],
    degradations: Optional[tuple[Degradation, Degradation]],
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """A reference view and ``len(factors)`` targets; returns clean images, degraded images, homographies."""
    view0 = _placement(rng_geo, base.shape, image_size)
    homographies: list[np.ndarray] = []
    for factor in factors:
        if split == "illumination":
            homographies.append(np.eye(3))
            continue
        preset, overlap = _SPLIT_GEOMETRY[split]
        s = strength if strength is not None else HOMOGRAPHY_PRESETS[preset]
        homographies.append(random_homography(rng_geo, image_size, s.scaled(factor), min_overlap=overlap))
    if len(homographies) > 1 and split != "illumination":  # growing difficulty, like HPatches sequences
        homographies.sort(key=lambda H: -homography_overlap(H, image_size))
    clean = [render_view(base, view0, image_size)]
    clean += [render_view(base, view0 @ np.linalg.inv(H), image_size) for H in homographies]
    if degradations is None:
        return clean, clean, homographies
    degraded = [degradations[0](clean[0], rng_photo)] + [degradations[1](c, rng_photo) for c in clean[1:]]
    return clean, degraded, homographies


def split_degradations(split: str) -> tuple[Degradation, Degradation]:
    """The degradations of ``image0`` and ``image1`` in a split of :class:`SyntheticPairs`.

    ``"illumination"``: (``"mild"``, ``"illumination"``); ``"viewpoint"``: (``"mild"``, ``"mild"``);
    ``"low_quality"``: (``"low_quality"``, ``"low_quality"``), see :func:`degradation_preset`.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data import load_photo, split_degradations
        >>> first, second = split_degradations("illumination")
        >>> second(load_photo("coins"), np.random.default_rng(0)).shape
        (303, 384)
    """
    first, second = _SPLIT_PRESETS[_check_split(split)]
    return degradation_preset(first), degradation_preset(second)


def _split_degradations(
    split: str, degrade: Union[bool, tuple[Degradation, Degradation]]
) -> Optional[tuple[Degradation, Degradation]]:
    if degrade is True:
        return split_degradations(split)
    if degrade is False:
        return None
    if isinstance(degrade, tuple) and len(degrade) == 2 and all(isinstance(d, Degradation) for d in degrade):
        return degrade
    raise DTypeError(f"degrade must be True, False or a (Degradation, Degradation) pair, got {degrade!r}")


class SyntheticPairs(Dataset):
    """Image pairs with an exact homography, made from real photos, in three splits.

    - ``"illumination"``: same geometry (``homography`` is the identity), strong light changes on ``image1``
      (uneven shading, vignetting, colour cast, gain, gamma, sometimes low light), a mild change on
      ``image0``; like HPatches ``i_`` sequences.
    - ``"viewpoint"``: strong random homographies (rotation up to 30 degrees, zoom 0.6-1.6, perspective),
      at least 40 % mutual overlap, mild photometric change; like HPatches ``v_``.
    - ``"low_quality"``: moderate homographies and a poor camera on both images: motion blur or defocus,
      low light with shot and read noise, Gaussian / Poisson noise, tone change, JPEG.

    Item ``i`` uses photo ``i % len(photos)`` and depends only on ``(seed, split, i)``.

    Each item is a dict with ``image0``, ``image1`` ``(C,H,W)`` float32 in [0, 1], ``homography`` ``(3,3)``
    float64 mapping ``image0`` pixels to ``image1`` pixels (x, y; pixel centres at integers), ``split`` and
    ``name`` (``"<photo>_<index>"``).

    Args:
        split: one of :data:`SPLITS`.
        photos: ``"train"`` (:data:`TRAIN_PHOTOS`, the default), ``"eval"`` (:data:`EVAL_PHOTOS`), a photo
            name, a folder of photos, or a list of names / paths / numpy images (see :func:`photo_refs`).
        num_pairs: the dataset's length.
        image_size: ``(H, W)`` of both images; 240x320 by default (fast on a CPU).
        color: RGB ``(3,H,W)`` images instead of grayscale ``(1,H,W)``.
        seed: any non-negative int.
        degrade: ``True`` for the split's presets, ``False`` for clean renders (same geometry as with
            ``True``), or a ``(degradation0, degradation1)`` pair of :class:`Degradation`.
        strength: a :class:`HomographyStrength` (or preset name) instead of the split's
            (``"strong"`` for viewpoint, ``"moderate"`` for low quality); ignored for illumination.
        margin: spare photo around a view (see :func:`make_base`).

    Example:
        >>> from kornia_selc.data import SyntheticPairs, warp_points
        >>> pairs = SyntheticPairs("viewpoint", num_pairs=4, seed=0)
        >>> item = pairs[0]
        >>> item["image0"].shape, item["homography"].dtype, item["split"]
        (torch.Size([1, 240, 320]), torch.float64, 'viewpoint')
        >>> warp_points(torch.tensor([[160.0, 120.0]]), item["homography"]).shape  # where it lands
        torch.Size([1, 2])
    """

    def __init__(
        self,
        split: str = "viewpoint",
        photos: Photos = "train",
        num_pairs: int = 1000,
        image_size: Size = (240, 320),
        color: bool = False,
        seed: int = 0,
        degrade: Union[bool, tuple[Degradation, Degradation]] = True,
        strength: Union[None, str, HomographyStrength] = None,
        margin: float = 0.5,
    ) -> None:
        self.split = _check_split(split)
        self.num_pairs = _check_count(num_pairs, "num_pairs")
        self.image_size = _check_size(image_size)
        self.color = bool(color)
        self.seed = _check_seed(seed)
        self.degradations = _split_degradations(self.split, degrade)
        if isinstance(strength, str):
            if strength not in HOMOGRAPHY_PRESETS:
                raise ValueRangeError(
                    f"strength must be one of {tuple(HOMOGRAPHY_PRESETS)}, got {strength!r}"
                )
            strength = HOMOGRAPHY_PRESETS[strength]
        if strength is not None and not isinstance(strength, HomographyStrength):
            raise DTypeError(
                f"strength must be None, a preset name or a HomographyStrength, got {strength!r}"
            )
        self.strength = strength
        self._photos = _PhotoBank(photos, self.color, self.image_size, margin)

    @property
    def photo_names(self) -> list[str]:
        """Names of the photos, in the order items cycle through them."""
        return [ref.name for ref in self._photos.refs]

    def __len__(self) -> int:
        return self.num_pairs

    def sample(self, index: int) -> dict[str, Any]:
        """Item ``index`` as numpy arrays: ``image0``, ``image1`` (``(H,W)`` or ``(H,W,3)``), their clean
        renders ``clean0``, ``clean1`` (before degradation), ``homography`` ``(3,3)``, ``split``, ``name``."""
        i = _index(index, self.num_pairs)
        p = i % len(self._photos)
        rng_geo, rng_photo = _rngs(self.seed, SPLITS.index(self.split), i)
        clean, images, homographies = _render_group(
            self._photos.base(p),
            self.split,
            (1.0,),
            rng_geo,
            rng_photo,
            self.image_size,
            self.strength,
            self.degradations,
        )
        return {
            "image0": images[0],
            "image1": images[1],
            "clean0": clean[0],
            "clean1": clean[1],
            "homography": homographies[0],
            "split": self.split,
            "name": f"{self._photos.name(p)}_{i:06d}",
        }

    def __getitem__(self, index: int) -> dict[str, Any]:
        s = self.sample(index)
        return {
            "image0": to_tensor(s["image0"]),
            "image1": to_tensor(s["image1"]),
            "homography": torch.from_numpy(np.ascontiguousarray(s["homography"], np.float64)),
            "split": s["split"],
            "name": s["name"],
        }


# ----------------------------------------------------------------------------------------------- sequences


@dataclass(frozen=True)
class SequenceDegradation:
    """Ranges of the time-varying degradations of a :class:`SyntheticSequence` (drawn once per sequence).

    Attributes:
        shutter: fraction of the frame interval the shutter stays open; each frame averages views along the
            trajectory over that interval, so motion blur follows the actual (spatially varying) motion.
        exposure_stops: amplitude of the auto-exposure drift, stops (see :func:`exposure_drift`).
        exposure_period: periods of that drift, frames.
        vignetting: lens fall-off at the corners (fixed to the camera, so it does not move with the scene).
        defocus: radius of a constant defocus blur, pixels.
        noise_sigma: Gaussian read noise, drawn afresh in every frame.
        photons: photons of a white pixel (shot noise); ``None`` for none.
        jpeg_quality: JPEG quality of every frame; ``None`` for no compression.
    """

    shutter: tuple[float, float] = (0.0, 0.0)
    exposure_stops: tuple[float, float] = (0.0, 0.0)
    exposure_period: tuple[float, float] = (30.0, 120.0)
    vignetting: tuple[float, float] = (0.0, 0.0)
    defocus: tuple[float, float] = (0.0, 0.0)
    noise_sigma: tuple[float, float] = (0.0, 0.0)
    photons: Optional[tuple[float, float]] = None
    jpeg_quality: Optional[tuple[float, float]] = None


#: Ready-made sequence degradations: ``"none"`` (clean renders), ``"mild"``, ``"low_quality"``.
SEQUENCE_DEGRADATIONS: dict[str, SequenceDegradation] = {
    "none": SequenceDegradation(),
    "mild": SequenceDegradation(
        shutter=(0.1, 0.4),
        exposure_stops=(0.1, 0.3),
        vignetting=(0.0, 0.2),
        noise_sigma=(0.002, 0.008),
        jpeg_quality=(70.0, 95.0),
    ),
    "low_quality": SequenceDegradation(
        shutter=(0.5, 1.0),
        exposure_stops=(0.3, 1.0),
        vignetting=(0.1, 0.5),
        defocus=(0.0, 1.5),
        noise_sigma=(0.01, 0.03),
        photons=(100.0, 1000.0),
        jpeg_quality=(25.0, 70.0),
    ),
}


def _sequence_degradation(degrade: Union[bool, str, SequenceDegradation]) -> SequenceDegradation:
    if degrade is True:
        return SEQUENCE_DEGRADATIONS["low_quality"]
    if degrade is False:
        return SEQUENCE_DEGRADATIONS["none"]
    if isinstance(degrade, str):
        if degrade not in SEQUENCE_DEGRADATIONS:
            raise ValueRangeError(f"degrade must be one of {tuple(SEQUENCE_DEGRADATIONS)}, got {degrade!r}")
        return SEQUENCE_DEGRADATIONS[degrade]
    if isinstance(degrade, SequenceDegradation):
        return degrade
    raise DTypeError(f"degrade must be a bool, a preset name or a SequenceDegradation, got {degrade!r}")


def _draw(
    rng: np.random.Generator, bounds: Optional[tuple[float, float]], log: bool = False
) -> Optional[float]:
    if bounds is None:
        return None
    lo, hi = float(bounds[0]), float(bounds[1])
    if log and lo > 0:
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    return float(rng.uniform(lo, hi))


def _trajectory_strength(
    motion: Union[str, TrajectoryStrength], rng: np.random.Generator
) -> TrajectoryStrength:
    if isinstance(motion, TrajectoryStrength):
        return motion
    if motion == "mixed":
        return TRAJECTORY_PRESETS[("slow", "moderate", "fast")[int(rng.integers(3))]]
    if isinstance(motion, str) and motion in TRAJECTORY_PRESETS:
        return TRAJECTORY_PRESETS[motion]
    raise ValueRangeError(
        f"motion must be a TrajectoryStrength, 'mixed' or one of {tuple(TRAJECTORY_PRESETS)}, got {motion!r}"
    )


class SyntheticSequence:
    """A video of a camera moving smoothly over a photo, with exact ground truth for every point.

    The camera follows a random :class:`Trajectory` (bounded, velocity-continuous). Frames degrade over
    time (:class:`SequenceDegradation`): exposure drifts, motion blur follows the motion of each frame
    (the shutter integrates views along the trajectory), noise is drawn afresh per frame, and JPEG /
    vignetting / defocus stay fixed for the sequence. The ground truth is the view at mid-exposure.
    Frames are rendered on demand and depend only on ``(seed, t)``, so :meth:`render` of a clip gives the
    same frames as :attr:`frames`.

    Args:
        photo: a photo name (:data:`PHOTO_NAMES`), an image file path, or a numpy image.
        num_frames: ``T`` (a few hundred is fine: frames are rendered lazily).
        image_size: ``(H, W)``; 240x320 by default.
        color: RGB frames instead of grayscale.
        seed: any non-negative int.
        motion: ``"slow"``, ``"moderate"``, ``"fast"``, ``"mixed"`` (one of the three at random) or a
            :class:`TrajectoryStrength`.
        degrade: ``True`` (``"low_quality"``), ``False`` (``"none"``), a name in
            :data:`SEQUENCE_DEGRADATIONS` or a :class:`SequenceDegradation`.
        margin: spare photo around the view (see :func:`make_base`).
        name: the sequence's name; the photo's by default.

    Attributes:
        homographies: ``(T,3,3)`` float64 tensor, frame 0 to frame ``t`` (``homographies[0]`` is the
            identity).
        relative_homographies: ``(T,3,3)`` float64 tensor, frame ``t-1`` to frame ``t``; chaining them gives
            :attr:`homographies`.

    Example:
        >>> from kornia_selc.data import SyntheticSequence
        >>> seq = SyntheticSequence("astronaut", num_frames=20, seed=0)
        >>> seq.frames.shape, seq.homographies.shape
        (torch.Size([20, 1, 240, 320]), torch.Size([20, 3, 3]))
        >>> positions, visible = seq.ground_truth(torch.tensor([[160.0, 120.0], [0.0, 0.0]]))
        >>> positions.shape, visible.shape, bool(visible[0].all())
        (torch.Size([20, 2, 2]), torch.Size([20, 2]), True)
    """

    def __init__(
        self,
        photo: PhotoSource = "astronaut",
        num_frames: int = 60,
        image_size: Size = (240, 320),
        color: bool = False,
        seed: int = 0,
        motion: Union[str, TrajectoryStrength] = "moderate",
        degrade: Union[bool, str, SequenceDegradation] = True,
        margin: float = 0.5,
        name: Optional[str] = None,
    ) -> None:
        self.num_frames = _check_count(num_frames, "num_frames")
        self.image_size = _check_size(image_size)
        self.color = bool(color)
        self.seed = _check_seed(seed)
        ref = photo_refs([photo])[0]
        self.name = ref.name if name is None else str(name)
        self._base = make_base(ref.load(self.color), self.image_size, margin)
        rng_geo, rng_photo = _rngs(self.seed, 7)
        self.motion = _trajectory_strength(motion, rng_geo)
        self.trajectory = Trajectory(rng_geo, self.image_size, self.motion)
        self._placement = _placement(rng_geo, self._base.shape, self.image_size, spread=0.5)
        h0t = self.trajectory.homographies(self.num_frames)
        self.homographies = torch.from_numpy(h0t)
        self.relative_homographies = torch.from_numpy(relative_homographies(h0t))
        d = _sequence_degradation(degrade)
        self.degradation = d
        self._shutter = _draw(rng_photo, d.shutter) or 0.0
        stops = _draw(rng_photo, d.exposure_stops) or 0.0
        self._gains = exposure_drift(rng_photo, self.num_frames, stops, d.exposure_period)
        self._vignetting = _draw(rng_photo, d.vignetting) or 0.0
        self._defocus = _draw(rng_photo, d.defocus) or 0.0
        self._sigma = _draw(rng_photo, d.noise_sigma) or 0.0
        self._photons = _draw(rng_photo, d.photons, log=True)
        self._jpeg = _draw(rng_photo, d.jpeg_quality)
        self._frames: Optional[torch.Tensor] = None

    def __len__(self) -> int:
        return self.num_frames

    def _subframe_times(self, t: int) -> np.ndarray:
        if self._shutter <= 0.0:
            return np.array([float(t)])
        half = 0.5 * self._shutter
        ends = self.trajectory.motion(np.array([t - half, t + half], np.float64))
        h, w = self.image_size
        corners = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], np.float64)
        a, b = corners @ ends[0].T, corners @ ends[1].T
        travel = float(np.abs(a[:, :2] / a[:, 2:] - b[:, :2] / b[:, 2:]).max())
        count = int(min(16, max(1, math.ceil(travel / 0.75) + 1)))
        return t + np.linspace(-half, half, count) if count > 1 else np.array([float(t)])

    def render_numpy(self, t: int, clean: bool = False) -> np.ndarray:
        """Frame ``t`` as a numpy ``(H,W)`` / ``(H,W,3)`` float32 image (``clean``: no degradation at all)."""
        t = _index(t, self.num_frames)
        times = np.array([float(t)]) if clean else self._subframe_times(t)
        views = self._placement @ self.trajectory.motion(times)
        frame = render_view(self._base, views[0], self.image_size)
        if len(views) > 1:
            for view in views[1:]:
                frame = frame + render_view(self._base, view, self.image_size)
            frame = frame / np.float32(len(views))
        if clean:
            return frame
        rng = np.random.default_rng([self.seed, 7, 2, t])
        if self._defocus > 0.5:
            frame = defocus_blur(frame, self._defocus)
        if self._vignetting > 0.0:
            frame = vignetting(frame, self._vignetting)
        if self._gains[t] != 1.0:
            frame = adjust_brightness(frame, gain=float(self._gains[t]))
        if self._photons is not None or self._sigma > 0.0:
            frame = sensor_noise(frame, rng, self._photons, self._sigma)
        if self._jpeg is not None:
            frame = jpeg_compress(frame, self._jpeg)
        return frame

    def frame(self, t: int) -> torch.Tensor:
        """Frame ``t`` as a ``(C,H,W)`` float32 tensor."""
        if self._frames is not None:
            return self._frames[_index(t, self.num_frames)]
        return to_tensor(self.render_numpy(t))

    def render(self, start: int = 0, stop: Optional[int] = None) -> torch.Tensor:
        """Frames ``start .. stop - 1`` as a ``(T,C,H,W)`` tensor (not cached)."""
        stop = self.num_frames if stop is None else stop
        if not 0 <= start < stop <= self.num_frames:
            raise ValueRangeError(
                f"need 0 <= start < stop <= {self.num_frames}, got start={start}, stop={stop}"
            )
        return torch.stack([to_tensor(self.render_numpy(t)) for t in range(start, stop)])

    @property
    def frames(self) -> torch.Tensor:
        """All frames, ``(T,C,H,W)`` float32 in [0, 1] (rendered on first access, then cached)."""
        if self._frames is None:
            self._frames = self.render()
        return self._frames

    def ground_truth(self, points0: torch.Tensor, border: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
        """Where points of frame 0 are in every frame, and whether each frame sees them.

        Args:
            points0: ``(N,2)`` floating point (x, y) pixels of frame 0 (any position, N may be 0).
            border: a point counts as visible when it lies at least ``border`` pixels inside the image
                (pixel centres at integers: ``border <= x <= W - 1 - border``), in front of the camera.

        Returns:
            ``positions`` ``(T,N,2)`` with the points' dtype and device, and ``visible`` ``(T,N)`` bool.
        """
        points0 = check_tensor(points0, "points0")
        check_floating(points0, "points0")
        if points0.dim() != 2 or points0.shape[-1] != 2:
            raise ShapeError(f"points0 must have shape (N,2) (x, y), got {tuple(points0.shape)}")
        H = self.homographies.to(points0.device)
        positions = warp_points(points0, H)
        p = points0.to(H.dtype)
        depth = (p @ H[:, 2, :2].transpose(0, 1) + H[:, 2, 2]).transpose(0, 1)  # (T,N)
        h, w = self.image_size
        x, y = positions[..., 0], positions[..., 1]
        visible = (
            (x >= border)
            & (x <= w - 1 - border)
            & (y >= border)
            & (y <= h - 1 - border)
            & (depth > 0)
            & torch.isfinite(positions).all(dim=-1)
        )
        return positions, visible


class SyntheticSequences(Dataset):
    """A dataset of :class:`SyntheticSequence` videos, or of clips of ``clip_length`` consecutive frames.

    Sequence ``k`` uses photo ``k % len(photos)`` and depends only on ``(seed, k)``. With ``clip_length``,
    item ``i`` is clip ``i % clips_per_sequence`` of sequence ``i // clips_per_sequence``; only that clip's
    frames are rendered, so a training loader stays fast even for long sequences.

    Each item is a dict with ``frames`` ``(T,C,H,W)`` float32, ``homographies`` ``(T,3,3)`` float64 from the
    item's first frame to each of its frames, ``name`` (``"<photo>_<sequence>"``), ``sequence`` and
    ``start`` (index of the first frame in the sequence).

    Args:
        num_sequences: how many sequences.
        num_frames: frames per sequence.
        clip_length: ``None`` for whole sequences, else frames per clip (``<= num_frames``).
        clip_stride: first-frame step between clips (``clip_length`` by default: disjoint clips).
        photos: as for :class:`SyntheticPairs` (``"train"`` by default).
        image_size: ``(H, W)``; 240x320 by default.
        color: RGB frames instead of grayscale.
        seed: any non-negative int.
        motion: as for :class:`SyntheticSequence`; ``"mixed"`` by default.
        degrade: as for :class:`SyntheticSequence`.
        margin: spare photo around the view.

    Example:
        >>> from kornia_selc.data import SyntheticSequences
        >>> clips = SyntheticSequences(num_sequences=2, num_frames=30, clip_length=5, seed=0)
        >>> len(clips), clips[8]["frames"].shape, clips[8]["start"]  # sequence 1, clip 2
        (12, torch.Size([5, 1, 240, 320]), 10)
    """

    def __init__(
        self,
        num_sequences: int = 100,
        num_frames: int = 60,
        clip_length: Optional[int] = None,
        clip_stride: Optional[int] = None,
        photos: Photos = "train",
        image_size: Size = (240, 320),
        color: bool = False,
        seed: int = 0,
        motion: Union[str, TrajectoryStrength] = "mixed",
        degrade: Union[bool, str, SequenceDegradation] = True,
        margin: float = 0.5,
    ) -> None:
        self.num_sequences = _check_count(num_sequences, "num_sequences")
        self.num_frames = _check_count(num_frames, "num_frames")
        self.clip_length = None if clip_length is None else _check_count(clip_length, "clip_length")
        if self.clip_length is not None and self.clip_length > self.num_frames:
            raise ValueRangeError(f"clip_length must be <= num_frames={num_frames}, got {clip_length}")
        stride = self.clip_length if clip_stride is None else _check_count(clip_stride, "clip_stride")
        self.clip_stride = stride
        self.image_size = _check_size(image_size)
        self.color = bool(color)
        self.seed = _check_seed(seed)
        if not isinstance(motion, TrajectoryStrength):
            _trajectory_strength(motion, np.random.default_rng(0))
        self.motion = motion
        self.degrade = _sequence_degradation(degrade)
        self.margin = float(margin)
        self._photos = _PhotoBank(photos, self.color, self.image_size, self.margin)

    @property
    def clips_per_sequence(self) -> int:
        """Clips per sequence (1 without ``clip_length``)."""
        if self.clip_length is None or self.clip_stride is None:
            return 1
        return (self.num_frames - self.clip_length) // self.clip_stride + 1

    def __len__(self) -> int:
        return self.num_sequences * self.clips_per_sequence

    def sequence(self, index: int) -> SyntheticSequence:
        """Sequence ``index`` (``0 <= index < num_sequences``) as a :class:`SyntheticSequence`."""
        k = _index(index, self.num_sequences)
        p = k % len(self._photos)
        seed = int(np.random.SeedSequence([self.seed, k]).generate_state(1)[0])
        return SyntheticSequence(
            self._photos.base(p),
            num_frames=self.num_frames,
            image_size=self.image_size,
            color=self.color,
            seed=seed,
            motion=self.motion,
            degrade=self.degrade,
            margin=self.margin,
            name=f"{self._photos.name(p)}_{k:05d}",
        )

    def __getitem__(self, index: int) -> dict[str, Any]:
        i = _index(index, len(self))
        k, c = divmod(i, self.clips_per_sequence)
        seq = self.sequence(k)
        if self.clip_length is None:
            start, stop = 0, self.num_frames
        else:
            start = c * (self.clip_stride or self.clip_length)
            stop = start + self.clip_length
        frames = seq.render(start, stop)
        h = seq.homographies[start:stop]
        h = h @ torch.linalg.inv(h[0])
        return {
            "frames": frames,
            "homographies": h / h[:, 2:3, 2:3],
            "name": seq.name,
            "sequence": k,
            "start": start,
        }
