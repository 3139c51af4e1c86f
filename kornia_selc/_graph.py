"""Whether code runs inside a traced graph, caches that are kept only outside one, and the call of a step that a
backend runs in a graph of its own."""

from __future__ import annotations

import functools
from typing import Any, Callable, Optional, TypeVar, cast

import torch

__all__ = ["backend_call", "eager_cache", "exporting", "in_graph"]


def in_graph() -> bool:
    """Whether ``torch.compile`` or ``torch.export`` (the ONNX exporter) is tracing the code.

    Example:
        >>> in_graph()
        False
    """
    return exporting() or bool(getattr(getattr(torch, "compiler", None), "is_compiling", lambda: False)())


def exporting() -> bool:
    """Whether ``torch.export`` (the ONNX exporter) is tracing the code (:func:`in_graph` without
    ``torch.compile``).

    Example:
        >>> exporting()
        False
    """
    return bool(getattr(getattr(torch, "compiler", None), "is_exporting", lambda: False)())


_F = TypeVar("_F", bound=Callable[..., object])


def eager_cache(maxsize: int) -> Callable[[_F], _F]:
    """:func:`functools.lru_cache` of a function in eager mode; a traced graph (compile, export) computes it
    anew, so that no traced tensor is cached and later met outside the graph.

    Example:
        >>> @eager_cache(maxsize=4)
        ... def ramp(n: int) -> torch.Tensor:
        ...     return torch.arange(n)
        >>> ramp(3) is ramp(3)
        True
    """

    def wrap(fn: _F) -> _F:
        cached = functools.lru_cache(maxsize=maxsize)(fn)

        @functools.wraps(fn)
        def call(*args: object) -> object:
            return fn(*args) if in_graph() else cached(*args)

        call.cache_clear = cached.cache_clear  # type: ignore[attr-defined]
        return cast(_F, call)

    return wrap


def backend_call(backend: object, name: str, *args: Any) -> Optional[Any]:
    """What ``backend.<name>(*args)`` gives where ``backend`` has that method, else ``None``: a backend that runs
    a step in a graph of its own (ONNX Runtime) has it, and returns ``None`` for arguments its graph does not
    take; the caller then runs the step in torch.

    Example:
        >>> class Doubler:
        ...     def twice(self, x):
        ...         return 2 * x
        >>> backend_call(Doubler(), "twice", 3), backend_call(None, "twice", 3)
        (6, None)
    """
    method = getattr(backend, name, None)
    return method(*args) if callable(method) else None
