"""Random homographies, smooth camera-like trajectories, and warping of images and points.

Convention (the package's and OpenCV's): a homography ``H`` maps pixel coordinates of image 0 to image 1,
``x1 ~ H @ [x0, y0, 1]``, with pixel centres at integer coordinates. :func:`warp_image` renders image 1 from
image 0 with :func:`cv2.warpPerspective`, which uses the same convention, so ``warp_image(image0, H)`` and
``warp_points(points0, H)`` agree.

Random homographies are composed around the image centre from a translation, a rotation, an isotropic
scale, an aspect change, a shear and a perspective part, each bounded by a :class:`HomographyStrength`, and
rejected until enough of the image stays in view (:func:`homography_overlap`). A :class:`Trajectory` moves
the same parameters smoothly over time (bounded random sinusoid mixes), so that a sequence is a chain of
small frame-to-frame homographies whose velocity is continuous.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Union

import cv2
import numpy as np
import torch

from .._checks import check_floating, check_same_device, check_tensor
from ..errors import DTypeError, ShapeError, ValueRangeError
from .common import SmoothCurve, check_size

__all__ = [
    "HOMOGRAPHY_PRESETS",
    "TRAJECTORY_PRESETS",
    "HomographyStrength",
    "Trajectory",
    "TrajectoryStrength",
    "chain_homographies",
    "compose_homography",
    "homography_overlap",
    "random_homography",
    "random_trajectory",
    "relative_homographies",
    "warp_image",
    "warp_points",
]

Size = tuple[int, int]


def _check_homography(homography: object, name: str = "homography") -> np.ndarray:
    if isinstance(homography, torch.Tensor):
        homography = check_tensor(homography, name).detach().cpu().numpy()
    try:
        array = np.asarray(homography, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DTypeError(f"{name} must be a (3,3) array of numbers, got {type(homography).__name__}") from exc
    if array.shape != (3, 3):
        raise ShapeError(f"{name} must have shape (3,3), got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueRangeError(f"{name} must be finite, got {array.tolist()}")
    return array


def _normalizer(image_size: Size) -> np.ndarray:
    """Pixels -> centred units where the longer half-side is 1."""
    h, w = image_size
    f = max(h, w) / 2.0
    return np.array([[1 / f, 0, -(w - 1) / (2 * f)], [0, 1 / f, -(h - 1) / (2 * f)], [0, 0, 1]], np.float64)


def compose_homography(
    image_size: Size,
    rotation: Union[float, np.ndarray] = 0.0,
    scale: Union[float, np.ndarray] = 1.0,
    translation: Union[tuple[float, float], np.ndarray] = (0.0, 0.0),
    aspect: Union[float, np.ndarray] = 1.0,
    shear: Union[float, np.ndarray] = 0.0,
    perspective: Union[tuple[float, float], np.ndarray] = (0.0, 0.0),
) -> np.ndarray:
    """A homography in pixels, composed around the image centre.

    ``H = T(translation) R(rotation) S(scale) A(aspect) Sh(shear) P(perspective)`` in centred units where the
    longer half-side of the image is 1, then conjugated to pixels. Every argument may also be an array of
    ``T`` values (``(T,)``, or ``(T,2)`` for the pairs) to get ``(T,3,3)`` at once.

    Args:
        image_size: ``(height, width)``.
        rotation: degrees; positive turns +x towards +y, clockwise on screen (image y points down).
        scale: isotropic zoom (> 1 magnifies).
        translation: ``(tx, ty)`` in pixels.
        aspect: x/y stretch ratio (x scaled by ``sqrt(aspect)``, y by ``1/sqrt(aspect)``).
        shear: x shift per unit of y (centred units).
        perspective: ``(px, py)``; the projective row is ``[px, py, 1]`` in centred units, so a corner's depth
            changes by about ``|px| + |py|``.

    Returns:
        ``(3,3)`` (or ``(T,3,3)``) float64, mapping image-0 pixels to image-1 pixels.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.homographies import compose_homography
        >>> H = compose_homography((100, 200), rotation=90.0)
        >>> np.round(H @ [149.5, 49.5, 1.0], 6)  # 50 px right of the centre goes 50 px down
        array([99.5, 99.5,  1. ])
    """
    size = check_size(image_size)
    rot = np.radians(np.asarray(rotation, np.float64))
    s = np.asarray(scale, np.float64)
    a = np.sqrt(np.asarray(aspect, np.float64))
    sh = np.asarray(shear, np.float64)
    t = np.asarray(translation, np.float64)
    p = np.asarray(perspective, np.float64)
    batch = np.broadcast_shapes(rot.shape, s.shape, a.shape, sh.shape, t.shape[:-1], p.shape[:-1])
    n = _normalizer(size)
    f = 1.0 / n[0, 0]

    def eye() -> np.ndarray:
        return np.broadcast_to(np.eye(3), batch + (3, 3)).copy()

    m_t, m_r, m_s, m_a, m_sh, m_p = eye(), eye(), eye(), eye(), eye(), eye()
    m_t[..., 0, 2], m_t[..., 1, 2] = t[..., 0] / f, t[..., 1] / f
    c, si = np.cos(rot), np.sin(rot)
    m_r[..., 0, 0], m_r[..., 0, 1], m_r[..., 1, 0], m_r[..., 1, 1] = c, -si, si, c
    m_s[..., 0, 0], m_s[..., 1, 1] = s, s
    m_a[..., 0, 0], m_a[..., 1, 1] = a, 1.0 / a
    m_sh[..., 0, 1] = sh
    m_p[..., 2, 0], m_p[..., 2, 1] = p[..., 0], p[..., 1]
    h_n = m_t @ m_r @ m_s @ m_a @ m_sh @ m_p
    out = np.linalg.inv(n) @ h_n @ n
    return out / out[..., 2:3, 2:3]


@dataclass(frozen=True)
class HomographyStrength:
    """Bounds of a random homography (:func:`random_homography`); each part is drawn uniformly in its range.

    Attributes:
        rotation: largest rotation, degrees.
        scale: ``(low, high)`` zoom, drawn log-uniformly.
        translation: largest shift, as a fraction of the width (x) and the height (y).
        perspective: largest ``|px|``, ``|py|`` (see :func:`compose_homography`).
        aspect: largest relative x/y stretch (0.1: aspect ratio in [1/1.1, 1.1]).
        shear: largest shear.
    """

    rotation: float = 15.0
    scale: tuple[float, float] = (0.8, 1.25)
    translation: float = 0.1
    perspective: float = 0.15
    aspect: float = 0.05
    shear: float = 0.05

    def scaled(self, factor: float) -> HomographyStrength:
        """The same bounds, ``factor`` times as strong (``0``: identity)."""
        lo, hi = self.scale
        return replace(
            self,
            rotation=self.rotation * factor,
            scale=(lo**factor, hi**factor),
            translation=self.translation * factor,
            perspective=self.perspective * factor,
            aspect=self.aspect * factor,
            shear=self.shear * factor,
        )


#: Ready-made homography strengths by name.
HOMOGRAPHY_PRESETS: dict[str, HomographyStrength] = {
    "mild": HomographyStrength(5.0, (0.9, 1.1), 0.05, 0.05, 0.02, 0.02),
    "moderate": HomographyStrength(15.0, (0.8, 1.25), 0.1, 0.15, 0.05, 0.05),
    "strong": HomographyStrength(30.0, (0.6, 1.6), 0.15, 0.35, 0.1, 0.1),
}


def _strength(strength: Union[str, HomographyStrength]) -> HomographyStrength:
    if isinstance(strength, HomographyStrength):
        return strength
    if isinstance(strength, str) and strength in HOMOGRAPHY_PRESETS:
        return HOMOGRAPHY_PRESETS[strength]
    raise ValueRangeError(
        f"strength must be a HomographyStrength or one of {tuple(HOMOGRAPHY_PRESETS)}, got {strength!r}"
    )


def _polygon_share(quad: np.ndarray, size: Size) -> float:
    """Share of the image rectangle ``size`` covered by the convex quadrilateral ``quad`` (4,2)."""
    h, w = size
    rect = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]], np.float32)
    if not cv2.isContourConvex(quad.astype(np.float32).reshape(-1, 1, 2)):
        return 0.0
    area, _ = cv2.intersectConvexConvex(rect, quad.astype(np.float32))
    return float(area) / float(h * w)


def _project_rect(homography: np.ndarray, size: Size) -> np.ndarray:
    """The image rectangle's corners mapped by ``homography`` (``None``-like NaNs behind the camera)."""
    h, w = size
    corners = np.array([[-0.5, -0.5, 1], [w - 0.5, -0.5, 1], [w - 0.5, h - 0.5, 1], [-0.5, h - 0.5, 1]])
    mapped = corners @ homography.T
    if (mapped[:, 2] <= 1e-9).any():
        return np.full((4, 2), np.nan)
    return mapped[:, :2] / mapped[:, 2:]


