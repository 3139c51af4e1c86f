"""Synthetic image pairs and sequences with exact ground truth, made from real photos.

A photo is treated as a textured plane. Each image is a view of that plane rendered with
:func:`cv2.warpPerspective` (pixel centres at integer coordinates; views that shrink the photo are rendered
from an area-downsampled copy, so they do not alias), then degraded (:mod:`kornia_selc.data.effects`).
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

from typing import Any, Optional, Sequence, Union

import numpy as np
import torch
from torch.utils.data import Dataset

from .._checks import check_bool, check_choice, check_count
from ..errors import DTypeError, ValueRangeError
from ..frames import as_image
from .camera import exposure_times
from .common import check_index, check_size, item_rngs
from .effects import Degradation, degradation_preset
from .homographies import (
    HOMOGRAPHY_PRESETS,
    TRAJECTORY_PRESETS,
    HomographyStrength,
    Trajectory,
    TrajectoryStrength,
    homography_overlap,
    random_homography,
    relative_homographies,
    warp_points,
)
from .photos import PhotoSource
from .rendered import Degrade, RenderedSequence, RenderedSequences
from .views import PhotoBank, Photos, random_placement, render_view

__all__ = [
    "SPLITS",
    "SyntheticPairs",
    "SyntheticSequence",
    "SyntheticSequences",
    "render_group",
    "resolve_split_degradations",
    "split_degradations",
    "trajectory_strength",
]

#: The splits of :class:`SyntheticPairs`.
SPLITS: tuple[str, ...] = ("illumination", "viewpoint", "low_quality")

Size = tuple[int, int]


# ----------------------------------------------------------------------------------------------- pairs

_SPLIT_PRESETS = {
    "illumination": ("mild", "illumination"),
    "viewpoint": ("mild", "mild"),
    "low_quality": ("low_quality", "low_quality"),
}
_SPLIT_GEOMETRY = {"viewpoint": ("strong", 0.4), "low_quality": ("moderate", 0.5)}


def _check_split(split: object) -> str:
    check_choice(split, "split", SPLITS)
    return str(split)


def render_group(
    base: np.ndarray,
    split: str,
    factors: Sequence[float],
    rng_geo: np.random.Generator,
    rng_photo: np.random.Generator,
    image_size: Size,
    strength: Optional[HomographyStrength],
    degradations: Optional[tuple[Degradation, Degradation]],
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """A reference view of a photo and ``len(factors)`` target views in the way of a split.

    The targets' homographies are drawn within ``factor`` times the split's strength (identity for
    ``"illumination"``) and, for several targets, ordered by decreasing overlap (growing difficulty, like
    HPatches sequences). :class:`SyntheticPairs` renders one target, :func:`~kornia_selc.data.write_hpatches`
    five.

    Args:
        base: the photo (see :func:`make_base`).
        split: one of :data:`SPLITS`.
        factors: strength factor of each target.
        rng_geo: generator of the geometry.
        rng_photo: generator of the degradations.
        image_size: ``(H, W)`` of the views.
        strength: the homography strength instead of the split's (``None``: the split's).
        degradations: ``(of the reference, of the targets)``, or ``None`` for clean images.

    Returns:
        ``(clean, degraded, homographies)``: ``1 + len(factors)`` clean and degraded images (the same list
        without degradations) and ``len(factors)`` homographies from the reference to each target.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data import load_photo
        >>> from kornia_selc.data.views import make_base
        >>> from kornia_selc.data.synthetic import render_group
        >>> base = make_base(load_photo("coins"), (60, 80))
        >>> geo, photo = np.random.default_rng(0), np.random.default_rng(1)
        >>> clean, images, hs = render_group(base, "viewpoint", [0.5, 1.0], geo, photo, (60, 80), None, None)
        >>> len(images), images[0].shape, len(hs)
        (3, (60, 80), 2)
    """
    split = _check_split(split)
    view0 = random_placement(rng_geo, base.shape, image_size)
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
        >>> from kornia_selc.data import load_photo
        >>> from kornia_selc.data.synthetic import split_degradations
        >>> first, second = split_degradations("illumination")
        >>> second(load_photo("coins"), np.random.default_rng(0)).shape
        (303, 384)
    """
    first, second = _SPLIT_PRESETS[_check_split(split)]
    return degradation_preset(first), degradation_preset(second)


