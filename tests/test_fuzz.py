"""Hostile input over the public names: only the package's typed errors come out, and no NaN for finite input.

The functions and classes of ``kornia_selc.__all__`` and of the submodules it exports (``losses``,
``supervision``), then of :mod:`kornia_selc.data`, :mod:`kornia_selc.train.config` and of
:mod:`kornia_selc.eval` (metrics, methods, evaluations, reports), are called with bad values: wrong types, wrong
ranks, wrong dtypes, NaN, empty tensors, huge values, negative sizes, a 'meta' tensor, a missing path. Each
argument is replaced in turn while the others hold their default or a plausible value chosen from the
parameter's name, and the modules that build without arguments also get their ``forward`` fuzzed. A call may
succeed or raise a :class:`~kornia_selc.SELCError` (``ShapeError``, ``DTypeError``, ``ValueRangeError``, ...;
some also derive from ``FileNotFoundError``); an ``IndexError``, ``RuntimeError``, ``AssertionError``,
``ZeroDivisionError``, ``OverflowError`` or any other untyped exception from inside torch, numpy or OpenCV
fails the test, and so does a NaN in the output of a call whose inputs were all finite. Seeded and bounded:
the file runs in about 10 s.
"""

from __future__ import annotations

import enum
import importlib
import inspect
import math
import random
import time
import warnings
from pathlib import Path
from types import ModuleType
from typing import Any, Callable, Iterator

import numpy as np
import torch

import kornia_selc
from kornia_selc import SELCError

#: Names whose bad-input tests live elsewhere: the tracker is stateful (``tests/test_tracker*.py``).
_SKIP_NAMES = frozenset({"SELCTracker", "TrackerConfig", "TrackerOutput"})

#: Exceptions a call may raise besides :class:`SELCError`: Python's own signature errors (a required
#: argument of the wrong kind makes ``inspect`` bind fail before the body runs) are not produced here.
_ALLOWED: tuple[type[BaseException], ...] = (SELCError,)

_RNG_SEED = 0
_BUDGET_S = 20.0  # stop fuzzing (and pass) after this much time, so the file stays fast on a loaded machine


def _bad_values(tmp: Path) -> list[Any]:
    g = torch.Generator().manual_seed(_RNG_SEED)
    return [
        None,
        "nonsense",
        -3,
        0,
        10**9,
        float("nan"),
        float("inf"),
        -1.5,
        (),
        (1, 2, 3),
        object(),
        torch.rand(5, generator=g),  # wrong rank
        torch.rand(0, 1, 16, 16),  # empty batch
        torch.zeros(2, 0, 0),  # empty maps
        torch.full((1, 1, 16, 16), float("nan")),
        torch.full((1, 3, 2), 1e30),
        torch.zeros(1, 1, 16, 16, dtype=torch.uint8),
        torch.zeros(1, 1, 16, 16, device="meta"),
        np.zeros((4, 4, 4, 4, 4), np.float32),
        tmp / "does-not-exist.png",
    ]


def _plausible(name: str) -> Any:
    """A value of the right kind for a parameter called ``name`` (the others' context for one bad value)."""
    n = name.lower()
    if "image" in n or n in ("frame", "prev_img", "next_img", "img", "photo"):
        return torch.rand(1, 1, 48, 48)
    if "laf" in n:
        return torch.eye(2, 3).expand(1, 4, 2, 3) * 4.0
    if "point" in n or "keypoint" in n or n in ("kps", "centers", "centres", "pts", "prev_pts", "next_pts"):
        return torch.rand(1, 4, 2) * 40.0
    if "dense" in n or n == "maps":
        return torch.nn.functional.normalize(torch.rand(4, 8, 16, 16), dim=1)
    if "similarity" in n or n == "sim":
        return torch.rand(4, 9, 9)
    if "patches" in n:
        return torch.rand(4, 1, 16, 16)
    if "path" in n or "root" in n or "folder" in n or "dir" in n or n == "file":
        return Path("/nonexistent/kornia-selc-fuzz")
    if "size" in n:
        return 16
    if "descriptor" in n:
        return None
    if n in ("matches", "data", "batch"):
        return {}
    return torch.rand(2, 2)