def homography_overlap(homography: np.ndarray, image_size: Size, image_size1: Union[Size, None] = None) -> float:
    """How much two images related by ``homography`` see of each other.

    Returns the smaller of: the share of image 0 that lands inside image 1, and the share of image 1 covered
    by image 0 (1 for the identity; 0 when the quadrilateral is not convex or crosses the horizon).

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.homographies import homography_overlap
        >>> shift = np.array([[1.0, 0, 50], [0, 1, 0], [0, 0, 1]])
        >>> round(homography_overlap(shift, (100, 200)), 3)
        0.75
    """
    homography = _check_homography(homography)
    size0 = check_size(image_size)
    size1 = size0 if image_size1 is None else check_size(image_size1, "image_size1")
    quad1 = _project_rect(homography, size0)
    quad0 = _project_rect(np.linalg.inv(homography), size1)
    if np.isnan(quad1).any() or np.isnan(quad0).any():
        return 0.0
    return min(_polygon_share(quad1, size1), _polygon_share(quad0, size0))


def _sample_homography(rng: np.random.Generator, size: Size, s: HomographyStrength) -> np.ndarray:
    h, w = size
    lo, hi = s.scale
    return compose_homography(
        size,
        rotation=rng.uniform(-s.rotation, s.rotation),
        scale=math.exp(rng.uniform(math.log(lo), math.log(hi))),
        translation=(rng.uniform(-1, 1) * s.translation * w, rng.uniform(-1, 1) * s.translation * h),
        aspect=math.exp(rng.uniform(-1, 1) * math.log1p(s.aspect)),
        shear=rng.uniform(-s.shear, s.shear),
        perspective=(rng.uniform(-s.perspective, s.perspective), rng.uniform(-s.perspective, s.perspective)),
    )


