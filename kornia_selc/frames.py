"""One image adapter: numpy or tensor frames to model input, and to 8-bit gray for FAST and OpenCV.

Every entry point that takes frames goes through this module, so all of them accept the same kinds of
frame, check them the same way and convert colour with one formula:

- **tensors** ``(B,C,H,W)`` (or one frame ``(C,H,W)``), float in [0, 1], ``C`` = 1 (gray) or 3 (RGB), as
  everywhere in kornia;
- **numpy arrays** ``HxW``, ``HxWx1``, ``HxWx3`` or ``HxWx4``, ``uint8`` (0..255) or float in [0, 1]. The
  channel order of colour arrays is an argument (``color_order``): the OpenCV-style entry
  (:func:`~kornia_selc.calc_optical_flow`) defaults to ``"bgr"`` as OpenCV does, the torch-style entries
  (:class:`~kornia_selc.SELCTracker`, the CLI) to ``"rgb"``. A fourth (alpha) channel is dropped.

Gray is ITU-R BT.601 luma, :math:`0.299 R + 0.587 G + 0.114 B` (:func:`kornia.color.rgb_to_grayscale`),
and 8-bit gray is that value times 255, rounded. Float frames must lie in [0, 1]: a float frame in 0..255
(OpenCV's float convention) raises a :class:`~kornia_selc.ValueRangeError` instead of silently giving no
tracks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Union

import kornia.color
import numpy as np
import torch

from ._checks import check_choice, check_image, checks_enabled
from .errors import DTypeError, ShapeError, ValueRangeError

__all__ = [
    "COLOR_ORDERS",
    "Frame",
    "FrameLike",
    "as_image",
    "check_unit_range",
    "gray_u8",
    "to_channels",
]

FrameLike = Union[torch.Tensor, np.ndarray]

#: Channel orders of colour numpy frames.
COLOR_ORDERS = ("rgb", "bgr")

#: Slack of the [0, 1] range test of float frames: the overshoot of bicubic resampling, sharpening or added
#: noise passes; a 0..255 image, or one standardised to zero mean and unit spread, does not.
_RANGE_TOLERANCE = 0.05


def check_unit_range(image: torch.Tensor, name: str) -> None:
    """Refuse float values outside [0, 1] (and NaN): the usual sign of a 0..255 float image.

    Example:
        >>> check_unit_range(torch.full((1, 1, 4, 4), 200.0), "frame")
        Traceback (most recent call last):
        ...
        kornia_selc.errors.ValueRangeError: frame must hold values in [0, 1], got values in [200, 200]; ...
    """
    if image.numel() == 0 or not checks_enabled():
        return
    low, high = (float(v) for v in torch.aminmax(image.detach()))
    if not (-_RANGE_TOLERANCE <= low and high <= 1.0 + _RANGE_TOLERANCE):
        raise ValueRangeError(
            f"{name} must hold values in [0, 1], got values in [{low:g}, {high:g}]; "
            "divide 8-bit images by 255 (uint8 numpy frames are scaled for you)"
        )


def to_channels(image: torch.Tensor, channels: Optional[int], name: str = "image") -> torch.Tensor:
    """Convert ``(B,C,H,W)`` to ``channels`` channels: RGB to gray (BT.601), or gray repeated to RGB.

    ``None`` keeps the image as it is.

    Example:
        >>> to_channels(torch.rand(2, 3, 8, 8), 1).shape, to_channels(torch.rand(2, 1, 8, 8), 3).shape
        (torch.Size([2, 1, 8, 8]), torch.Size([2, 3, 8, 8]))
    """
    if channels is None or image.shape[1] == channels:
        return image
    if channels == 1 and image.shape[1] == 3:
        return kornia.color.rgb_to_grayscale(image)
    if channels == 3 and image.shape[1] == 1:
        return image.expand(-1, 3, -1, -1)
    raise ShapeError(f"{name} has {image.shape[1]} channels but {channels} are needed (1 gray or 3 RGB)")


def _numpy_to_tensor(array: np.ndarray, name: str, color_order: str) -> tuple[torch.Tensor, bool]:
    """``HxW[xC]`` array -> ``(1,C,H,W)`` tensor (uint8 kept as uint8, float as float32), RGB order."""
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[..., 0]
    if array.ndim not in (2, 3) or (array.ndim == 3 and array.shape[2] not in (3, 4)):
        raise ShapeError(f"{name} must be an HxW gray or HxWx3 colour array, got shape {array.shape}")
    if array.shape[0] < 1 or array.shape[1] < 1:
        raise ShapeError(f"{name} must have a non-empty spatial size, got shape {array.shape}")
    is_u8 = array.dtype == np.uint8
    if not is_u8 and not np.issubdtype(array.dtype, np.floating):
        raise DTypeError(f"{name} must be a uint8 or floating point array, got dtype {array.dtype}")
    if array.ndim == 3:
        # the channel planes, RGB first, each contiguous: the conversions that follow (to float, to gray) then
        # run on whole planes, several times faster than on the interleaved pixels (the same values)
        array = array[..., 2::-1] if color_order == "bgr" else array[..., :3]
        array = array.transpose(2, 0, 1)
    if not is_u8 and array.dtype != np.float32:
        array = array.astype(np.float32)
    t = torch.from_numpy(np.ascontiguousarray(array))
    return t[None, None] if t.dim() == 2 else t[None], is_u8


def as_image(
    frame: object,
    name: str = "frame",
    color_order: str = "rgb",
    channels: Optional[int] = None,
    device: Optional[torch.device] = None,
    dtype: torch.dtype = torch.float32,
    batched: bool = False,
) -> torch.Tensor:
    """A numpy or tensor frame as a checked ``(B,C,H,W)`` float tensor in [0, 1] with ``channels`` channels.

    Args:
        frame: a tensor ``(C,H,W)`` / ``(B,C,H,W)`` in [0, 1] (RGB), or a numpy array (see the module
            docstring).
        name: argument name used in error messages.
        color_order: channel order of colour numpy arrays, ``"rgb"`` or ``"bgr"``.
        channels: channels of the result (1 or 3), ``None`` to keep the frame's.
        device: device of the result (default: the tensor's, CPU for numpy).
        dtype: floating dtype of the result.
        batched: allow ``B > 1`` for tensors (otherwise a batch must hold one frame).

    Returns:
        the image :math:`(B,C,H,W)`.

    Raises:
        DTypeError: not a tensor or array, or an integer tensor / unsupported array dtype.
        ShapeError: a wrong number of dimensions or channels, or an empty frame.
        ValueRangeError: float values outside [0, 1].

    Example:
        >>> import numpy as np
        >>> as_image(np.zeros((4, 6, 3), np.uint8), channels=1).shape
        torch.Size([1, 1, 4, 6])
    """
    check_choice(color_order, "color_order", COLOR_ORDERS)
    if isinstance(frame, np.ndarray):
        image, is_u8 = _numpy_to_tensor(frame, name, color_order)
        if is_u8 and dtype == torch.float32:  # numpy's conversion is several times faster than torch's here
            image = torch.from_numpy(np.multiply(image.numpy(), np.float32(1.0 / 255.0), dtype=np.float32))
        image = image.to(device or torch.device("cpu"))
        image = image.to(dtype).mul_(1.0 / 255.0) if is_u8 and image.dtype == torch.uint8 else image.to(dtype)
        if not is_u8:
            check_unit_range(image, name)
    elif isinstance(frame, torch.Tensor):
        image = frame[None] if frame.dim() == 3 else frame
        check_image(image, name, channels=(1, 3))
        if not batched and image.shape[0] != 1:
            raise ShapeError(f"{name} must have shape (C,H,W) or (1,C,H,W), got {tuple(frame.shape)}")
        check_unit_range(image, name)
        image = image.to(device=device if device is not None else image.device, dtype=dtype)
    else:
        raise DTypeError(f"{name} must be a torch.Tensor or a numpy array, got {type(frame).__name__}")
    return to_channels(image, channels, name)


def gray_u8(image: object, name: str = "image", color_order: str = "rgb") -> np.ndarray:
    """8-bit gray copies ``(B,H,W)`` of a tensor batch ``(B,C,H,W)`` / frame ``(C,H,W)`` or a numpy frame.

    uint8 gray numpy frames come back as they are (no copy); everything else is converted with the module's
    one formula. The result is C-contiguous, as OpenCV needs.

    Example:
        >>> import numpy as np
        >>> gray_u8(torch.full((2, 3, 4, 5), 0.5)).shape, gray_u8(np.zeros((4, 5), np.uint8)).shape
        ((2, 4, 5), (1, 4, 5))
    """
    check_choice(color_order, "color_order", COLOR_ORDERS)
    if isinstance(image, np.ndarray) and image.dtype == np.uint8:
        plane = image[..., 0] if image.ndim == 3 and image.shape[2] == 1 else image
        if plane.ndim == 2 and plane.shape[0] >= 1 and plane.shape[1] >= 1:
            return np.ascontiguousarray(plane)[None]
    if isinstance(image, torch.Tensor):
        gray = as_image(image.detach(), name, channels=1, device=torch.device("cpu"), batched=True)
    else:
        gray = as_image(image, name, color_order, channels=1)
    return _float_gray_to_u8(gray[:, 0])


def _float_gray_to_u8(gray: torch.Tensor) -> np.ndarray:
    """Gray in [0, 1] -> 8-bit: times 255, rounded half to even (in numpy: the values of torch's ``round``, in
    fewer passes over the image)."""
    scaled = np.multiply(gray.detach().to("cpu", torch.float32).numpy(), np.float32(255.0), dtype=np.float32)
    np.rint(scaled, out=scaled)
    np.clip(scaled, 0.0, 255.0, out=scaled)
    return np.ascontiguousarray(scaled.astype(np.uint8))


@dataclass
class Frame:
    """One frame prepared for matching: the model input, and caches other stages fill on demand.

    Attributes:
        image: :math:`(1,C,H,W)` float in [0, 1], in the descriptor's channels, device and dtype.
        cache: per-frame results shared by the stages (e.g. the box-filtered images of the search levels,
            keyed by the level); a new frame starts empty.
    """

    image: torch.Tensor
    gray: Optional[np.ndarray] = None
    cache: dict = field(default_factory=dict)

    @classmethod
    def from_input(
        cls,
        frame: object,
        channels: int,
        device: Optional[torch.device],
        dtype: torch.dtype,
        name: str = "frame",
        color_order: str = "rgb",
    ) -> Frame:
        """Check and convert a numpy or tensor frame (see :func:`as_image`); keeps an 8-bit gray numpy input."""
        image = as_image(frame, name, color_order, channels=channels, device=device, dtype=dtype)
        gray = None
        if isinstance(frame, np.ndarray) and frame.dtype == np.uint8 and (frame.ndim == 2 or frame.shape[2] == 1):
            gray = np.ascontiguousarray(frame.reshape(frame.shape[0], frame.shape[1]))
        return cls(image=image, gray=gray)

    @property
    def size(self) -> tuple[int, int]:
        """``(height, width)``."""
        return int(self.image.shape[-2]), int(self.image.shape[-1])

    def gray_u8(self) -> np.ndarray:
        """The frame as ``(H,W)`` uint8 gray (computed once)."""
        if self.gray is None:
            self.gray = _float_gray_to_u8(to_channels(self.image, 1)[:, 0])[0]
        return self.gray
