"""Input checks shared by every public entry point. Each raises a typed error naming the argument.

The checks of tensors and scalars can be turned off for a block (:func:`checks`), as inside
:meth:`SELCTracker.update <kornia_selc.SELCTracker.update>` once the frame and the caller's points are
checked: the tracker's own tensors need no second look on every call of every frame. A check that is off still
returns what it returns when on (the tensor, the number as a float).
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import numbers
import os
from pathlib import Path
from typing import Any, Iterator, Mapping, Optional, Sequence, Union

import numpy as np
import torch

from .errors import DeviceError, DTypeError, ShapeError, ValueRangeError

__all__ = [
    "check_bool",
    "check_choice",
    "check_count",
    "check_descriptor_maps",
    "check_device",
    "check_finite",
    "check_floating",
    "check_image",
    "check_keypoints",
    "check_odd_positive",
    "check_number",
    "check_path",
    "check_positive",
    "check_range",
    "check_same_device",
    "check_similarity_maps",
    "check_tensor",
    "check_writable",
    "checks",
    "checks_enabled",
]

#: Whether the checks run in this thread / task (see :func:`checks`).
_ENABLED: contextvars.ContextVar[bool] = contextvars.ContextVar("kornia_selc_checks", default=True)


def checks_enabled() -> bool:
    """Whether the argument checks run here (``True`` unless inside ``checks(False)``).

    Example:
        >>> checks_enabled()
        True
    """
    return _ENABLED.get()


@contextlib.contextmanager
def checks(enabled: bool) -> Iterator[None]:
    """Turn the argument checks of the package's functions on or off inside a block (this thread only).

    Off, a function skips the checks of its tensor and number arguments (shapes, dtypes, devices, finite
    values, ranges) and trusts them, as a hot loop that calls it on tensors it made itself can: the time of a
    few microseconds per check and the device syncs of the value checks are saved. A wrong argument then
    fails inside torch, or silently gives a wrong answer: turn them off only around calls whose arguments
    are known to be right. The setting is restored on leaving the block, also on an error; blocks nest.
    :meth:`SELCTracker.update <kornia_selc.SELCTracker.update>` checks its frame and points, then runs its own
    steps with the checks off.

    Args:
        enabled: ``False`` to skip the checks in the block, ``True`` to run them (inside an outer ``False``).

    Example:
        >>> import torch
        >>> from kornia_selc import find_peaks
        >>> sim = torch.rand(2, 9, 9)
        >>> with checks(False):
        ...     peak_xy, peak, second = find_peaks(sim, 2)
        >>> checks_enabled(), peak_xy.shape
        (True, torch.Size([2, 2]))
    """
    if not isinstance(enabled, (bool, np.bool_)):
        raise DTypeError(f"enabled must be True or False, got {type(enabled).__name__}")
    token = _ENABLED.set(bool(enabled))
    try:
        yield
    finally:
        _ENABLED.reset(token)


def check_tensor(x: object, name: str) -> torch.Tensor:
    """Check that ``x`` is a tensor."""
    if not _ENABLED.get():
        return x  # type: ignore[return-value]
    if not isinstance(x, torch.Tensor):
        raise DTypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.device.type == "meta":
        raise DeviceError(f"{name} is on the 'meta' device, which holds no data; pass a tensor with values")
    return x


def check_floating(x: torch.Tensor, name: str) -> None:
    if not _ENABLED.get():
        return
    if not x.is_floating_point():
        raise DTypeError(f"{name} must be a floating point tensor, got dtype {x.dtype}")


def _shape_str(shape: Sequence[Union[int, str]]) -> str:
    return "(" + ",".join(str(s) for s in shape) + ")"


def check_image(image: object, name: str = "image", channels: Optional[Sequence[int]] = None) -> torch.Tensor:
    """Check a ``(B,C,H,W)`` floating point image batch."""
    if not _ENABLED.get():
        return image  # type: ignore[return-value]
    image = check_tensor(image, name)
    if image.dim() != 4:
        raise ShapeError(f"{name} must have shape (B,C,H,W), got {tuple(image.shape)}")
    check_floating(image, name)
    if channels is not None and image.shape[1] not in channels:
        raise ShapeError(f"{name} must have C in {tuple(channels)} channels, got shape {tuple(image.shape)}")
    if image.shape[-1] < 1 or image.shape[-2] < 1:
        raise ShapeError(f"{name} must have a non-empty spatial size, got {tuple(image.shape)}")
    return image


def check_single_pair(data: Mapping[str, object], matcher: str) -> tuple[torch.Tensor, torch.Tensor]:
    """``data["image0"]`` and ``data["image1"]`` of a matcher that matches one pair: ``(1,C,H,W)`` each, C = 1 or 3."""
    image0 = check_image(data.get("image0"), "image0", channels=(1, 3))
    image1 = check_image(data.get("image1"), "image1", channels=(1, 3))
    if image0.shape[0] != 1 or image1.shape[0] != 1:
        raise ShapeError(f"{matcher} matches one pair, got image0 {tuple(image0.shape)}, image1 {tuple(image1.shape)}")
    return image0, image1


def check_keypoints(
    keypoints: object, name: str = "keypoints", batch: Optional[int] = None, num: Optional[int] = None
) -> torch.Tensor:
    """Check a ``(B,N,2)`` floating point keypoint tensor in (x, y) order."""
    if not _ENABLED.get():
        return keypoints  # type: ignore[return-value]
    keypoints = check_tensor(keypoints, name)
    if keypoints.dim() != 3 or keypoints.shape[-1] != 2:
        expected = _shape_str(["B" if batch is None else batch, "N" if num is None else num, 2])
        raise ShapeError(f"{name} must have shape {expected} (x, y), got {tuple(keypoints.shape)}")
    check_floating(keypoints, name)
    if batch is not None and keypoints.shape[0] != batch:
        raise ShapeError(f"{name} must have batch size {batch}, got shape {tuple(keypoints.shape)}")
    if num is not None and keypoints.shape[1] != num:
        raise ShapeError(f"{name} must have {num} keypoints, got shape {tuple(keypoints.shape)}")
    return keypoints


def check_descriptor_maps(dense: object, name: str = "dense") -> torch.Tensor:
    """Check a ``(M,D,H,W)`` floating point stack of dense descriptor maps."""
    return _check_floating_rank(dense, name, "(M,D,H,W)")


def check_similarity_maps(similarity: object, name: str = "similarity") -> torch.Tensor:
    """Check a ``(M,H,W)`` floating point stack of similarity maps."""
    return _check_floating_rank(similarity, name, "(M,H,W)")


def _check_floating_rank(x: object, name: str, layout: str) -> torch.Tensor:
    """Check a floating point tensor with one axis per letter of ``layout`` (e.g. ``"(M,H,W)"``)."""
    if not _ENABLED.get():
        return x  # type: ignore[return-value]
    x = check_tensor(x, name)
    if x.dim() != layout.count(",") + 1:
        raise ShapeError(f"{name} must have shape {layout}, got {tuple(x.shape)}")
    check_floating(x, name)
    return x


def check_same_device(*named: tuple[str, torch.Tensor]) -> None:
    """Check that all tensors live on one device."""
    if not _ENABLED.get():
        return
    if not named:
        return
    first_name, first = named[0]
    for other_name, other in named[1:]:
        if other.device != first.device:
            raise DeviceError(
                f"{other_name} is on {other.device} but {first_name} is on {first.device}; "
                "move them to the same device"
            )


def check_number(value: object, name: str, integer: bool = False) -> float:
    """Check a finite real (or integer) scalar; NaN and infinity are refused. Returns it as a float."""
    if not _ENABLED.get():
        return float(value)  # type: ignore[arg-type]
    kinds = (numbers.Integral,) if integer else (numbers.Real,)
    if isinstance(value, bool) or not isinstance(value, kinds):
        kind = "an int" if integer else "a number"
        raise DTypeError(f"{name} must be {kind}, got {type(value).__name__}")
    if not math.isfinite(float(value)):  # type: ignore[arg-type]
        raise ValueRangeError(f"{name} must be a finite number, got {value}")
    return float(value)  # type: ignore[arg-type]


def check_positive(value: object, name: str, integer: bool = False, allow_zero: bool = False) -> float:
    """Check a finite positive scalar argument (``> 0``, or ``>= 0`` with ``allow_zero``). Returns it as a float."""
    if not _ENABLED.get():
        return float(value)  # type: ignore[arg-type]
    number = check_number(value, name, integer)
    if number < 0 or (number == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueRangeError(f"{name} must be {bound}, got {value}")
    return number


def check_range(value: object, name: str, low: float, high: float, integer: bool = False) -> float:
    """Check a finite scalar in the closed interval ``[low, high]``. Returns it as a float."""
    if not _ENABLED.get():
        return float(value)  # type: ignore[arg-type]
    number = check_number(value, name, integer)
    if not low <= number <= high:
        raise ValueRangeError(f"{name} must be in [{low}, {high}], got {value}")
    return number


def check_count(value: object, name: str, minimum: int = 1) -> int:
    """Check an int count (numpy ints too) of at least ``minimum``. Returns it as an int.

    Example:
        >>> check_count(5, "num_frames"), check_count(0, "seed", minimum=0)
        (5, 0)
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise DTypeError(f"{name} must be an int, got {type(value).__name__}")
    if int(value) < minimum:
        raise ValueRangeError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def check_choice(value: Any, name: str, choices: Sequence[Any]) -> None:
    """Check that ``value`` is one of ``choices``."""
    if not _ENABLED.get():
        return
    if isinstance(value, (torch.Tensor, np.ndarray)) or value not in tuple(choices):
        options = ", ".join(repr(c) for c in choices)
        raise ValueRangeError(f"{name} must be one of {options}; got {value!r}")