def random_homography(
    rng: np.random.Generator,
    image_size: Size,
    strength: Union[str, HomographyStrength] = "moderate",
    min_overlap: float = 0.5,
    max_tries: int = 100,
) -> np.ndarray:
    """A random homography around the image centre that keeps the image mostly in view.

    Draws from ``strength`` until :func:`homography_overlap` is at least ``min_overlap``; after half of
    ``max_tries`` failed draws the bounds shrink gradually, and the identity is the last resort, so the
    result always satisfies the overlap.

    Args:
        rng: random generator.
        image_size: ``(height, width)`` of both images.
        strength: a :class:`HomographyStrength` or a name in :data:`HOMOGRAPHY_PRESETS`.
        min_overlap: in [0, 1].
        max_tries: draws before giving up on the full strength.

    Returns:
        ``(3,3)`` float64 mapping image-0 pixels to image-1 pixels, ``H[2,2] == 1``.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.homographies import homography_overlap, random_homography
        >>> H = random_homography(np.random.default_rng(0), (240, 320), "strong", min_overlap=0.5)
        >>> H.shape, homography_overlap(H, (240, 320)) >= 0.5
        ((3, 3), True)
    """
    if not isinstance(rng, np.random.Generator):
        raise DTypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    size = check_size(image_size)
    base = _strength(strength)
    if not 0.0 <= float(min_overlap) <= 1.0:
        raise ValueRangeError(f"min_overlap must be in [0, 1], got {min_overlap}")
    if not isinstance(max_tries, int) or max_tries < 1:
        raise ValueRangeError(f"max_tries must be an int >= 1, got {max_tries!r}")
    full = max_tries // 2
    for attempt in range(max_tries):
        factor = 1.0 if attempt < full else 0.85 ** (attempt - full + 1)
        H = _sample_homography(rng, size, base.scaled(factor))
        if homography_overlap(H, size) >= min_overlap:
            return H
    return np.eye(3)


