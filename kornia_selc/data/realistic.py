"""Realistic synthetic footage with exact truth: a hand-held camera, objects moving on their own, a real camera.

A :class:`RealisticSequence` is a video of a photo plane (the background) seen by a hand-held camera, with
objects cut from other photos moving over it:

- **Camera motion** (:class:`HandheldMotion`): slow pans, zoom and roll that turn around (each parameter is a
  mix of sinusoids, so its velocity reverses every half period), plus a small fast shake.
- **Foreground objects** (:class:`ForegroundObjects`): pieces of other photos cut out with a soft random
  mask, each moving on its own path (drift, wobble, spin and zoom of its own; some enter the frame, some
  leave it, some cross it), in front of the background and of each other, so they hide background points
  and a single frame-wide geometric model does not explain every point.
- **Motion blur consistent with each layer's motion**: a frame averages several composites taken while the
  shutter is open (:func:`~kornia_selc.data.camera.exposure_times`), so each object is blurred along its own
  motion and the background along the camera's.
- **The camera** (:class:`~kornia_selc.data.camera.SequenceCamera`, presets :data:`REALISTIC_PRESETS`): exposure
  drift, an uneven light that changes over time, vignetting, sensor noise drawn afresh for every frame,
  and for ``"low_quality"`` low light, longer exposure (more blur), defocus and strong JPEG.

The truth is exact for any point of any frame (:meth:`RealisticSequence.truth`): where it is in every frame
(at mid-exposure), whether it is visible (inside the image and not hidden by an object in front of it) and
which layer it belongs to (0: background, ``k``: the ``k``-th object). The geometry (camera, objects) does
not depend on ``degrade``: the same seed gives the same scene and motion in ``"clean"`` and in
``"low_quality"``, a paired comparison.

:meth:`RealisticSequence.round_trip` (and :func:`round_trip_clip` for any frames, e.g. a real video) plays a
clip forward and back, ``0 .. K .. 0``, each visit of a frame with its own fresh noise, so a tracker that
survives the trip must come back where it started.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Union

import cv2
import numpy as np
import torch

from .._checks import check_count
from ..errors import DTypeError, ValueRangeError
from ..frames import as_image
from .camera import SequenceDegradation, exposure_times
from .common import SmoothCurve, check_index
from .homographies import Trajectory, TrajectoryStrength
from .photos import EVAL_PHOTOS, TRAIN_PHOTOS, PhotoRef, PhotoSource, photo_refs
from .rendered import Degrade, RenderedSequence, RenderedSequences
from .round_trip import RoundTrip, round_trip_order
from .views import Photos, random_placement, render_view

__all__ = [
    "REALISTIC_PRESETS",
    "ForegroundObjects",
    "HandheldMotion",
    "PointTruth",
    "RealisticSequence",
    "RealisticSequences",
]

Size = tuple[int, int]

# fmt: off
#: Camera presets of :class:`RealisticSequence` (the geometry is the same for both).
#: ``"clean"``: a good camera: short exposure (slight motion blur), mild exposure and light changes, faint
#: fresh noise, high-quality JPEG. ``"low_quality"``: darkened (10-25 % of the light, half restored by the
#: gain), longer exposure (stronger blur), slight defocus, strong shot and read noise, JPEG 30-60, larger
#: exposure and light changes.
REALISTIC_PRESETS: dict[str, SequenceDegradation] = {
    "clean": SequenceDegradation(shutter=(0.2, 0.5), exposure_stops=(0.1, 0.3), vignetting=(0.0, 0.15),
                                 noise_sigma=(0.002, 0.005), jpeg_quality=(88.0, 95.0), light_change=(0.1, 0.3)),
    "low_quality": SequenceDegradation(shutter=(0.5, 0.9), exposure_stops=(0.3, 0.7), vignetting=(0.1, 0.35),
                                       defocus=(0.6, 1.3), noise_sigma=(0.006, 0.012), photons=(800.0, 2000.0),
                                       jpeg_quality=(30.0, 55.0), light_change=(0.2, 0.6),
                                       low_light=(0.2, 0.35), restore=(0.5, 0.8)),
}

# fmt: on


@dataclass(frozen=True)
class HandheldMotion:
    """Motion of a hand-held camera: slow pans that turn around, plus a small fast shake.

    Both parts are :class:`~kornia_selc.data.homographies.Trajectory` motions (bounded mixes of sinusoids, so the
    velocity is continuous and reverses every half period); the frame-to-reference homography is the pan's
    composed with the shake's.

    Attributes:
        pan: the slow part (translation as a fraction of the size, rotation in degrees, log zoom, ...).
        shake: the fast part.
    """

    pan: TrajectoryStrength = TrajectoryStrength(0.07, 2.0, 0.04, 0.02, 0.01, (30.0, 90.0))
    shake: TrajectoryStrength = TrajectoryStrength(0.003, 0.25, 0.003, 0.0, 0.0, (3.0, 9.0))


@dataclass(frozen=True)
class ForegroundObjects:
    """How many objects move over the background, how large and how fast (ranges drawn per object).

    Attributes:
        count: ``(low, high)`` number of objects per sequence (inclusive).
        size: object diameter as a fraction of the image's short side.
        speed: drift speed as a fraction of the short side per frame (at least what an object needs to enter
            or leave the frame during the sequence).
        spin: largest rotation speed, degrees per frame.
        wobble: amplitude of the smooth wobble of the path, as a fraction of the short side (it turns the
            object's motion around).
        feather: width of the soft edge of the mask, pixels.
        kinds: weights of the paths ``"enter"`` (starts outside the frame), ``"leave"`` (starts inside, goes
            out), ``"cross"`` (enters, then leaves if fast enough) and ``"wander"`` (stays around), in that
            order.
    """

    count: tuple[int, int] = (1, 3)
    size: tuple[float, float] = (0.12, 0.25)
    speed: tuple[float, float] = (0.004, 0.012)
    spin: float = 1.5
    wobble: float = 0.04
    feather: float = 2.5
    kinds: tuple[float, float, float, float] = (1.0, 1.0, 0.5, 1.5)


_KINDS = ("enter", "leave", "cross", "wander")


@dataclass
class PointTruth:
    """Truth of points of one frame in every frame of a :class:`RealisticSequence`.

    Attributes:
        positions: ``(T,N,2)`` (x, y) in every frame (also where the point is hidden or out of the image).
        visible: ``(T,N)`` bool: inside the image and not hidden by an object in front of it.
        inside: ``(T,N)`` bool: inside the image (with the requested border).
        occluded: ``(T,N)`` bool: hidden by an object in front of the point's layer.
        layer: ``(N,)`` int64: 0 for the background, ``k`` for the ``k``-th object.
    """

    positions: torch.Tensor
    visible: torch.Tensor
    inside: torch.Tensor
    occluded: torch.Tensor
    layer: torch.Tensor


def _bilinear(image: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Values of a 2-D image at ``points (M,2)`` (x, y), bilinear, 0 outside."""
    h, w = image.shape
    x, y = points[:, 0], points[:, 1]
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = x - x0, y - y0
    out = np.zeros(points.shape[0], np.float64)
    for dx, dy, weight in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        xi, yi = x0 + dx, y0 + dy
        ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
        out[ok] += weight[ok] * image[yi[ok], xi[ok]]
    return out


def _apply(matrices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``(S,3,3)`` homographies applied to ``(N,2)`` points -> ``(S,N,2)`` (float64)."""
    p = np.concatenate([points, np.ones((points.shape[0], 1))], axis=1)
    q = np.einsum("sij,nj->sni", matrices, p)
    w = q[..., 2:]
    w = np.where(np.abs(w) < 1e-12, 1e-12, w)
    return q[..., :2] / w


class _Object:
    """One foreground object: a premultiplied sprite with a soft mask, and its path over time."""

    def __init__(
        self,
        rng: np.random.Generator,
        photo: np.ndarray,
        config: ForegroundObjects,
        image_size: Size,
        num_frames: int,
    ) -> None:
        h, w = image_size
        short = float(min(h, w))
        radius = 0.5 * short * rng.uniform(*config.size)
        # soft random mask: a star-shaped blob, its radius a few random harmonics of the angle
        orders = np.arange(2, 6)
        amplitude = rng.uniform(0.0, 0.3, size=orders.size) / orders
        phase = rng.uniform(0.0, 2.0 * math.pi, size=orders.size)
        feather = max(0.5, float(config.feather))
        reach = radius * (1.0 + amplitude.sum())
        half = int(math.ceil(reach + feather + 2.0))
        side = 2 * half + 1
        ys, xs = np.mgrid[0:side, 0:side].astype(np.float64) - half
        rho, theta = np.hypot(xs, ys), np.arctan2(ys, xs)
        edge = radius * (
            1.0
            + np.sum(amplitude[:, None, None] * np.cos(orders[:, None, None] * theta + phase[:, None, None]), axis=0)
        )
        alpha = np.clip(0.5 + (edge - rho) / feather, 0.0, 1.0).astype(np.float32)
        # texture: a random crop of the photo, at a random scale, with a small tone change
        ph, pw = photo.shape[:2]
        factor = side * rng.uniform(1.2, 2.5) / min(ph, pw)
        size = (max(side, int(round(pw * factor))), max(side, int(round(ph * factor))))
        scaled = cv2.resize(photo, size, interpolation=cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR)
        scaled = scaled.reshape(size[1], size[0], *photo.shape[2:])
        y0 = int(rng.integers(0, size[1] - side + 1))
        x0 = int(rng.integers(0, size[0] - side + 1))
        texture = scaled[y0 : y0 + side, x0 : x0 + side].astype(np.float32)
        texture = np.clip(texture * rng.uniform(0.8, 1.2) + rng.uniform(-0.08, 0.08), 0.0, 1.0)
        a = alpha if texture.ndim == 2 else alpha[..., None]
        self.alpha = alpha
        self.sprite = np.dstack([texture * a, alpha]).astype(np.float32)  # premultiplied colour, then alpha
        self.half = float(half)
        self.radius = float(reach)
        self.image_size = image_size
        # path: drift + wobble + spin + zoom, placed so that it enters / leaves as its kind says
        weights = np.array([max(0.0, float(v)) for v in config.kinds])
        kind = _KINDS[int(rng.choice(len(_KINDS), p=weights / weights.sum()))]
        self.kind = kind
        angle = rng.uniform(0.0, 2.0 * math.pi)
        direction = np.array([math.cos(angle), math.sin(angle)])
        speed = short * rng.uniform(*config.speed) * (0.4 if kind == "wander" else 1.0)
        last = max(1.0, num_frames - 1.0)
        point = np.array([rng.uniform(0.2, 0.8) * (w - 1), rng.uniform(0.2, 0.8) * (h - 1)])
        if kind in ("enter", "cross"):  # fully inside, just past the edge, at time ``when``
            when = last * (rng.uniform(0.35, 0.6) if kind == "enter" else rng.uniform(0.25, 0.4))
            depth = rng.uniform(1.0, 1.5) * self.radius
            target = point - direction * max(0.0, self._exit_distance(point, -direction) - depth)
            speed = max(speed, (depth + self.radius) / when)
            start = target - direction * speed * when
        elif kind == "leave":  # starts inside, a few radii from the edge it leaves by
            ahead = self._exit_distance(point, direction)
            start = point + direction * max(0.0, ahead - rng.uniform(1.0, 3.0) * self.radius)
            speed = max(speed, (self._exit_distance(start, direction) + self.radius) / (0.85 * last))
        else:
            start = point
        self.start = start
        self.velocity = direction * min(speed, 0.06 * short)
        self.spin = rng.uniform(-config.spin, config.spin)
        self.angle0 = rng.uniform(-180.0, 180.0)
        self.wobble = SmoothCurve(rng, 4, (10.0, 40.0))
        self.wobble_amp = np.array([config.wobble * short, config.wobble * short, 6.0, 0.06])

    def _exit_distance(self, point: np.ndarray, direction: np.ndarray) -> float:
        """Distance from ``point`` to the frame's border along ``direction``."""
        h, w = self.image_size
        steps = []
        for value, d, size in ((point[0], direction[0], w), (point[1], direction[1], h)):
            if d > 1e-9:
                steps.append((size - 1 - value) / d)
            elif d < -1e-9:
                steps.append(-value / d)
        return float(min(steps)) if steps else 0.0

    def matrices(self, times: np.ndarray) -> np.ndarray:
        """``(S,3,3)`` similarity transforms from sprite pixels to frame pixels at ``times``."""
        times = np.atleast_1d(np.asarray(times, np.float64))
        wob = self.wobble(times) * self.wobble_amp
        centre = self.start + self.velocity * times[:, None] + wob[:, :2]
        rot = np.radians(self.angle0 + self.spin * times + wob[:, 2])
        scale = np.exp(wob[:, 3])
        c, s = np.cos(rot) * scale, np.sin(rot) * scale
        m = np.zeros((times.size, 3, 3))
        m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1] = c, -s, s, c
        m[:, 0, 2] = centre[:, 0] - (c - s) * self.half
        m[:, 1, 2] = centre[:, 1] - (s + c) * self.half
        m[:, 2, 2] = 1.0
        return m

    def composite(self, frame: np.ndarray, matrix: np.ndarray) -> None:
        """Paste the object at ``matrix`` (sprite -> frame) onto ``frame`` in place."""
        h, w = frame.shape[:2]
        side = self.sprite.shape[0]
        corners = np.array([[0, 0, 1], [side - 1, 0, 1], [0, side - 1, 1], [side - 1, side - 1, 1]], np.float64)
        xy = corners @ matrix.T
        x0, y0 = np.floor(xy[:, :2].min(axis=0)).astype(int) - 1
        x1, y1 = np.ceil(xy[:, :2].max(axis=0)).astype(int) + 1
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w - 1), min(y1, h - 1)
        if x1 < x0 or y1 < y0:
            return
        shift = np.array([[1.0, 0, -x0], [0, 1.0, -y0], [0, 0, 1]]) @ matrix
        warped = cv2.warpAffine(
            self.sprite,
            shift[:2],
            (x1 - x0 + 1, y1 - y0 + 1),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0,
        )
        warped = warped.reshape(y1 - y0 + 1, x1 - x0 + 1, -1)
        color, alpha = warped[..., :-1], warped[..., -1:]
        roi = frame[y0 : y1 + 1, x0 : x1 + 1]
        if frame.ndim == 2:
            roi[...] = roi * (1.0 - alpha[..., 0]) + color[..., 0]
        else:
            roi[...] = roi * (1.0 - alpha) + color

    def travel(self, t0: float, t1: float) -> float:
        """Largest motion of the object's outline from ``t0`` to ``t1``, pixels."""
        ends = self.matrices(np.array([t0, t1]))
        side = self.sprite.shape[0] - 1
        corners = np.array([[0.0, 0.0], [side, 0.0], [0.0, side], [side, side]])
        moved = _apply(ends, corners)
        return float(np.abs(moved[1] - moved[0]).max())