def check_odd_positive(value: object, name: str) -> None:
    """Check a positive odd integer (a window size)."""
    if not _ENABLED.get():
        return
    check_positive(value, name, integer=True)
    if int(value) % 2 != 1:  # type: ignore[call-overload]
        raise ValueRangeError(f"{name} must be odd, got {value}")


def check_path(value: object, name: str) -> Path:
    """Check a file system path (``str`` or :class:`os.PathLike`, not empty). Returns it as a :class:`Path`."""
    if isinstance(value, bool) or not isinstance(value, (str, os.PathLike)):
        raise DTypeError(f"{name} must be a path (str or os.PathLike), got {type(value).__name__}")
    if not str(os.fspath(value)):
        raise ValueRangeError(f"{name} must not be an empty path")
    return Path(value)


def check_device(device: object, name: str = "device") -> torch.device:
    """Check a device that holds data and exists here ('meta' and an absent GPU are refused)."""
    try:
        dev = torch.device(device)  # type: ignore[call-overload]
    except (RuntimeError, TypeError, ValueError) as exc:
        raise DeviceError(f"{name} {device!r} is not a torch device: {exc}") from exc
    if dev.type == "meta":
        raise DeviceError(f"{name} 'meta' holds no data; pass 'cpu' or a GPU device")
    try:
        torch.empty(0, device=dev)
    except (RuntimeError, TypeError, AssertionError) as exc:  # torch asserts when it was built without CUDA
        raise DeviceError(f"{name} {device!r} is not available here: {exc}") from exc
    return dev


