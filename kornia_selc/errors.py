"""Typed errors raised by the input checks of :mod:`kornia_selc`.

Every error derives from :class:`SELCError` and from the matching built-in type, so callers may catch
either ``kornia_selc.ShapeError`` or plain ``ValueError``.
"""

from __future__ import annotations

__all__ = ["DTypeError", "DeviceError", "SELCError", "ShapeError", "ValueRangeError", "WeightsError"]


class SELCError(Exception):
    """Base class of every error raised on purpose by kornia-selc."""


class ShapeError(SELCError, ValueError):
    """A tensor or array does not have the shape the function expects."""


class DTypeError(SELCError, TypeError):
    """A tensor or array has the wrong type or dtype."""


class DeviceError(SELCError, ValueError):
    """Tensors that must live on one device do not."""


class ValueRangeError(SELCError, ValueError):
    """A scalar argument or a tensor's values are outside the allowed range."""


class WeightsError(SELCError, RuntimeError):
    """A weights file is missing, unreadable or does not match the model."""