@dataclass(frozen=True)
class TrajectoryStrength:
    """Amplitudes and time scale of a random camera-like trajectory (:class:`Trajectory`).

    Each parameter of :func:`compose_homography` follows its own bounded smooth curve (a random mix of three
    sinusoids, periods drawn log-uniformly in ``period``). The largest speed is about
    ``2 * pi * amplitude / period[0]`` per frame.

    Attributes:
        translation: amplitude of the shift, as a fraction of the width (x) and height (y).
        rotation: amplitude of the roll, degrees.
        scale: amplitude of the log zoom (0.1: zoom within ``exp(+-0.1)``).
        perspective: amplitude of ``px``, ``py``.
        shear: amplitude of the shear and of the log aspect.
        period: ``(low, high)`` periods in frames.
    """

    translation: float = 0.1
    rotation: float = 5.0
    scale: float = 0.1
    perspective: float = 0.05
    shear: float = 0.02
    period: tuple[float, float] = (40.0, 160.0)


#: Ready-made trajectory strengths by name (largest speeds at 320 px width: about 2, 5 and 12 px/frame).
TRAJECTORY_PRESETS: dict[str, TrajectoryStrength] = {
    "slow": TrajectoryStrength(0.05, 2.0, 0.05, 0.02, 0.01, (60.0, 240.0)),
    "moderate": TrajectoryStrength(0.1, 5.0, 0.1, 0.05, 0.02, (40.0, 160.0)),
    "fast": TrajectoryStrength(0.15, 10.0, 0.15, 0.08, 0.03, (25.0, 100.0)),
}


class Trajectory:
    """A smooth random camera motion over a plane, defined at every real time ``t``.

    ``motion(t)`` is the homography from frame-``t`` pixels to the pixels of the reference view; its seven
    parameters (translation x/y, rotation, log scale, log aspect, shear, perspective x/y) each follow a
    bounded, infinitely differentiable curve, so position and velocity are continuous and the view never
    wanders off. :meth:`homographies` gives the ground truth from frame 0 to frame ``t``.

    Args:
        rng: random generator (the trajectory is fixed by it).
        image_size: ``(height, width)`` of the frames.
        strength: a :class:`TrajectoryStrength` or a name in :data:`TRAJECTORY_PRESETS`.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.homographies import Trajectory
        >>> traj = Trajectory(np.random.default_rng(0), (240, 320), "moderate")
        >>> H = traj.homographies(50)
        >>> H.shape, bool(np.allclose(H[0], np.eye(3)))
        ((50, 3, 3), True)
    """

    def __init__(
        self,
        rng: np.random.Generator,
        image_size: Size,
        strength: Union[str, TrajectoryStrength] = "moderate",
    ) -> None:
        if not isinstance(rng, np.random.Generator):
            raise DTypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        if isinstance(strength, str):
            if strength not in TRAJECTORY_PRESETS:
                raise ValueRangeError(f"strength must be one of {tuple(TRAJECTORY_PRESETS)}, got {strength!r}")
            strength = TRAJECTORY_PRESETS[strength]
        if not isinstance(strength, TrajectoryStrength):
            raise DTypeError(f"strength must be a TrajectoryStrength or a preset name, got {type(strength)}")
        self.image_size = check_size(image_size)
        self.strength = strength
        self._curve = SmoothCurve(rng, 8, strength.period)

    def params(self, times: Union[float, np.ndarray]) -> np.ndarray:
        """Motion parameters at ``times``: ``(T, 8)`` as tx, ty (px), rotation (deg), log scale, log aspect,
        shear, px, py."""
        h, w = self.image_size
        s = self.strength
        amp = np.array(
            [
                s.translation * w,
                s.translation * h,
                s.rotation,
                s.scale,
                s.shear,
                s.shear,
                s.perspective,
                s.perspective,
            ]
        )
        return self._curve(times) * amp

    def motion(self, times: Union[float, np.ndarray]) -> np.ndarray:
        """``(T,3,3)`` homographies from frame-``t`` pixels to reference-view pixels."""
        p = self.params(times)
        return compose_homography(
            self.image_size,
            rotation=p[:, 2],
            scale=np.exp(p[:, 3]),
            translation=p[:, 0:2],
            aspect=np.exp(p[:, 4]),
            shear=p[:, 5],
            perspective=p[:, 6:8],
        )

    def homographies(self, num_frames: int, start: float = 0.0) -> np.ndarray:
        """``(T,3,3)`` ground truth from frame ``start`` to frames ``start .. start + T - 1``."""
        if not isinstance(num_frames, int) or num_frames < 1:
            raise ValueRangeError(f"num_frames must be an int >= 1, got {num_frames!r}")
        m = self.motion(start + np.arange(num_frames, dtype=np.float64))
        out = np.linalg.inv(m) @ m[0]
        out = out / out[:, 2:3, 2:3]
        out[0] = np.eye(3)
        return out