def resolve_split_degradations(
    split: str, degrade: Union[bool, tuple[Degradation, Degradation]]
) -> Optional[tuple[Degradation, Degradation]]:
    """The ``degrade`` argument of :class:`SyntheticPairs`: ``True`` gives the split's
    (:func:`split_degradations`), ``False`` gives ``None`` (clean), a ``(Degradation, Degradation)`` pair is
    kept.

    Example:
        >>> from kornia_selc.data.synthetic import resolve_split_degradations
        >>> resolve_split_degradations("viewpoint", False) is None
        True
    """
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
        self.num_pairs = check_count(num_pairs, "num_pairs")
        self.image_size = check_size(image_size)
        self.color = check_bool(color, "color")
        self.seed = check_count(seed, "seed", minimum=0)
        self.degradations = resolve_split_degradations(self.split, degrade)
        if isinstance(strength, str):
            if strength not in HOMOGRAPHY_PRESETS:
                raise ValueRangeError(f"strength must be one of {tuple(HOMOGRAPHY_PRESETS)}, got {strength!r}")
            strength = HOMOGRAPHY_PRESETS[strength]
        if strength is not None and not isinstance(strength, HomographyStrength):
            raise DTypeError(f"strength must be None, a preset name or a HomographyStrength, got {strength!r}")
        self.strength = strength
        self._photos = PhotoBank(photos, self.color, self.image_size, margin)

    @property
    def photo_names(self) -> list[str]:
        """Names of the photos, in the order items cycle through them."""
        return [ref.name for ref in self._photos.refs]

    def __len__(self) -> int:
        return self.num_pairs

    def sample(self, index: int) -> dict[str, Any]:
        """Item ``index`` as numpy arrays: ``image0``, ``image1`` (``(H,W)`` or ``(H,W,3)``), their clean
        renders ``clean0``, ``clean1`` (before degradation), ``homography`` ``(3,3)``, ``split``, ``name``."""
        i = check_index(index, self.num_pairs)
        p = i % len(self._photos)
        rng_geo, rng_photo = item_rngs(self.seed, SPLITS.index(self.split), i)
        clean, images, homographies = render_group(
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
            "image0": as_image(s["image0"], "image0")[0],
            "image1": as_image(s["image1"], "image1")[0],
            "homography": torch.from_numpy(np.ascontiguousarray(s["homography"], np.float64)),
            "split": s["split"],
            "name": s["name"],
        }


# ----------------------------------------------------------------------------------------------- sequences


def trajectory_strength(motion: Union[str, TrajectoryStrength], rng: np.random.Generator) -> TrajectoryStrength:
    """The ``motion`` argument of the sequences: a :class:`TrajectoryStrength`, a name in
    :data:`TRAJECTORY_PRESETS`, or ``"mixed"`` (one of ``"slow"``, ``"moderate"``, ``"fast"`` drawn from
    ``rng``).

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.synthetic import trajectory_strength
        >>> trajectory_strength("slow", np.random.default_rng(0)).period
        (60.0, 240.0)
    """
    if isinstance(motion, TrajectoryStrength):
        return motion
    if isinstance(motion, str) and motion == "mixed":
        return TRAJECTORY_PRESETS[("slow", "moderate", "fast")[int(rng.integers(3))]]
    if isinstance(motion, str) and motion in TRAJECTORY_PRESETS:
        return TRAJECTORY_PRESETS[motion]
    raise ValueRangeError(
        f"motion must be a TrajectoryStrength, 'mixed' or one of {tuple(TRAJECTORY_PRESETS)}, got {motion!r}"
    )


