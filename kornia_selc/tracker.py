"""SELCTracker: follow a few hundred keypoints through a video, frame by frame (a SLAM / VIO front end).

The tracker turns the pairwise matcher of :mod:`kornia_selc.matching` into a multi-frame front end:

* **Reuse of the dense map.** The patches cut in frame ``t`` (around the positions predicted for ``t``)
  are the source patches for frame ``t + 1``: their dense maps are kept, and the track's position inside them
  (:func:`~kornia_selc.image_to_patch`, generally not the patch centre) is where the source descriptor is
  sampled (:func:`~kornia_selc.match_dense`). Each frame therefore runs the descriptor once per track, on
  the new frame only.
* **Coarse-to-fine pyramid.** A coarse level covers a ``window_size`` window (about 1/8 of the image's
  short side, e.g. 128 px at 1080p) resampled to the patch size; the fine level works at full resolution
  around its estimate. ``coarse="auto"`` (default) runs the fine level first around the motion prediction
  and the coarse level only for the tracks whose fine match fails or peaks near the patch border;
  ``coarse="always"`` runs both levels for every track (the paper's scheme, Sec. VI-D).
* **Anchor check against drift.** The descriptor of each track at the frame where it was detected is kept
  as its *anchor*. Every frame the anchor is correlated with the new fine dense map (the inference-time use
  of the paper's multi-frame consistency, Eq. 16-17). When the anchor's peak similarity reaches
  ``anchor_min_similarity`` and its sub-pixel peak lies farther than ``anchor_threshold`` pixels from the
  frame-to-frame estimate, the track has drifted (or jumped to a look-alike) and is marked lost; when it lies
  within the threshold, ``anchor="correct"`` (default) moves the track onto the anchor's estimate, so
  frame-to-frame errors do not accumulate (the template-update strategy of Matthews et al., PAMI 2004);
  ``anchor="check"`` only marks drifted tracks lost. A weaker anchor peak (the appearance changed) leaves
  the frame-to-frame estimate as it is.
* **Track management.** A track is lost when its fine peak similarity is below ``min_confidence``, when the
  mutual check (match back into the source map) lands more than ``mutual_threshold`` pixels from the
  source point, when the anchor check flags it, when it comes closer than ``border`` pixels to the image
  edge, or when the geometric check rejects it (RANSAC fundamental matrix between the previous and the new
  positions, as VINS front ends do, or a homography). Lost tracks are reported once (status
  :attr:`TrackStatus.LOST`) and dropped; FAST corners (OpenCV, with NMS, via
  :func:`kornia_selc.supervision.detect_fast`) refill the set to ``max_points``, at least ``min_distance``
  pixels from the live tracks, as VINS front ends do.

The tracker runs under :func:`torch.inference_mode`: it is the deployment API, not the differentiable one
(use :func:`~kornia_selc.local_match` for training).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Optional, Union, cast

import cv2
import kornia.color
import numpy as np
import torch
from torch import nn

from ._checks import check_floating, check_positive, check_tensor
from .errors import DeviceError, DTypeError, ShapeError, ValueRangeError
from .matching import find_peaks, match_dense, sample_descriptors, similarity_map
from .patches import antialias_downsample, extract_patches, image_to_patch, patch_to_image
from .refine import quadratic_refine, soft_argmax_refine

__all__ = [
    "SELCTracker",
    "TrackStatus",
    "TrackerOutput",
    "default_min_distance",
    "default_window_size",
]

FrameLike = Union[torch.Tensor, np.ndarray]


class TrackStatus(enum.IntEnum):
    """Status of a track in one :class:`TrackerOutput`."""

    #: followed from the previous frame.
    TRACKED = 0
    #: detected in this frame (FAST); its position is the corner itself.
    NEW = 1
    #: lost in this frame; reported once with its last reliable position, then dropped.
    LOST = 2


def default_window_size(height: int, width: int, patch_size: int = 32) -> int:
    """Coarse search window for a resolution: about 1/8 of the short side, a multiple of ``patch_size``.

    At least twice the patch size, so that the coarse level always widens the search. For 32 px patches:
    64 at 480p, 96 at 720p, 128 at 1080p, 192 at 2560x1440, 256 at 4K.

    Example:
        >>> from kornia_selc.tracker import default_window_size
        >>> default_window_size(1080, 1920)
        128
    """
    check_positive(height, "height", integer=True)
    check_positive(width, "width", integer=True)
    check_positive(patch_size, "patch_size", integer=True)
    factor = max(2, int(round(min(height, width) / (8.0 * patch_size))))
    return factor * patch_size


def default_min_distance(height: int, width: int) -> float:
    """Smallest distance between tracked points for a resolution: 1/24 of the short side, at least 8 px.

    20 px at 480p, 45 px at 1080p.

    Example:
        >>> from kornia_selc.tracker import default_min_distance
        >>> default_min_distance(480, 640)
        20.0
    """
    check_positive(height, "height", integer=True)
    check_positive(width, "width", integer=True)
    return float(max(8.0, round(min(height, width) / 24.0)))


@dataclass
class TrackerOutput:
    """What :meth:`SELCTracker.update` returns for one frame.

    The rows are the live tracks (status ``TRACKED`` or ``NEW``), in the order of :attr:`SELCTracker.ids`
    after the call, followed by the tracks lost in this frame (status ``LOST``).

    Attributes:
        ids: track ids :math:`(N,)` int64, unique over the tracker's life (until :meth:`SELCTracker.reset`).
        positions: (x, y) pixels in this frame :math:`(N,2)`; for lost tracks the last reliable position
            (in the previous frame).
        status: :class:`TrackStatus` values :math:`(N,)` uint8.
        confidence: fine-level peak similarity of the match :math:`(N,)` (cosine, at most 1); 1 for new
            tracks.
        age: frames since the track was detected :math:`(N,)` int64 (0 for new tracks).
        frame_index: index of the frame since the last reset (0 for the first).
    """

    ids: torch.Tensor
    positions: torch.Tensor
    status: torch.Tensor
    confidence: torch.Tensor
    age: torch.Tensor
    frame_index: int

    @property
    def tracked(self) -> torch.Tensor:
        """Boolean mask of the rows with status ``TRACKED``."""
        return self.status == int(TrackStatus.TRACKED)

    @property
    def new(self) -> torch.Tensor:
        """Boolean mask of the rows with status ``NEW``."""
        return self.status == int(TrackStatus.NEW)

    @property
    def lost(self) -> torch.Tensor:
        """Boolean mask of the rows with status ``LOST``."""
        return self.status == int(TrackStatus.LOST)

    @property
    def alive(self) -> torch.Tensor:
        """Boolean mask of the live rows (``TRACKED`` or ``NEW``)."""
        return self.status != int(TrackStatus.LOST)

    def numpy(self) -> dict[str, np.ndarray]:
        """The fields as numpy arrays (``ids``, ``positions``, ``status``, ``confidence``, ``age``)."""
        return {
            "ids": self.ids.cpu().numpy(),
            "positions": self.positions.float().cpu().numpy(),
            "status": self.status.cpu().numpy(),
            "confidence": self.confidence.float().cpu().numpy(),
            "age": self.age.cpu().numpy(),
        }

    def __len__(self) -> int:
        return int(self.ids.shape[0])


def _module_device_dtype(module: nn.Module) -> tuple[Optional[torch.device], torch.dtype]:
    for t in list(module.parameters()) + list(module.buffers()):
        if t.is_floating_point():
            return t.device, t.dtype
    return None, torch.float32


def _to_level(points: torch.Tensor, k: int) -> torch.Tensor:
    """Image pixels -> pixels of the image box-filtered by ``k`` (see :func:`antialias_downsample`)."""
    return (points - (k - 1) / 2.0) / k


def _inside(points: torch.Tensor, height: int, width: int, border: float = 0.0) -> torch.Tensor:
    x, y = points[:, 0], points[:, 1]
    lo_x, hi_x, lo_y, hi_y = border, width - 1 - border, border, height - 1 - border
    return torch.isfinite(points).all(dim=1) & (x >= lo_x) & (x <= hi_x) & (y >= lo_y) & (y <= hi_y)


@dataclass
class _Frame:
    image: torch.Tensor  # (1,C,H,W) in the descriptor's channels
    gray_u8: Optional[np.ndarray]  # (H,W) uint8 for FAST, when cheap to have
    gray: Optional[torch.Tensor]  # (1,1,H,W) when image has 3 channels and gray_u8 is not known
    level: Optional[torch.Tensor] = None  # box-filtered image of the coarse level
    level_k: int = 1

    def u8(self) -> np.ndarray:
        if self.gray_u8 is None:
            g = self.gray if self.gray is not None else self.image
            self.gray_u8 = (g[0, 0] * 255.0).round_().clamp_(0, 255).to(torch.uint8).cpu().numpy()
        return self.gray_u8


class SELCTracker:
    r"""Multi-frame keypoint tracker with the SELC descriptor (module docstring: what each step does).

    Feed frames one by one with :meth:`update` (or call the tracker). Each call returns a
    :class:`TrackerOutput` with the ids, positions, status, confidence and age of every track.

    Args:
        descriptor: dense patch descriptor ``(M,C,P,P) -> (M,D,P,P)``, L2-normalised per pixel (default:
            :meth:`SELCDescriptor.from_pretrained() <kornia_selc.SELCDescriptor.from_pretrained>`). Its
            ``in_channels`` attribute (1 if absent) selects gray or RGB input. Computation runs on the device
            and in the dtype of its parameters. The tracker puts it in ``eval()`` mode.
        max_points: number of tracks kept (refilled by FAST re-detection).
        patch_size: side ``P`` of the patches (both levels).
        window_size: coarse search window in pixels; ``None`` picks :func:`default_window_size` from the
            first frame's resolution.
        pyramid: use the coarse level (``False``: fine level only, motion must stay within ``P/2 - 4`` px
            of the prediction).
        coarse: ``"auto"`` (coarse level only for tracks whose fine match fails or peaks within 4 px of the
            patch border) or ``"always"``.
        min_distance: smallest distance between a new corner and any track; ``None`` picks
            :func:`default_min_distance`.
        fast_threshold: FAST threshold (0..255 scale).
        border: no corner is detected closer than this to the image border (pixels).
        min_confidence: smallest fine-level peak similarity of a tracked point.
        mutual_threshold: largest back-match error in pixels.
        anchor: ``"correct"``, ``"check"`` or ``"off"`` (see the module docstring).
        anchor_threshold: largest distance in pixels between the anchor's peak and the track.
        anchor_min_similarity: anchor peak similarity from which the anchor is trusted.
        motion_model: ``"constant_velocity"`` (search around position + last displacement) or ``"none"``
            (around the last position). A ``predicted`` argument of :meth:`update` overrides it.
        redetect: refill to ``max_points`` with FAST corners every frame.
        geometric_check: ``"fundamental"`` (default, as VINS front ends: RANSAC fundamental matrix between
            the previous and the new positions of the tracked points, OpenCV), ``"homography"`` (for planar
            scenes or pure rotation) or ``None``; points farther than ``geometric_threshold`` pixels from the
            model are marked lost; when the best model explains fewer than 30 % of them, all are (the scene
            changed). Skipped with fewer than 16 (fundamental) or 8 (homography) tracked points.
        geometric_threshold: RANSAC threshold in pixels.
        subpixel: ``"soft"`` (soft-argmax) or ``"quadratic"`` peak refinement.
        temperature: soft-argmax temperature.
        refine_window: soft-argmax window (odd).
        nms_radius: radius excluded around the peak before the second peak is taken.
        color_order: channel order of ``HxWx3`` numpy frames, ``"rgb"`` or ``"bgr"`` (OpenCV).
        channels_last: convert the descriptor's weights to channels-last memory format, in place (same
            values, faster convolutions and upsampling on CPU).
        compile: run the descriptor through :func:`torch.compile` (``dynamic=True``): the same network and
            results to rounding, two to three times faster on CPU for :class:`~kornia_selc.SELCDescriptor`,
            after a one-off compilation (seconds to a minute; it needs a C++ compiler).

    Example:
        >>> import skimage.data
        >>> tracker = SELCTracker(SELCDescriptor(), max_points=50)
        >>> image = skimage.data.camera()[:240, :320]
        >>> first = tracker.update(image)
        >>> out = tracker.update(np.roll(image, 1, axis=1))
        >>> out.positions.shape[1], int(first.new.sum())
        (2, 50)
    """

    def __init__(
        self,
        descriptor: Optional[nn.Module] = None,
        max_points: int = 500,
        patch_size: int = 32,
        window_size: Optional[int] = None,
        pyramid: bool = True,
        coarse: str = "auto",
        min_distance: Optional[float] = None,
        fast_threshold: int = 20,
        border: int = 4,
        min_confidence: float = 0.8,
        mutual_threshold: float = 1.0,
        anchor: str = "correct",
        anchor_threshold: float = 2.0,
        anchor_min_similarity: float = 0.8,
        motion_model: str = "constant_velocity",
        redetect: bool = True,
        geometric_check: Optional[str] = "fundamental",
        geometric_threshold: float = 1.0,
        subpixel: str = "soft",
        temperature: float = 0.02,
        refine_window: int = 5,
        nms_radius: int = 2,
        color_order: str = "rgb",
        channels_last: bool = True,
        compile: bool = False,
    ) -> None:
        check_positive(max_points, "max_points", integer=True)
        check_positive(patch_size, "patch_size", integer=True)
        if patch_size < 8:
            raise ValueRangeError(f"patch_size must be >= 8, got {patch_size}")
        if window_size is not None:
            check_positive(window_size, "window_size", integer=True)
            if window_size < patch_size:
                raise ValueRangeError(f"window_size must be >= patch_size ({patch_size}), got {window_size}")
        if coarse not in ("auto", "always"):
            raise ValueRangeError(f"coarse must be 'auto' or 'always', got {coarse!r}")
        if min_distance is not None:
            check_positive(min_distance, "min_distance", allow_zero=True)
        check_positive(fast_threshold, "fast_threshold", integer=True)
        check_positive(border, "border", integer=True, allow_zero=True)
        if not isinstance(min_confidence, (int, float)) or not -1.0 <= min_confidence <= 1.0:
            raise ValueRangeError(f"min_confidence must be a number in [-1, 1], got {min_confidence!r}")
        check_positive(mutual_threshold, "mutual_threshold")
        if anchor not in ("correct", "check", "off"):
            raise ValueRangeError(f"anchor must be 'correct', 'check' or 'off', got {anchor!r}")
        check_positive(anchor_threshold, "anchor_threshold")
        if not isinstance(anchor_min_similarity, (int, float)) or not -1.0 <= anchor_min_similarity <= 1.0:
            raise ValueRangeError(
                f"anchor_min_similarity must be a number in [-1, 1], got {anchor_min_similarity!r}"
            )
        if motion_model not in ("constant_velocity", "none"):
            raise ValueRangeError(f"motion_model must be 'constant_velocity' or 'none', got {motion_model!r}")
        if geometric_check not in (None, "fundamental", "homography"):
            raise ValueRangeError(
                f"geometric_check must be None, 'fundamental' or 'homography', got {geometric_check!r}"
            )
        check_positive(geometric_threshold, "geometric_threshold")
        if subpixel not in ("soft", "quadratic"):
            raise ValueRangeError(f"subpixel must be 'soft' or 'quadratic', got {subpixel!r}")
        check_positive(temperature, "temperature")
        check_positive(refine_window, "refine_window", integer=True)
        if refine_window % 2 != 1:
            raise ValueRangeError(f"refine_window must be odd, got {refine_window}")
        check_positive(nms_radius, "nms_radius", integer=True, allow_zero=True)
        if color_order not in ("rgb", "bgr"):
            raise ValueRangeError(f"color_order must be 'rgb' or 'bgr', got {color_order!r}")
        if descriptor is None:
            from .descriptor import SELCDescriptor

            descriptor = SELCDescriptor.from_pretrained()
        if not isinstance(descriptor, nn.Module):
            raise DTypeError(f"descriptor must be a torch.nn.Module, got {type(descriptor).__name__}")
        if channels_last:
            descriptor = descriptor.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        self.descriptor = descriptor.eval()
        self.in_channels = int(getattr(descriptor, "in_channels", 1))
        if self.in_channels not in (1, 3):
            raise ValueRangeError(f"descriptor.in_channels must be 1 or 3, got {self.in_channels}")
        self.max_points = int(max_points)
        self.patch_size = int(patch_size)
        self.window_size = None if window_size is None else int(window_size)
        self.pyramid = bool(pyramid)
        self.coarse = coarse
        self.min_distance = None if min_distance is None else float(min_distance)
        self.fast_threshold = int(fast_threshold)
        self.border = int(border)
        self.min_confidence = float(min_confidence)
        self.mutual_threshold = float(mutual_threshold)
        self.anchor = anchor
        self.anchor_threshold = float(anchor_threshold)
        self.anchor_min_similarity = float(anchor_min_similarity)
        self.motion_model = motion_model
        self.redetect = bool(redetect)
        self.geometric_check = geometric_check
        self.geometric_threshold = float(geometric_threshold)
        self.subpixel = subpixel
        self.temperature = float(temperature)
        self.refine_window = int(refine_window)
        self.nms_radius = int(nms_radius)
        self.color_order = color_order
        self.edge_margin = 4
        self._forward: nn.Module = self.descriptor
        if compile:
            self._forward = cast(nn.Module, torch.compile(self.descriptor, dynamic=True))
        #: counts of the last update: ``tracked``, ``new``, ``lost``, ``coarse`` (tracks that ran the
        #: coarse level), ``described`` (patches through the descriptor).
        self.stats: dict[str, int] = {}
        self.reset()

    # ------------------------------------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget every track and the previous frame; the next :meth:`update` starts afresh (ids from 0)."""
        self._frame: Optional[_Frame] = None
        self._size: Optional[tuple[int, int]] = None
        self._window = self.window_size
        self._min_distance = self.min_distance
        self._frame_index = -1
        self._next_id = 0
        # Per-slot state. A slot holds one track (id >= 0) or is free (id -1); the dense maps of all slots
        # live in one tensor that is replaced, never copied, each frame (new tracks fill the free slots).
        self._ids = torch.zeros(0, dtype=torch.long)
        self._pos = torch.zeros(0, 2)
        self._vel = torch.zeros(0, 2)
        self._age = torch.zeros(0, dtype=torch.long)
        self._anchor: Optional[torch.Tensor] = None
        self._fine_dense: Optional[torch.Tensor] = None
        self._fine_centres = torch.zeros(0, 2)
        self._coarse_desc: Optional[torch.Tensor] = None
        self._coarse_ok = torch.zeros(0, dtype=torch.bool)

    @property
    def _live(self) -> torch.Tensor:
        return self._ids >= 0

    @property
    def ids(self) -> torch.Tensor:
        """Ids of the live tracks :math:`(K,)`, the row order that ``predicted`` of :meth:`update` follows."""
        return self._ids[self._live]

    @property
    def positions(self) -> torch.Tensor:
        """Positions of the live tracks in the last frame :math:`(K,2)`, in the order of :attr:`ids`."""
        return self._pos[self._live]

    @property
    def num_tracks(self) -> int:
        """Number of live tracks."""
        return int(self._live.sum())

    @property
    def frame_index(self) -> int:
        """Index of the last frame since the last reset (``-1`` before the first)."""
        return self._frame_index

    @property
    def coarse_scale(self) -> float:
        """Image pixels per patch pixel of the coarse level (known after the first frame)."""
        window = self._window if self._window is not None else self.patch_size
        return window / self.patch_size

    # ------------------------------------------------------------------------------------------ frames
    def _device_dtype(self, frame: FrameLike) -> tuple[torch.device, torch.dtype]:
        device, dtype = _module_device_dtype(self.descriptor)
        if isinstance(frame, torch.Tensor):
            if device is not None and frame.device != device:
                raise DeviceError(
                    f"frame is on {frame.device} but the descriptor is on {device}; "
                    "move them to the same device"
                )
            return frame.device, dtype
        return (device if device is not None else torch.device("cpu")), dtype

    def _prepare(self, frame: FrameLike) -> _Frame:
        device, dtype = self._device_dtype(frame)
        if isinstance(frame, np.ndarray):
            return self._prepare_numpy(frame, device, dtype)
        frame = check_tensor(frame, "frame")
        if frame.dim() == 3:
            frame = frame[None]
        if frame.dim() != 4 or frame.shape[0] != 1:
            raise ShapeError(f"frame must have shape (C,H,W) or (1,C,H,W), got {tuple(frame.shape)}")
        check_floating(frame, "frame")
        if frame.shape[1] not in (1, 3):
            raise ShapeError(f"frame must have 1 or 3 channels, got shape {tuple(frame.shape)}")
        if frame.shape[-1] < 1 or frame.shape[-2] < 1:
            raise ShapeError(f"frame must have a non-empty spatial size, got {tuple(frame.shape)}")
        image = frame.to(dtype)
        gray = None
        if image.shape[1] == 3:
            gray = kornia.color.rgb_to_grayscale(image)
            if self.in_channels == 1:
                image, gray = gray, None
        elif self.in_channels == 3:
            image = image.expand(-1, 3, -1, -1)
            gray = frame.to(dtype)
        return _Frame(image=image, gray_u8=None, gray=gray)

    def _prepare_numpy(self, frame: np.ndarray, device: torch.device, dtype: torch.dtype) -> _Frame:
        if frame.ndim == 3 and frame.shape[2] == 1:
            frame = frame[..., 0]
        if frame.ndim not in (2, 3) or (frame.ndim == 3 and frame.shape[2] != 3):
            raise ShapeError(f"frame must be an HxW or HxWx3 array, got shape {frame.shape}")
        if frame.shape[0] < 1 or frame.shape[1] < 1:
            raise ShapeError(f"frame must have a non-empty spatial size, got shape {frame.shape}")
        if frame.dtype == np.uint8:
            scale = 1.0 / 255.0
        elif np.issubdtype(frame.dtype, np.floating):
            scale = 1.0
            frame = frame.astype(np.float32, copy=False)
        else:
            raise DTypeError(f"frame must be a uint8 or floating point array, got dtype {frame.dtype}")
        frame = np.ascontiguousarray(frame)
        code = cv2.COLOR_RGB2GRAY if self.color_order == "rgb" else cv2.COLOR_BGR2GRAY
        gray_np = cv2.cvtColor(frame, code) if frame.ndim == 3 else frame
        if frame.dtype == np.uint8:
            gray_u8: Optional[np.ndarray] = gray_np
        else:
            gray_u8 = None

        def to_tensor(array: np.ndarray) -> torch.Tensor:
            t = torch.from_numpy(np.ascontiguousarray(array)).to(device).to(dtype)
            return t.mul_(scale) if scale != 1.0 else t

        if self.in_channels == 1:
            t = to_tensor(gray_np)[None, None]
            gray = None
        else:
            rgb = frame if self.color_order == "rgb" else frame[..., ::-1]
            if rgb.ndim == 2:
                rgb = np.repeat(rgb[..., None], 3, axis=2)
            t = to_tensor(rgb).permute(2, 0, 1)[None]
            gray = to_tensor(gray_np)[None, None]
        return _Frame(image=t, gray_u8=gray_u8, gray=gray)

    def _level(self, frame: _Frame) -> tuple[torch.Tensor, int]:
        if frame.level is None:
            frame.level, frame.level_k = antialias_downsample(frame.image, self.coarse_scale)
        return frame.level, frame.level_k

    # -------------------------------------------------------------------------------------- primitives
    def _describe(self, patches: torch.Tensor) -> torch.Tensor:
        self._described += int(patches.shape[0])
        return cast(torch.Tensor, self._forward(patches))

    def _refine(self, sim: torch.Tensor) -> torch.Tensor:
        if self.subpixel == "quadratic":
            return quadratic_refine(sim)
        return cast(torch.Tensor, soft_argmax_refine(sim, self.refine_window, self.temperature))

    def _coarse_patches(self, frame: _Frame, centres: torch.Tensor) -> torch.Tensor:
        level, k = self._level(frame)
        return extract_patches(
            level, _to_level(centres, k)[None], self.patch_size, scale=self.coarse_scale / k, antialias=False
        )[0]

    def _fine_patches(self, frame: _Frame, centres: torch.Tensor) -> torch.Tensor:
        return extract_patches(frame.image, centres[None], self.patch_size)[0]

    def _accept(self, conf: torch.Tensor, back: torch.Tensor, positions: torch.Tensor) -> torch.Tensor:
        h, w = cast(tuple[int, int], self._size)
        inside = _inside(positions, h, w, float(self.border))
        return (conf >= self.min_confidence) & (back <= self.mutual_threshold) & inside

    def _coarse(
        self, frame: _Frame, previous: _Frame, rows: torch.Tensor, centres: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Coarse level for the slots ``rows``: target patches in ``frame`` around ``centres``.

        The source descriptor is the one kept from the previous frame's coarse map where there is one, and is
        otherwise computed from a coarse patch of ``previous`` centred on the track.

        Returns:
            the target coarse maps and the coarse estimates (image pixels).
        """
        p, s = self.patch_size, self.coarse_scale
        m = int(rows.shape[0])
        target = self._coarse_patches(frame, centres)
        have = self._coarse_ok[rows]
        missing = rows[~have]
        if missing.numel() > 0:
            source = self._coarse_patches(previous, self._pos[missing])
            dense = self._describe(torch.cat([target, source]))
            dense_t, dense_s = dense[:m], dense[m:]
        else:
            dense_t = self._describe(target)
            dense_s = dense_t[:0]
        desc0 = dense_t.new_empty((m, dense_t.shape[1]))
        if bool(have.any()):
            desc0[have] = cast(torch.Tensor, self._coarse_desc)[rows[have]]
        if missing.numel() > 0:
            centre = dense_s.new_full((int(missing.numel()), 2), float(p // 2))
            desc0[~have] = sample_descriptors(dense_s, centre)
        sim = similarity_map(dense_t, desc0)
        estimate = patch_to_image(self._refine(sim), centres, p, s)
        return dense_t, estimate

    def _fine(
        self, frame: _Frame, rows: Optional[torch.Tensor], centres: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Fine level for the slots ``rows`` (``None``: all), target patches around the integer ``centres``.

        The source maps are the fine maps of the previous frame; the track's position in them is generally
        not their centre (:func:`~kornia_selc.image_to_patch`).

        Returns:
            target maps, positions (image pixels), peak similarity, back-match error (pixels) and the peak's
            distance from the patch centre (Chebyshev, pixels).
        """
        p = self.patch_size
        dense0 = cast(torch.Tensor, self._fine_dense)
        pos0, centres0 = self._pos, self._fine_centres
        if rows is not None:
            dense0, pos0, centres0 = dense0[rows], pos0[rows], centres0[rows]
        dense1 = self._describe(self._fine_patches(frame, centres))
        points0 = image_to_patch(pos0, centres0, p)
        res = match_dense(
            dense0,
            dense1,
            points0,
            self.temperature,
            self.refine_window,
            self.nms_radius,
            True,
            self.subpixel,
        )
        positions = patch_to_image(res["points1"], centres, p)
        back = (res["points0_back"] - points0).norm(dim=-1)
        edge = (res["points1"] - float(p // 2)).abs().amax(dim=-1)
        return dense1, positions, res["confidence"], back, edge

    # ------------------------------------------------------------------------------------------ update
    def __call__(
        self, frame: FrameLike, predicted: Optional[Union[torch.Tensor, np.ndarray]] = None
    ) -> TrackerOutput:
        return self.update(frame, predicted)

    def update(
        self, frame: FrameLike, predicted: Optional[Union[torch.Tensor, np.ndarray]] = None
    ) -> TrackerOutput:
        """Track the live points into ``frame``, drop the lost ones and refill with new corners.

        Args:
            frame: a ``(C,H,W)`` or ``(1,C,H,W)`` float tensor in [0, 1] (C = 1 or 3, RGB), or a numpy ``HxW``
                / ``HxWx3`` image, uint8 or float in [0, 1] (channel order ``color_order``). Every frame of a
                sequence has the same size.
            predicted: optional search centres in this frame for the live tracks, :math:`(K,2)` in the order
                of :attr:`ids` (e.g. from an IMU); rows with NaN fall back to the motion model.

        Returns:
            :class:`TrackerOutput` of this frame.
        """
        with torch.inference_mode():
            return self._update(frame, predicted)

    def _check_predicted(
        self, predicted: object, k: int, device: torch.device, dtype: torch.dtype
    ) -> torch.Tensor:
        if isinstance(predicted, np.ndarray):
            if not np.issubdtype(predicted.dtype, np.floating):
                raise DTypeError(f"predicted must be a floating point array, got dtype {predicted.dtype}")
            predicted = torch.from_numpy(np.ascontiguousarray(predicted)).to(device)
        predicted = check_tensor(predicted, "predicted")
        check_floating(predicted, "predicted")
        if predicted.shape != (k, 2):
            raise ShapeError(
                f"predicted must have shape ({k},2), one row per live track in the order of tracker.ids, "
                f"got {tuple(predicted.shape)}"
            )
        if predicted.device != device:
            raise DeviceError(f"predicted is on {predicted.device} but the tracks are on {device}")
        return predicted.to(dtype)

    def _start(self, image: torch.Tensor) -> None:
        h, w = int(image.shape[-2]), int(image.shape[-1])
        self._size = (h, w)
        if self._window is None:
            self._window = default_window_size(h, w, self.patch_size)
        if self._min_distance is None:
            self._min_distance = default_min_distance(h, w)
        dev, dt = image.device, image.dtype
        self._ids = self._ids.to(dev)
        self._pos = self._pos.to(dev, dt)
        self._vel = self._vel.to(dev, dt)
        self._age = self._age.to(dev)
        self._fine_centres = self._fine_centres.to(dev, dt)
        self._coarse_ok = self._coarse_ok.to(dev)

    def _update(
        self, frame_in: FrameLike, predicted: Optional[Union[torch.Tensor, np.ndarray]]
    ) -> TrackerOutput:
        frame = self._prepare(frame_in)
        image = frame.image
        h, w = int(image.shape[-2]), int(image.shape[-1])
        if self._size is None:
            self._start(image)
        elif self._size != (h, w):
            raise ShapeError(
                f"frame has size {(h, w)} but the sequence started at {self._size}; "
                "call reset() for a new sequence"
            )
        dev, dt = image.device, image.dtype
        live = self._live
        live_rows = live.nonzero().squeeze(1)
        k = int(live_rows.numel())
        pred = None if predicted is None else self._check_predicted(predicted, k, dev, dt)
        self._described = 0
        self._frame_index += 1
        slots = int(self._ids.shape[0])
        tracked = torch.zeros(slots, dtype=torch.bool, device=dev)
        conf = image.new_ones((slots,))
        lost: Optional[dict[str, torch.Tensor]] = None
        n_coarse = 0
        if k > 0 and self._frame is not None:
            tracked, conf, lost, n_coarse = self._track(frame, self._frame, live, live_rows, pred)
        n_tracked = int(tracked.sum())
        new = self._birth(frame) if (self.redetect or self._frame is None) else None
        slots = int(self._ids.shape[0])
        if conf.shape[0] < slots:  # the birth added slots
            conf = torch.cat([conf, conf.new_ones(slots - conf.shape[0])])
        if new is None:
            new = torch.zeros(slots, dtype=torch.bool, device=dev)
        self._frame = frame
        keep = self._compact_if_sparse()
        if keep is not None:
            new, conf = new[keep], conf[keep]
        self.stats = {
            "tracked": n_tracked,
            "new": int(new.sum()),
            "lost": 0 if lost is None else int(lost["ids"].numel()),
            "coarse": n_coarse,
            "described": self._described,
        }
        return self._output(new, conf, lost)

    def _track(
        self,
        frame: _Frame,
        previous: _Frame,
        live: torch.Tensor,
        live_rows: torch.Tensor,
        pred: Optional[torch.Tensor],
    ) -> tuple[torch.Tensor, torch.Tensor, Optional[dict[str, torch.Tensor]], int]:
        """Follow every slot into ``frame`` and update the state; returns (tracked, confidence, lost, coarse).

        All slots are matched, free ones too (their results are ignored), so that the dense maps of this frame
        are aligned with the slots and become the next frame's source maps without a copy.
        """
        p = self.patch_size
        slots = int(self._ids.shape[0])
        rows = torch.arange(slots, device=self._pos.device)
        use_pyramid = self.pyramid and self.coarse_scale > 1.0
        centre = self._pos + self._vel if self.motion_model == "constant_velocity" else self._pos.clone()
        if pred is not None:
            centre[live_rows] = torch.where(torch.isfinite(pred), pred, centre[live_rows])
        estimate = centre
        coarse_rows = rows[:0]
        coarse_dense: Optional[torch.Tensor] = None
        if use_pyramid and self.coarse == "always":
            coarse_dense, estimate = self._coarse(frame, previous, rows, centre)
            coarse_rows = rows
        fine_centres = estimate.round()
        dense1, pos1, conf, back, edge = self._fine(frame, None, fine_centres)
        ok = self._accept(conf, back, pos1) & live
        if use_pyramid and self.coarse == "auto":
            retry = live & (~ok | (edge > p // 2 - self.edge_margin))
            if bool(retry.any()):
                r = rows[retry]
                coarse_dense, est_r = self._coarse(frame, previous, r, centre[r])
                coarse_rows = r
                fc_r = est_r.round()
                d_r, p_r, c_r, b_r, _ = self._fine(frame, r, fc_r)
                ok_r = self._accept(c_r, b_r, p_r)
                take = ok_r | ~ok[r]
                t = r[take]
                dense1[t] = d_r[take]
                pos1[t], conf[t], back[t], fine_centres[t] = p_r[take], c_r[take], b_r[take], fc_r[take]
                ok[t] = ok_r[take]
        if self.anchor != "off":
            sim_a = similarity_map(dense1, cast(torch.Tensor, self._anchor))
            _, peak_a, _ = find_peaks(sim_a, self.nms_radius)
            pos_a = patch_to_image(self._refine(sim_a), fine_centres, p)
            trusted = peak_a >= self.anchor_min_similarity
            far = (pos_a - pos1).norm(dim=-1) > self.anchor_threshold
            ok = ok & ~(trusted & far)
            if self.anchor == "correct":
                pos1 = torch.where((trusted & ~far)[:, None], pos_a, pos1)
                h, w = cast(tuple[int, int], self._size)
                ok = ok & _inside(pos1, h, w, float(self.border))
        if self.geometric_check is not None:
            ok = ok & self._geometric_inliers(self._pos, pos1, ok)
        gone = live & ~ok
        lost = {
            "ids": self._ids[gone],
            "positions": self._pos[gone],
            "confidence": conf[gone],
            "age": self._age[gone],
        }
        coarse_desc = dense1.new_zeros((slots, dense1.shape[1]))
        coarse_ok = torch.zeros(slots, dtype=torch.bool, device=dense1.device)
        if coarse_dense is not None and coarse_rows.numel() > 0:
            pts_c = image_to_patch(pos1[coarse_rows], centre[coarse_rows], p, self.coarse_scale)
            coarse_desc[coarse_rows] = sample_descriptors(coarse_dense, pts_c)
            coarse_ok[coarse_rows] = True
        okc = ok[:, None]
        self._vel = torch.where(okc, pos1 - self._pos, torch.zeros_like(self._vel))
        self._pos = torch.where(okc, pos1, self._pos)
        self._age = torch.where(ok, self._age + 1, self._age)
        self._ids = torch.where(ok, self._ids, torch.full_like(self._ids, -1))
        self._fine_dense = dense1
        self._fine_centres = fine_centres
        self._coarse_desc = coarse_desc
        self._coarse_ok = coarse_ok & ok
        return ok, conf, lost, int(coarse_rows.numel())

    def _geometric_inliers(
        self, points0: torch.Tensor, points1: torch.Tensor, ok: torch.Tensor
    ) -> torch.Tensor:
        """RANSAC inliers of one epipolar geometry (or homography) among the rows ``ok`` (the others pass).

        The check needs twice the model's minimal sample (16 rows for a fundamental matrix, 8 for a
        homography; with fewer it is skipped). A model supported by fewer than that, or by fewer than 30 % of
        the rows, means that no motion explains the matches (the scene changed, or they are mostly wrong):
        then every checked row fails.
        """
        rows = ok.nonzero().squeeze(1)
        keep = torch.ones_like(ok)
        support = 16 if self.geometric_check == "fundamental" else 8
        if int(rows.numel()) < support:
            return keep
        a = points0[rows].double().cpu().numpy()
        b = points1[rows].double().cpu().numpy()
        if self.geometric_check == "fundamental":
            model, mask = cv2.findFundamentalMat(a, b, cv2.FM_RANSAC, self.geometric_threshold, 0.999)
        else:
            model, mask = cv2.findHomography(
                a, b, cv2.RANSAC, self.geometric_threshold, maxIters=2000, confidence=0.999
            )
        if model is None or mask is None or mask.shape[0] != a.shape[0]:
            return keep
        inlier = torch.from_numpy(mask.reshape(-1).astype(bool)).to(ok.device)
        if int(inlier.sum()) < max(support, 0.3 * int(rows.numel())):
            inlier = torch.zeros_like(inlier)
        keep[rows] = inlier
        return keep

    def _birth(self, frame: _Frame) -> Optional[torch.Tensor]:
        """Detect FAST corners away from the live tracks, start tracks on them in free (or new) slots.

        Returns:
            the boolean mask of the slots that received a new track, or ``None`` when none did.
        """
        image = frame.image
        dev, dt = image.device, image.dtype
        missing = self.max_points - self.num_tracks
        if missing <= 0:
            return None
        h, w = int(image.shape[-2]), int(image.shape[-1])
        b = self.border
        if h - 2 * b < 7 or w - 2 * b < 7:
            return None
        from .supervision import detect_fast

        gray = frame.u8()[b : h - b, b : w - b]
        live = self._live
        existing = (self._pos[live].float().cpu().numpy() - b) if bool(live.any()) else None
        min_distance = float(self._min_distance or 0.0)
        points, _ = detect_fast(gray, missing, min_distance, self.fast_threshold, nms=True, existing=existing)
        q = int(points.shape[0])
        if q == 0:
            return None
        points = points.to(dev, dt) + b
        p = self.patch_size
        always = self.pyramid and self.coarse == "always" and self.coarse_scale > 1.0
        patches = [self._fine_patches(frame, points)]
        if always:
            patches.append(self._coarse_patches(frame, points))
        dense = self._describe(torch.cat(patches) if len(patches) > 1 else patches[0])
        fine = dense[:q]
        centre = fine.new_full((q, 2), float(p // 2))
        anchor = sample_descriptors(fine, centre)
        coarse_desc = sample_descriptors(dense[q:], centre) if always else torch.zeros_like(anchor)
        ids = torch.arange(self._next_id, self._next_id + q, device=dev, dtype=torch.long)
        self._next_id += q
        free = (~live).nonzero().squeeze(1)
        n_fill = min(q, int(free.numel()))
        extra = q - n_fill
        if self._fine_dense is None or self._anchor is None or self._coarse_desc is None:
            self._fine_dense, self._anchor, self._coarse_desc = fine[:0], anchor[:0], coarse_desc[:0]
        if extra > 0:
            # More corners than free slots: add slots, with a quarter to spare (up to max_points), so that
            # the state is not copied again at the next few births.
            slots = int(self._ids.shape[0])
            needed = slots + extra
            grow = max(needed, min(self.max_points, -(-5 * needed // 4))) - slots
            spare = grow - extra
            self._ids = torch.cat([self._ids, self._ids.new_full((grow,), -1)])
            self._pos = torch.cat([self._pos, self._pos.new_zeros((grow, 2))])
            self._vel = torch.cat([self._vel, self._vel.new_zeros((grow, 2))])
            self._age = torch.cat([self._age, self._age.new_zeros((grow,))])
            self._fine_centres = torch.cat([self._fine_centres, self._fine_centres.new_zeros((grow, 2))])
            self._coarse_ok = torch.cat([self._coarse_ok, self._coarse_ok.new_zeros((grow,))])
            self._fine_dense = torch.cat(
                [self._fine_dense, fine[n_fill:], fine.new_zeros((spare, *fine.shape[1:]))]
            )
            self._anchor = torch.cat(
                [self._anchor, anchor[n_fill:], anchor.new_zeros((spare, anchor.shape[1]))]
            )
            self._coarse_desc = torch.cat(
                [
                    self._coarse_desc,
                    coarse_desc[n_fill:],
                    coarse_desc.new_zeros((spare, coarse_desc.shape[1])),
                ]
            )
            start = slots
        else:
            start = int(self._ids.shape[0])
        target = torch.cat([free[:n_fill], torch.arange(start, start + extra, device=dev)])
        if n_fill > 0:
            self._fine_dense[target[:n_fill]] = fine[:n_fill]
            self._anchor[target[:n_fill]] = anchor[:n_fill]
            self._coarse_desc[target[:n_fill]] = coarse_desc[:n_fill]
        self._ids[target] = ids
        self._pos[target] = points
        self._vel[target] = 0.0
        self._age[target] = 0
        self._fine_centres[target] = points
        self._coarse_ok[target] = always
        mask = torch.zeros(int(self._ids.shape[0]), dtype=torch.bool, device=dev)
        mask[target] = True
        return mask

    def _compact_if_sparse(self) -> Optional[torch.Tensor]:
        """Drop the free slots (one copy of the state) when more than a quarter of them (and 64) are free.

        Free slots cost a wasted descriptor patch per frame; a compaction costs a copy of the dense maps,
        about as much as a hundred patches, so a few free slots are kept.

        Returns:
            the kept slot indices, or ``None`` when nothing changed.
        """
        live = self._live
        free = int((~live).sum())
        if free <= max(64, int(live.shape[0]) // 4):
            return None
        keep = live.nonzero().squeeze(1)
        self._ids, self._pos, self._vel, self._age = (
            self._ids[keep],
            self._pos[keep],
            self._vel[keep],
            self._age[keep],
        )
        self._fine_centres, self._coarse_ok = self._fine_centres[keep], self._coarse_ok[keep]
        if self._fine_dense is not None and self._anchor is not None and self._coarse_desc is not None:
            self._fine_dense = self._fine_dense[keep]
            self._anchor = self._anchor[keep]
            self._coarse_desc = self._coarse_desc[keep]
        return keep

    def _output(
        self, new: torch.Tensor, conf: torch.Tensor, lost: Optional[dict[str, torch.Tensor]]
    ) -> TrackerOutput:
        """Live slots in slot order (``NEW`` where ``new``, else ``TRACKED``), then the tracks lost now."""
        live = self._live
        status = torch.where(
            new,
            torch.full_like(self._age, int(TrackStatus.NEW)),
            torch.full_like(self._age, int(TrackStatus.TRACKED)),
        ).to(torch.uint8)[live]
        ids, pos, age, confidence = self._ids[live], self._pos[live], self._age[live], conf[live]
        if lost is not None and lost["ids"].numel() > 0:
            n_lost = int(lost["ids"].numel())
            lost_status = torch.full(
                (n_lost,), int(TrackStatus.LOST), dtype=torch.uint8, device=status.device
            )
            status = torch.cat([status, lost_status])
            ids = torch.cat([ids, lost["ids"]])
            pos = torch.cat([pos, lost["positions"]])
            confidence = torch.cat([confidence, lost["confidence"].to(confidence.dtype)])
            age = torch.cat([age, lost["age"]])
        return TrackerOutput(
            ids=ids.clone(),
            positions=pos.clone(),
            status=status,
            confidence=confidence.clone(),
            age=age.clone(),
            frame_index=self._frame_index,
        )

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(max_points={self.max_points}, patch_size={self.patch_size}, "
            f"window_size={self._window}, pyramid={self.pyramid}, coarse={self.coarse!r}, "
            f"anchor={self.anchor!r})"
        )