def random_trajectory(
    rng: np.random.Generator,
    num_frames: int,
    image_size: Size,
    strength: Union[str, TrajectoryStrength] = "moderate",
) -> np.ndarray:
    """Ground-truth homographies ``(T,3,3)`` from frame 0 to frame ``t`` of a random :class:`Trajectory`.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.homographies import random_trajectory, relative_homographies
        >>> H = random_trajectory(np.random.default_rng(0), 100, (240, 320), "moderate")
        >>> steps = relative_homographies(H)  # frame t-1 -> frame t: small
        >>> bool(np.abs(steps[1:, :2, 2]).max() < 10.0)
        True
    """
    return Trajectory(rng, image_size, strength).homographies(num_frames)


def _homography_stack(value: object, name: str) -> np.ndarray:
    """``value`` as a finite ``(T,3,3)`` float64 array (``T >= 1``); anything else raises a typed error."""
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy() if value.device.type != "meta" else None
    try:
        h = np.asarray(value, np.float64)
    except (TypeError, ValueError):
        raise DTypeError(f"{name} must be a (T,3,3) array of numbers, got {type(value).__name__}") from None
    if h.ndim != 3 or h.shape[1:] != (3, 3) or h.shape[0] < 1:
        raise ShapeError(f"{name} must have shape (T,3,3), got {h.shape}")
    if not np.isfinite(h).all():
        raise ValueRangeError(f"{name} must be finite")
    return h


def relative_homographies(homographies: np.ndarray) -> np.ndarray:
    """Frame-to-frame homographies ``H_{t-1 -> t} = H_t H_{t-1}^-1`` (identity for ``t = 0``).

    Args:
        homographies: ``(T,3,3)`` from frame 0 to frame ``t``.

    Returns:
        ``(T,3,3)`` float64; :func:`chain_homographies` inverts this.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.homographies import chain_homographies, random_trajectory, relative_homographies
        >>> H = random_trajectory(np.random.default_rng(1), 20, (60, 80))
        >>> bool(np.allclose(chain_homographies(relative_homographies(H)), H))
        True
    """
    h = _homography_stack(homographies, "homographies")
    out = np.empty_like(h)
    out[0] = np.eye(3)
    try:
        out[1:] = h[1:] @ np.linalg.inv(h[:-1])
    except np.linalg.LinAlgError:
        raise ValueRangeError("homographies must be invertible") from None
    return out / out[:, 2:3, 2:3]


def chain_homographies(relative: np.ndarray) -> np.ndarray:
    """Chain frame-to-frame homographies into homographies from frame 0: ``H_t = R_t ... R_1 R_0``.

    Args:
        relative: ``(T,3,3)``, ``relative[t]`` maps frame ``t-1`` to frame ``t`` (``relative[0]`` maps frame 0
            to itself, usually the identity).

    Returns:
        ``(T,3,3)`` float64.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.homographies import chain_homographies
        >>> step = np.array([[1.0, 0, 2], [0, 1, 0], [0, 0, 1]])
        >>> chain_homographies(np.stack([np.eye(3), step, step]))[2, 0, 2]
        np.float64(4.0)
    """
    r = _homography_stack(relative, "relative")
    out = np.empty_like(r)
    acc = r[0].copy()
    out[0] = acc
    for t in range(1, r.shape[0]):
        acc = r[t] @ acc
        acc /= acc[2, 2]
        out[t] = acc
    return out


_INTERPOLATION = {"nearest": cv2.INTER_NEAREST, "linear": cv2.INTER_LINEAR, "cubic": cv2.INTER_CUBIC}
_BORDER = {
    "constant": cv2.BORDER_CONSTANT,
    "reflect": cv2.BORDER_REFLECT_101,
    "replicate": cv2.BORDER_REPLICATE,
}