class SyntheticSequence(RenderedSequence):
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
        degradation: the :class:`SequenceDegradation` that ``degrade`` names.
        camera: the :class:`SequenceCamera` drawn from it (its drawn shutter, gains, noise, JPEG).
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

    kind = 7

    def __init__(
        self,
        photo: PhotoSource = "astronaut",
        num_frames: int = 60,
        image_size: Size = (240, 320),
        color: bool = False,
        seed: int = 0,
        motion: Union[str, TrajectoryStrength] = "moderate",
        degrade: Degrade = True,
        margin: float = 0.5,
        name: Optional[str] = None,
    ) -> None:
        super().__init__(photo, num_frames, image_size, color, seed, degrade, margin, name)
        rng_geo, _ = self.generators()
        self.motion = trajectory_strength(motion, rng_geo)
        self.trajectory = Trajectory(rng_geo, self.image_size, self.motion)
        self._placement = random_placement(rng_geo, self._base.shape, self.image_size, spread=0.5)
        h0t = self.trajectory.homographies(self.num_frames)
        self.homographies = torch.from_numpy(h0t)
        self.relative_homographies = torch.from_numpy(relative_homographies(h0t))

    def _travel(self, t0: float, t1: float) -> float:
        """Largest motion of an image corner from time ``t0`` to ``t1``, pixels."""
        ends = self.trajectory.motion(np.array([t0, t1], np.float64))
        h, w = self.image_size
        corners = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], np.float64)
        a, b = corners @ ends[0].T, corners @ ends[1].T
        return float(np.abs(a[:, :2] / a[:, 2:] - b[:, :2] / b[:, 2:]).max())

    def render_numpy(self, t: int, clean: bool = False, visit: int = 0) -> np.ndarray:
        """Frame ``t`` as a numpy ``(H,W)`` / ``(H,W,3)`` float32 image.

        Args:
            t: frame index.
            clean: the sharp view at time ``t`` with no degradation at all.
            visit: which visit of the frame (a clip played forward and back visits frames twice); each
                visit gets its own noise, everything else is the same.
        """
        t = check_index(t, self.num_frames)
        times = np.array([float(t)]) if clean else exposure_times(t, self.camera.shutter, self._travel)
        views = self._placement @ self.trajectory.motion(times)
        frame = render_view(self._base, views[0], self.image_size)
        if len(views) > 1:
            for view in views[1:]:
                frame = frame + render_view(self._base, view, self.image_size)
            frame = frame / np.float32(len(views))
        if clean:
            return frame
        return self.camera.apply(frame, t, visit)

    def ground_truth(self, points0: torch.Tensor, border: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
        """Where points of frame 0 are in every frame, and whether each frame sees them.

        Args:
            points0: ``(N,2)`` floating point (x, y) pixels of frame 0 (any position, N may be 0).
            border: a point counts as visible when it lies at least ``border`` pixels inside the image
                (pixel centres at integers: ``border <= x <= W - 1 - border``), in front of the camera.

        Returns:
            ``positions`` ``(T,N,2)`` with the points' dtype and device, and ``visible`` ``(T,N)`` bool.
        """
        points0 = self.check_points(points0, "points0")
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


class SyntheticSequences(RenderedSequences):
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

    sequence_type = SyntheticSequence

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
        degrade: Degrade = True,
        margin: float = 0.5,
    ) -> None:
        super().__init__(
            num_sequences, num_frames, clip_length, clip_stride, photos, image_size, color, seed, degrade, margin
        )
        if not isinstance(motion, TrajectoryStrength):
            trajectory_strength(motion, np.random.default_rng(0))
        self.motion = motion

    def sequence(self, index: int) -> SyntheticSequence:
        """Sequence ``index`` (``0 <= index < num_sequences``) as a :class:`SyntheticSequence`."""
        p, name, seed = self._source(index)
        return SyntheticSequence(
            self._photos.base(p),
            num_frames=self.num_frames,
            image_size=self.image_size,
            color=self.color,
            seed=seed,
            motion=self.motion,
            degrade=self.degradation,
            margin=self.margin,
            name=name,
        )

    def clip_truth(self, seq: SyntheticSequence, start: int, stop: int) -> dict[str, torch.Tensor]:
        """``homographies`` ``(T,3,3)`` from the clip's first frame to each of its frames."""
        h = seq.homographies[start:stop]
        h = h @ torch.linalg.inv(h[0])
        return {"homographies": h / h[:, 2:3, 2:3]}