def check_writable(array: object, name: str) -> None:
    """Check that a caller-provided numpy output array can be written in place."""
    flags = getattr(array, "flags", None)
    if flags is not None and not flags.writeable:
        raise ValueRangeError(f"{name} is a read-only array; pass a writable one or None")


def check_finite(x: torch.Tensor, name: str) -> None:
    """Refuse a tensor holding NaN or infinite values."""
    if not _ENABLED.get():
        return
    if x.numel() and not bool(torch.isfinite(x.detach()).all()):
        bad = int((~torch.isfinite(x.detach())).sum())
        raise ValueRangeError(f"{name} must be finite, got {bad} NaN or infinite values; drop or replace them first")


def check_bool(value: object, name: str) -> bool:
    """Check a ``True`` / ``False`` flag (numpy booleans too; a tensor or a number is refused)."""
    if not _ENABLED.get():
        return bool(value)
    if not isinstance(value, (bool, np.bool_)):
        raise DTypeError(f"{name} must be True or False, got {type(value).__name__}")
    return bool(value)


def check_names(value: object, name: str) -> list[str]:
    """A sequence of names (str; not one string) as a list.

    Example:
        >>> check_names(("selc", "lk"), "methods")
        ['selc', 'lk']
    """
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or not all(isinstance(v, str) for v in value):
        raise DTypeError(f"{name} must be a sequence of names (str), got {value!r:.80}")
    return list(value)