def warp_image(
    image: np.ndarray,
    homography: np.ndarray,
    image_size: Union[Size, None] = None,
    interpolation: str = "linear",
    border: str = "constant",
    inverse: bool = False,
) -> np.ndarray:
    """Warp a numpy image by a homography with :func:`cv2.warpPerspective`.

    Args:
        image: ``(H,W)`` or ``(H,W,C)`` (C <= 4) numpy image.
        homography: ``(3,3)`` mapping input pixels to output pixels (``inverse=False``), or output pixels to
            input pixels (``inverse=True``).
        image_size: ``(height, width)`` of the output; the input's by default.
        interpolation: ``"nearest"``, ``"linear"`` or ``"cubic"``.
        border: ``"constant"`` (zeros), ``"reflect"`` or ``"replicate"``.
        inverse: see ``homography``.

    Returns:
        The warped image, with the input's dtype and channels.

    Example:
        >>> import numpy as np
        >>> from kornia_selc.data.homographies import warp_image
        >>> image = np.zeros((5, 5), np.float32); image[2, 1] = 1.0
        >>> shift = np.array([[1.0, 0, 2], [0, 1, 0], [0, 0, 1]])
        >>> np.argwhere(warp_image(image, shift) == 1.0).tolist()  # (row, col): x moved from 1 to 3
        [[2, 3]]
    """
    if not isinstance(image, np.ndarray) or image.ndim not in (2, 3):
        raise ShapeError(f"image must be an (H,W) or (H,W,C) numpy array, got {getattr(image, 'shape', image)}")
    H = _check_homography(homography)
    if interpolation not in _INTERPOLATION:
        raise ValueRangeError(f"interpolation must be one of {tuple(_INTERPOLATION)}, got {interpolation!r}")
    if border not in _BORDER:
        raise ValueRangeError(f"border must be one of {tuple(_BORDER)}, got {border!r}")
    h, w = image.shape[:2] if image_size is None else check_size(image_size)
    flags = _INTERPOLATION[interpolation] | (cv2.WARP_INVERSE_MAP if inverse else 0)
    out = cv2.warpPerspective(image, H, (w, h), flags=flags, borderMode=_BORDER[border])
    return out.reshape((h, w) + image.shape[2:])


def warp_points(points: torch.Tensor, homography: torch.Tensor) -> torch.Tensor:
    """Map points by homographies: ``x1 ~ H @ [x0, y0, 1]`` (pixel centres at integer coordinates).

    Batch dimensions broadcast: ``(N,2)`` points with ``(T,3,3)`` homographies give ``(T,N,2)``; ``(B,N,2)``
    with ``(B,3,3)`` give ``(B,N,2)``. The product is computed in the wider of the two dtypes (float64
    homographies keep full precision) and returned in the points' dtype. Points that map to infinity (depth
    ``w`` near 0) come back very large rather than NaN.

    Args:
        points: ``(..., N, 2)`` floating point (x, y).
        homography: ``(..., 3, 3)`` floating point, on the points' device.

    Returns:
        ``(..., N, 2)`` with the points' dtype and device.

    Example:
        >>> from kornia_selc.data import warp_points
        >>> H = torch.tensor([[2.0, 0.0, 1.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
        >>> warp_points(torch.tensor([[1.0, 2.0], [0.0, 0.0]]), H)
        tensor([[3., 4.],
                [1., 0.]])
    """
    points = check_tensor(points, "points")
    homography = check_tensor(homography, "homography")
    check_floating(points, "points")
    check_floating(homography, "homography")
    if points.dim() < 2 or points.shape[-1] != 2:
        raise ShapeError(f"points must have shape (..., N, 2), got {tuple(points.shape)}")
    if homography.dim() < 2 or homography.shape[-2:] != (3, 3):
        raise ShapeError(f"homography must have shape (..., 3, 3), got {tuple(homography.shape)}")
    check_same_device(("points", points), ("homography", homography))
    dtype = torch.promote_types(points.dtype, homography.dtype)
    p = points.to(dtype)
    m = homography.to(dtype)
    xy = p @ m[..., :2, :2].transpose(-1, -2) + m[..., None, :2, 2]
    w = p @ m[..., 2:3, :2].transpose(-1, -2) + m[..., None, 2:3, 2]
    eps = torch.finfo(dtype).eps
    w = torch.where(w.abs() < eps, torch.full_like(w, eps) * torch.where(w < 0, -1.0, 1.0), w)
    return (xy / w).to(points.dtype)