def _api_modules() -> list[ModuleType]:
    """``kornia_selc`` and the submodules its ``__all__`` exports: the public API of the design notes."""
    return [kornia_selc] + [
        getattr(kornia_selc, name) for name in kornia_selc.__all__ if inspect.ismodule(getattr(kornia_selc, name))
    ]


def _public_callables(modules: list[ModuleType], skip: frozenset[str]) -> Iterator[tuple[str, Callable[..., Any]]]:
    """The functions and classes of the modules' ``__all__`` (each once), less ``skip``."""
    seen: set[int] = set()
    for module in modules:
        for name in sorted(getattr(module, "__all__", ())):
            obj = getattr(module, name, None)
            if name in skip or obj is None or id(obj) in seen or not callable(obj):
                continue
            if inspect.isclass(obj) and (issubclass(obj, (BaseException, enum.Enum)) or _is_protocol(obj)):
                continue
            if not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue
            seen.add(id(obj))
            yield f"{module.__name__}.{name}", obj


def _is_protocol(cls: type) -> bool:
    return bool(getattr(cls, "_is_protocol", False))


def _parameters(fn: Callable[..., Any]) -> list[inspect.Parameter]:
    """The positional parameters of ``fn`` (the ones the fuzzer fills, in order)."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return []
    kinds = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    return [p for p in sig.parameters.values() if p.kind in kinds and p.name != "self"]


def _required(fn: Callable[..., Any]) -> list[str]:
    return [p.name for p in _parameters(fn) if p.default is inspect.Parameter.empty]


def _finite(x: Any) -> bool:
    if isinstance(x, torch.Tensor):
        return x.device.type == "meta" or not x.is_floating_point() or bool(torch.isfinite(x).all())
    if isinstance(x, np.ndarray):
        return not np.issubdtype(x.dtype, np.floating) or bool(np.isfinite(x).all())
    if isinstance(x, float):
        return math.isfinite(x)
    if isinstance(x, (tuple, list)):
        return all(_finite(v) for v in x)
    if isinstance(x, dict):
        return all(_finite(v) for v in x.values())
    return True


def _nan_in(x: Any) -> bool:
    if isinstance(x, torch.Tensor) and x.is_floating_point() and x.device.type != "meta":
        return bool(torch.isnan(x).any())
    if isinstance(x, np.ndarray) and np.issubdtype(x.dtype, np.floating):
        return bool(np.isnan(x).any())
    if isinstance(x, (tuple, list)):
        return any(_nan_in(v) for v in x)
    if isinstance(x, dict):
        return any(_nan_in(v) for v in x.values())
    return False


def _call(fn: Callable[..., Any], args: list[Any]) -> tuple[Any, BaseException | None]:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return fn(*args), None
    except BaseException as exc:  # noqa: BLE001 - the test inspects what came out
        return None, exc


def _cases(
    fn: Callable[..., Any], bad: list[Any], rng: random.Random, per_argument: int, small: dict[str, Any]
) -> Iterator[list[Any]]:
    """Argument lists with one bad value each; the other arguments hold ``small[name]``, else their default,
    else a plausible value."""
    params = _parameters(fn)
    base = [
        small[p.name] if p.name in small else _plausible(p.name) if p.default is inspect.Parameter.empty else p.default
        for p in params
    ]
    for i in range(len(params)):
        for value in rng.sample(bad, k=min(len(bad), per_argument)):
            args = list(base)
            args[i] = value
            yield args


def _failures(
    tmp: Path,
    modules: list[ModuleType],
    skip: frozenset[str],
    per_argument: int,
    small: dict[str, dict[str, Any]] | None = None,
    nan_outputs: frozenset[str] = frozenset(),
    per_name_s: float | None = None,
) -> list[str]:
    """The untyped errors and NaN outputs of the modules' public names under bad values.

    ``small``: per name, argument values that keep a run short (an evaluation's frame count); ``nan_outputs``:
    names whose outputs hold NaN by design; ``per_name_s``: a time budget of each name (default one budget of
    :data:`_BUDGET_S` for all).
    """
    torch.manual_seed(_RNG_SEED)
    bad = _bad_values(tmp)
    failures: list[str] = []
    start = time.monotonic()
    budget = _BUDGET_S if per_name_s is None else per_name_s
    for qualname, fn in _public_callables(modules, skip):
        if per_name_s is not None:
            start = time.monotonic()
        short = qualname.rsplit(".", 1)[-1]
        rng = random.Random(f"{_RNG_SEED}:{qualname}")  # per name: a new public name leaves the others' cases
        targets: list[tuple[str, Callable[..., Any]]] = [(qualname, fn)]
        if inspect.isclass(fn) and issubclass(fn, torch.nn.Module) and not _required(fn):
            instance, exc = _call(fn, [])
            if exc is None:
                targets.append((f"{qualname}()", instance))
        for label, target in targets:
            call = target.forward if isinstance(target, torch.nn.Module) else target
            for args in _cases(call, bad, rng, per_argument, (small or {}).get(short, {})):
                if time.monotonic() - start > budget:
                    if per_name_s is None:
                        return failures
                    break
                out, exc = _call(target, args)
                if exc is not None and not isinstance(exc, _ALLOWED):
                    if isinstance(exc, (KeyboardInterrupt, SystemExit)):
                        raise exc
                    shown = ", ".join(type(a).__name__ for a in args)
                    failures.append(f"{label}({shown}): {type(exc).__name__}: {str(exc)[:160]}")
                elif exc is None and short not in nan_outputs and _finite(args) and _nan_in(out):
                    failures.append(f"{label}: NaN in the output for finite input")
    return failures


def test_public_names_raise_only_typed_errors(tmp_path: Path) -> None:
    failures = _failures(tmp_path, _api_modules(), _SKIP_NAMES, per_argument=6)
    assert not failures, f"{len(failures)} untyped errors or NaN outputs:\n" + "\n".join(failures[:60])


#: Names of :mod:`kornia_selc.data` and :mod:`kornia_selc.train.config` whose arguments are not all checked yet
#: (each still lets some bad value through to an untyped error); every other name of theirs is held to the
#: rule above. Remove a name once it passes.
_DATA_GAPS: frozenset[str] = frozenset()


#: :mod:`kornia_selc.data`, the submodules that hold its building blocks (the effects, homographies, photos,
#: views, the cameras of the synthetic videos, the pairs' helpers, HPatches, round trips) and
#: :mod:`kornia_selc.train.config`. (:mod:`kornia_selc.data.rendered` holds the bases of the synthetic videos,
#: reached through the classes built on them.)
_DATA_MODULES = (
    "kornia_selc.data",
    "kornia_selc.data.effects",
    "kornia_selc.data.homographies",
    "kornia_selc.data.photos",
    "kornia_selc.data.views",
    "kornia_selc.data.camera",
    "kornia_selc.data.synthetic",
    "kornia_selc.data.hpatches",
    "kornia_selc.data.round_trip",
    "kornia_selc.train.config",
)


def test_data_and_train_config_names_raise_only_typed_errors(tmp_path: Path) -> None:
    modules = [importlib.import_module(name) for name in _DATA_MODULES]
    failures = _failures(tmp_path, modules, _SKIP_NAMES | _DATA_GAPS, per_argument=4)
    assert not failures, f"{len(failures)} untyped errors or NaN outputs:\n" + "\n".join(failures[:60])


def test_data_fuzzing_reaches_every_public_data_name() -> None:
    """Every name of a data submodule's ``__all__`` is fuzzed (the checks and bases of ``common`` and ``rendered``
    aside: ``check_index`` raises ``IndexError`` on purpose, the bases are fuzzed through their subclasses)."""
    import pkgutil

    import kornia_selc.data as data

    fuzzed = {n for name in _DATA_MODULES for n in getattr(importlib.import_module(name), "__all__", ())}
    for info in pkgutil.iter_modules(data.__path__):
        if info.name.startswith("_") or info.name in ("common", "rendered"):
            continue
        module = importlib.import_module(f"kornia_selc.data.{info.name}")
        missing = sorted(set(getattr(module, "__all__", ())) - fuzzed)
        assert not missing, f"kornia_selc.data.{info.name}: {missing} are not fuzzed; add the module to _DATA_MODULES"


def test_eval_report_names_raise_only_typed_errors(tmp_path: Path) -> None:
    """The report functions of :mod:`kornia_selc.eval` (tables, JSON, plots) under the same rule."""
    modules = [importlib.import_module("kornia_selc.eval.report")]
    failures = _failures(tmp_path, modules, _SKIP_NAMES, per_argument=6)
    assert not failures, f"{len(failures)} untyped errors or NaN outputs:\n" + "\n".join(failures[:60])


#: Arguments that keep the evaluations of :mod:`kornia_selc.eval` short under the fuzzer (one photo, a few
#: frames and points), where their defaults would run the full benchmark.
_EVAL_SMALL: dict[str, dict[str, Any]] = {
    "evaluate_drift": {
        "methods": ["lk"],
        "photos": ["camera"],
        "num_frames": 3,
        "max_points": 5,
        "image_size": (48, 64),
        "summary_frames": [1],
    },
    "evaluate_hpatches": {"methods": ["lk"], "max_keypoints": 5, "max_sequences": 1},
    "track_lk": {"frames": torch.rand(3, 1, 48, 48, generator=torch.Generator().manual_seed(1))},
    "track_selc": {"frames": torch.rand(3, 1, 48, 48, generator=torch.Generator().manual_seed(2)), "max_points": 5},
}
#: Names of :mod:`kornia_selc.eval` whose outputs hold NaN by design: a lost track's positions.
_EVAL_NAN_OUTPUTS = frozenset({"track_lk", "track_selc"})
#: Names of :mod:`kornia_selc.eval` left out: one call of ``benchmark_efficiency`` runs the speed benchmark
#: (minutes; its arguments are checked in ``tests/test_eval_efficiency.py``).
_EVAL_SLOW = frozenset({"benchmark_efficiency"})
#: Names of :mod:`kornia_selc.eval` whose arguments are not all checked yet (each still lets some bad value
#: through to an untyped error); every other name is held to the rule. Remove a name once it passes.
_EVAL_GAPS: frozenset[str] = frozenset()


def test_eval_names_raise_only_typed_errors(tmp_path: Path) -> None:
    """Every function and class of :mod:`kornia_selc.eval` (metrics, methods, evaluations, reports)."""
    modules = [importlib.import_module("kornia_selc.eval")]
    names = {n for n, _ in _public_callables(modules, _SKIP_NAMES | _EVAL_SLOW | _EVAL_GAPS)}
    assert len(names) >= 24 and "kornia_selc.eval.evaluate_hpatches" in names  # the whole namespace is fuzzed
    failures = _failures(
        tmp_path,
        modules,
        _SKIP_NAMES | _EVAL_SLOW | _EVAL_GAPS,
        per_argument=4,
        small=_EVAL_SMALL,
        nan_outputs=_EVAL_NAN_OUTPUTS,
        per_name_s=4.0,
    )
    assert not failures, f"{len(failures)} untyped errors or NaN outputs:\n" + "\n".join(failures[:60])