def _object_photos(photo: PhotoSource, objects: Optional[Photos]) -> list[PhotoRef]:
    """The photos objects are cut from: ``objects``, else the photo set holding ``photo`` (without it)."""
    if objects is not None:
        return photo_refs(objects)
    name = photo if isinstance(photo, str) else None
    pool = TRAIN_PHOTOS if name in TRAIN_PHOTOS else EVAL_PHOTOS
    return photo_refs([n for n in pool if n != name] or list(pool))


class RealisticSequence(RenderedSequence):
    """A hand-held video of a photo with objects moving on their own over it, and its exact truth.

    See the module notes for what is simulated. Frames are rendered on demand and depend only on
    ``(seed, t, visit)``; the geometry depends only on ``seed`` (and the motion / object settings), not on
    ``degrade``.

    Args:
        photo: the background: a photo name (:data:`~kornia_selc.data.PHOTO_NAMES`), an image path or a
            numpy image.
        num_frames: ``T``.
        image_size: ``(H, W)``; 480x640 by default.
        color: RGB frames instead of grayscale.
        seed: any non-negative int.
        degrade: a name in :data:`REALISTIC_PRESETS` (``True``: ``"low_quality"``, ``False``: no camera effect
            at all), or a :class:`~kornia_selc.data.SequenceDegradation`.
        motion: the camera's motion (:class:`HandheldMotion`, its defaults when ``None``).
        objects: the foreground objects (:class:`ForegroundObjects`, its defaults when ``None``);
            ``ForegroundObjects(count=(0, 0))`` for none.
        object_photos: photos the objects are cut from (see :func:`~kornia_selc.data.photos.photo_refs`); by default
            the other photos of the set that holds ``photo`` (:data:`~kornia_selc.data.EVAL_PHOTOS` or
            :data:`~kornia_selc.data.TRAIN_PHOTOS`; evaluation photos for any other background), so an
            evaluation sequence never shows a training photo.
        margin: spare photo around the view (see :func:`~kornia_selc.data.views.make_base`).
        name: the sequence's name; the photo's by default.

    Attributes:
        degradation: the :class:`~kornia_selc.data.SequenceDegradation` that ``degrade`` names.
        camera: the :class:`~kornia_selc.data.camera.SequenceCamera` drawn from it.
        num_objects: how many objects the sequence has (layers ``1 .. num_objects``, later ones in front).
        object_sources: names of the photos the objects were cut from.

    Example:
        >>> import torch
        >>> from kornia_selc.data import RealisticSequence
        >>> seq = RealisticSequence("coins", num_frames=6, image_size=(120, 160), seed=0)
        >>> seq.frames.shape
        torch.Size([6, 1, 120, 160])
        >>> truth = seq.truth(torch.tensor([[80.0, 60.0], [5.0, 5.0]]))
        >>> truth.positions.shape, truth.visible.shape, truth.layer.shape
        (torch.Size([6, 2, 2]), torch.Size([6, 2]), torch.Size([2]))
    """

    kind = 11
    presets = REALISTIC_PRESETS

    def __init__(
        self,
        photo: PhotoSource = "chelsea",
        num_frames: int = 40,
        image_size: Size = (480, 640),
        color: bool = False,
        seed: int = 0,
        degrade: Degrade = "clean",
        motion: Optional[HandheldMotion] = None,
        objects: Optional[ForegroundObjects] = None,
        object_photos: Optional[Photos] = None,
        margin: float = 0.5,
        name: Optional[str] = None,
    ) -> None:
        motion = HandheldMotion() if motion is None else motion
        objects = ForegroundObjects() if objects is None else objects
        if not isinstance(motion, HandheldMotion):
            raise DTypeError(f"motion must be a HandheldMotion, got {type(motion).__name__}")
        if not isinstance(objects, ForegroundObjects):
            raise DTypeError(f"objects must be a ForegroundObjects, got {type(objects).__name__}")
        lo, hi = objects.count
        if isinstance(lo, bool) or not isinstance(lo, int) or not isinstance(hi, int) or not 0 <= lo <= hi:
            raise ValueRangeError(f"objects.count must be (low, high) ints with 0 <= low <= high, got {objects.count}")
        super().__init__(photo, num_frames, image_size, color, seed, degrade, margin, name)
        rng_geo, _ = self.generators()
        self._placement = random_placement(rng_geo, self._base.shape, self.image_size, spread=0.5)
        self._pan = Trajectory(rng_geo, self.image_size, motion.pan)
        self._shake = Trajectory(rng_geo, self.image_size, motion.shake)
        count = int(rng_geo.integers(lo, hi + 1))
        refs = _object_photos(photo, object_photos) if count else []
        chosen = [refs[int(rng_geo.integers(len(refs)))] for _ in range(count)]
        self._objects = [
            _Object(rng_geo, ref.load(self.color), objects, self.image_size, self.num_frames) for ref in chosen
        ]
        self.object_sources = [ref.name for ref in chosen]
        self.num_objects = count

    # ------------------------------------------------------------------------------------------- geometry
    def views(self, times: Union[float, np.ndarray]) -> np.ndarray:
        """``(S,3,3)`` homographies from frame pixels to background-photo pixels at ``times``."""
        t = np.atleast_1d(np.asarray(times, np.float64))
        return self._placement @ self._pan.motion(t) @ self._shake.motion(t)

    def object_transforms(self, times: Union[float, np.ndarray]) -> np.ndarray:
        """``(L,S,3,3)`` transforms from each object's sprite pixels to frame pixels at ``times``."""
        t = np.atleast_1d(np.asarray(times, np.float64))
        if not self._objects:
            return np.zeros((0, t.size, 3, 3))
        return np.stack([o.matrices(t) for o in self._objects])

    @property
    def object_kinds(self) -> list[str]:
        """The path kind of each object (``"enter"``, ``"leave"``, ``"cross"``, ``"wander"``)."""
        return [o.kind for o in self._objects]

    def _travel(self, t0: float, t1: float) -> float:
        h, w = self.image_size
        corners = np.array([[0.0, 0.0], [w - 1.0, 0.0], [0.0, h - 1.0], [w - 1.0, h - 1.0]])
        ends = self.views(np.array([t0, t1]))
        moved = _apply(np.linalg.inv(ends[:1]) @ ends[1:], corners)[0]  # where frame-t1 pixels were at t0
        travel = float(np.abs(moved - corners).max())
        for obj in self._objects:
            travel = max(travel, obj.travel(t0, t1))
        return travel

    # ------------------------------------------------------------------------------------------- frames
    def scene_numpy(self, t: int, sharp: bool = False) -> np.ndarray:
        """The scene of frame ``t`` before the camera's effects: the composites averaged over the shutter.

        Args:
            t: frame index.
            sharp: one composite at time ``t`` (no motion blur).
        """
        t = check_index(t, self.num_frames, "frames")
        times = np.array([float(t)]) if sharp else exposure_times(t, self.camera.shutter, self._travel)
        views = self.views(times)
        moves = self.object_transforms(times)
        total = np.zeros(self.image_size + ((3,) if self.color else ()), np.float32)
        for s in range(times.size):
            frame = render_view(self._base, views[s], self.image_size).copy()
            for k, obj in enumerate(self._objects):
                obj.composite(frame, moves[k, s])
            total += frame
        return np.clip(total / np.float32(times.size), 0.0, 1.0)

    def render_numpy(self, t: int, clean: bool = False, visit: int = 0) -> np.ndarray:
        """Frame ``t`` as a numpy ``(H,W)`` / ``(H,W,3)`` float32 image.

        Args:
            t: frame index.
            clean: the sharp scene at time ``t``, no camera effect at all.
            visit: which visit of the frame; each visit gets its own noise, everything else is the same.
        """
        scene = self.scene_numpy(t, sharp=clean)
        return scene if clean else self.camera.apply(scene, check_index(t, self.num_frames, "frames"), visit)

    def round_trip(self, length: Optional[int] = None) -> RoundTrip:
        """Frames ``0 .. K`` then ``K-1 .. 0``, the way back with fresh noise (``K = T - 1`` by default).

        The scene of each frame is rendered once; the camera (noise, JPEG) is applied per visit. The truth of
        clip frame ``i`` is the truth of source frame ``times[i]``.
        """
        k = self.num_frames - 1 if length is None else check_count(length, "length")
        if k > self.num_frames - 1:
            raise ValueRangeError(f"length must be <= num_frames - 1 = {self.num_frames - 1}, got {length}")
        times, visits = round_trip_order(k)
        scenes = [self.scene_numpy(t) for t in range(k + 1)]
        frames = [as_image(self.camera.apply(scenes[t], int(t), int(v))) for t, v in zip(times, visits)]
        return RoundTrip(torch.cat(frames), torch.from_numpy(times), torch.from_numpy(visits), self.name)

    # ------------------------------------------------------------------------------------------- truth
    def _alpha(self, k: int, frame_points: np.ndarray, transforms: np.ndarray) -> np.ndarray:
        """Mask of object ``k`` at ``frame_points (S,N,2)`` given its ``(S,3,3)`` transforms -> ``(S,N)``."""
        inverse = np.linalg.inv(transforms)
        p = np.concatenate([frame_points, np.ones(frame_points.shape[:2] + (1,))], axis=2)
        q = np.einsum("sij,snj->sni", inverse, p)
        sprite = q[..., :2] / q[..., 2:]
        return _bilinear(self._objects[k].alpha, sprite.reshape(-1, 2)).reshape(frame_points.shape[:2])

    def truth(self, points: torch.Tensor, frame: int = 0, border: float = 0.0) -> PointTruth:
        """Where points of frame ``frame`` are in every frame, whether they are visible, which layer they are on.

        A point belongs to the frontmost object whose mask covers it by more than half at frame ``frame``,
        else to the background. It is visible in frame ``t`` when it lies at least ``border`` pixels inside the
        image and no object in front of its layer covers it by more than half there.

        Args:
            points: ``(N,2)`` floating point (x, y) pixels of frame ``frame`` (N may be 0).
            frame: the frame the points are given in.
            border: margin for ``inside``, pixels.

        Returns:
            :class:`PointTruth` (positions with the points' dtype and device).
        """
        points = self.check_points(points, "points")
        f = check_index(frame, self.num_frames, "frames")
        p = points.detach().cpu().to(torch.float64).numpy()
        n = p.shape[0]
        times = np.arange(self.num_frames, dtype=np.float64)
        moves = self.object_transforms(times)  # (L,T,3,3)
        layer = np.zeros(n, np.int64)
        for k in range(self.num_objects):
            covered = self._alpha(k, p[None], moves[k, f : f + 1])[0] > 0.5
            layer[covered] = k + 1
        views = self.views(times)
        base = _apply(views[f : f + 1], p)[0]  # background-photo pixels
        positions = _apply(np.linalg.inv(views), base)  # (T,N,2)
        for k in range(self.num_objects):
            on = layer == k + 1
            if on.any():
                sprite = _apply(np.linalg.inv(moves[k, f : f + 1]), p[on])[0]
                positions[:, on] = _apply(moves[k], sprite)
        occluded = np.zeros((self.num_frames, n), bool)
        for k in range(self.num_objects):
            behind = layer < k + 1
            if behind.any():
                occluded[:, behind] |= self._alpha(k, positions[:, behind], moves[k]) > 0.5
        h, w = self.image_size
        x, y = positions[..., 0], positions[..., 1]
        inside = np.isfinite(positions).all(axis=-1) & (x >= border) & (x <= w - 1 - border)
        inside &= (y >= border) & (y <= h - 1 - border)
        device = points.device
        return PointTruth(
            positions=torch.from_numpy(positions).to(device, points.dtype),
            visible=torch.from_numpy(inside & ~occluded).to(device),
            inside=torch.from_numpy(inside).to(device),
            occluded=torch.from_numpy(occluded).to(device),
            layer=torch.from_numpy(layer).to(device),
        )

    def ground_truth(
        self, points0: torch.Tensor, border: float = 0.0, frame: int = 0
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(positions (T,N,2), visible (T,N))`` of points of frame ``frame`` (as
        :meth:`SyntheticSequence.ground_truth <kornia_selc.data.SyntheticSequence.ground_truth>`)."""
        truth = self.truth(points0, frame=frame, border=border)
        return truth.positions, truth.visible


class RealisticSequences(RenderedSequences):
    """A dataset of :class:`RealisticSequence` videos, or of clips of ``clip_length`` consecutive frames.

    Sequence ``k`` uses photo ``k % len(photos)`` as its background (objects from the other photos of the
    set) and depends only on ``(seed, k)``. Items are dicts with ``frames`` ``(T,C,H,W)``, ``name``,
    ``sequence`` and ``start``.

    Args:
        num_sequences: how many sequences.
        num_frames: frames per sequence.
        degrade: as for :class:`RealisticSequence`.
        photos: ``"train"`` (default) or ``"eval"``, or any photo specification (objects are cut from the
            other photos of the same set).
        clip_length: ``None`` for whole sequences, else frames per clip.
        clip_stride: first-frame step between clips (``clip_length`` by default).
        seed: any non-negative int.
        image_size: ``(H, W)``.
        color: RGB frames.
        margin: spare photo around the view.

    Example:
        >>> from kornia_selc.data import RealisticSequences
        >>> clips = RealisticSequences(num_sequences=2, num_frames=6, clip_length=3, image_size=(60, 80))
        >>> len(clips), clips[3]["frames"].shape, clips[3]["start"]
        (4, torch.Size([3, 1, 60, 80]), 3)
    """

    sequence_type = RealisticSequence

    def __init__(
        self,
        num_sequences: int = 100,
        num_frames: int = 40,
        *,
        degrade: Degrade = "clean",
        photos: Photos = "train",
        clip_length: Optional[int] = None,
        clip_stride: Optional[int] = None,
        seed: int = 0,
        image_size: Size = (480, 640),
        color: bool = False,
        margin: float = 0.5,
    ) -> None:
        super().__init__(
            num_sequences, num_frames, clip_length, clip_stride, photos, image_size, color, seed, degrade, margin
        )
        self.photos = photos

    def sequence(self, index: int) -> RealisticSequence:
        """Sequence ``index`` as a :class:`RealisticSequence` (objects cut from the other photos)."""
        p, name, seed = self._source(index)
        sources = [ref.source for j, ref in enumerate(self._photos.refs) if j != p]
        return RealisticSequence(
            self._photos.base(p),
            num_frames=self.num_frames,
            image_size=self.image_size,
            color=self.color,
            seed=seed,
            degrade=self.degradation,
            object_photos=sources or [self._photos.refs[p].source],
            margin=self.margin,
            name=name,
        )
