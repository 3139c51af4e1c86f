"""The descriptor protocol, and the inference backends that run a descriptor: eager, compiled, ONNX Runtime.

Everything that runs a descriptor (the matchers, the tracker, :func:`~kornia_selc.calc_optical_flow`, the
evaluation, the CLI) goes through a :class:`DenseDescriptor`, which has:

- ``in_channels`` (1 gray or 3 RGB), ``descriptor_dim``, ``device`` and ``dtype``;
- ``describe(patches (M,C,P,P)) -> DescriptorMaps`` (:mod:`kornia_selc.maps`);
- optionally ``match(maps0, points0, maps1, config, mutual)``, ``locate(descriptors, maps, config)`` and
  ``refine_photometric(image, points, template, iterations, min_ncc, max_shift)``: the match and the peak search
  of its own maps and the photometric step where it runs them itself (a dict, or ``None`` to leave them to
  torch; :class:`ModuleDescriptor` has all three).

:func:`as_descriptor` adapts what users pass: a :class:`~kornia_selc.SELCDescriptor`, any
:class:`torch.nn.Module` that maps ``(M,C,P,P)`` patches to ``(M,D,P,P)`` maps (its ``in_channels``
attribute, 1 when absent, says what it takes), or an object that already follows the protocol.
:func:`make_backend` picks how it runs, from one option used everywhere (``backend=``):

- ``"eager"``: plain PyTorch. For :class:`~kornia_selc.SELCDescriptor` the batch normalisations are folded
  into the convolutions first (:func:`torch.nn.utils.fusion.fuse_conv_bn_eval`; same values to rounding).
- ``"compile"``: :func:`torch.compile` (inductor, static shapes). The batch of patches is padded to the
  next bucket size (:func:`compile_bucket`: powers of two from 128 to 1024, then multiples of 1024) and the
  output cut back, so a run compiles once per bucket and patch shape, never again for a batch size seen in
  a bucket before. Each compile generates C++, which needs a C++ compiler; seconds to a minute each, cached
  on disk by torch, and logged (``kornia_selc.backends`` logger, level INFO).
- ``"onnxruntime"``: the network exported to ONNX once per patch size and channel count (dynamic batch),
  run by ONNX Runtime on the CPU. The export (seconds) is cached on disk, in ``$KORNIA_SELC_CACHE`` or
  ``~/.cache/kornia_selc`` (:func:`cache_dir`), under a name made from the weights, the patch shape, the
  code of the network's modules (for the SELC network), the opset and the package and exporter versions: a
  later run with the same weights and code loads it. Exports and
  cache loads are logged; an unreadable cache file is exported again with a warning naming it. Needs the
  optional extra: ``pip install kornia-selc[onnx]``. For per-scale maps with known norms (the SELC
  network's), the backend also runs the match of two sets of maps (:func:`~kornia_selc.matching.run_match`:
  sampling, Eq. 1, peak, sub-pixel refinement and the mutual check), the peak search of one descriptor per map
  (:func:`~kornia_selc.matching.run_locate`, the tracker's anchors), the maps' norm map
  (:attr:`~kornia_selc.maps.MultiScaleMaps.inverse_norm`) and the photometric step
  (:func:`~kornia_selc.photometric.photometric_refine`) itself: as loops compiled by numba where numba is
  installed (it comes with the ``onnx`` extra; each compiled once, cached on disk by numba, logged;
  ``kornia_selc/_maps_kernel.py``, ``kornia_selc/_photometric_kernel.py``), with the network exported without
  its norm map. Their exported graphs are a few hundred small nodes each, with a fixed cost per node: the
  loops take 0.07 to 0.8 of their time (``benchmarks/step_calls.py``). Without numba, or with
  ``KORNIA_SELC_NUMBA=0`` (:func:`use_numba`), they run as exported graphs, one per map layout and peak
  settings (``subpixel``, ``refine_window``, ``temperature``, ``nms_radius``) or per window and step settings,
  cached the same way, and the network's graph computes its norm map. Where neither applies (other maps, a
  gradient to keep), torch matches.
- ``"auto"`` (default, :func:`default_backend`): ``"onnxruntime"`` for the SELC network on the CPU when the
  ``onnx`` extra is installed: its exported graph computes the maps and their norm map in one call, which
  costs a small batch (the tracker's unsure tracks, the coarse retries) a quarter of eager's time and a large
  one about three quarters (:doc:`/benchmarks`); otherwise ``"eager"``, which needs nothing beyond the
  package's dependencies and no warm-up. The environment variable ``KORNIA_SELC_BACKEND`` sets the choice for
  a whole program (e.g. ``eager`` to skip the first run's export, ``compile`` in a long-running front end).

All backends agree with eager to 1e-4 (tested). Each backend describes patches with the descriptor's
dtype and on its device; patches are cast to that dtype.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import hashlib
import importlib.util
import io
import itertools
import logging
import os
import shutil
import sys
import threading
import time
import warnings
from pathlib import Path
from typing import Any, Callable, Optional, Protocol, Sequence, runtime_checkable

import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from ._checks import check_bool, check_choice, check_tensor, checks, checks_enabled
from ._graph import backend_call
from ._io import atomic_write
from .errors import DeviceError, DTypeError, SELCError, ShapeError
from .maps import DenseMaps, DescriptorMaps, MultiScaleMaps

__all__ = [
    "BACKENDS",
    "BackendUnavailableError",
    "DenseDescriptor",
    "ModuleDescriptor",
    "as_descriptor",
    "cache_dir",
    "compile_bucket",
    "default_backend",
    "make_backend",
    "onnx_installed",
    "runs_loops",
    "use_numba",
]

#: Values of every ``backend=`` option.
BACKENDS = ("auto", "eager", "compile", "onnxruntime")

#: Environment variable that sets what ``backend="auto"`` means.
BACKEND_ENV = "KORNIA_SELC_BACKEND"

#: Environment variable that, set to ``0``, runs the ONNX Runtime backend's match, peak search, norm map and photometric
#: step as exported graphs instead of numba's loops (and the tracker's geometric check as tensor operations).
NUMBA_ENV = "KORNIA_SELC_NUMBA"

#: Environment variable of the folder of the ONNX exports (default ``~/.cache/kornia_selc``).
CACHE_ENV = "KORNIA_SELC_CACHE"

#: ONNX opset of the exports (part of their cache key).
ONNX_OPSET = 20

logger = logging.getLogger(__name__)


class BackendUnavailableError(SELCError, RuntimeError):
    """An inference backend needs something that is not installed (the message says what to install)."""


@runtime_checkable
class DenseDescriptor(Protocol):
    """What the package needs from a dense patch descriptor (see the module docstring)."""

    @property
    def in_channels(self) -> int: ...

    @property
    def descriptor_dim(self) -> int: ...

    @property
    def device(self) -> torch.device: ...

    @property
    def dtype(self) -> torch.dtype: ...

    def describe(self, patches: torch.Tensor) -> DescriptorMaps: ...


def _first_floating(module: nn.Module) -> Optional[torch.Tensor]:
    """The module's first floating point parameter or buffer (``None`` when it has none).

    ``module.to(...)`` moves a parameter in place (the object stays, its data changes), so the tensor found once
    keeps telling the module's device and dtype without walking the module tree again on every call.
    """
    for t in itertools.chain(module.parameters(), module.buffers()):
        if t.is_floating_point():
            return t
    return None


class ModuleDescriptor:
    """A dense descriptor :class:`torch.nn.Module` behind the :class:`DenseDescriptor` protocol.

    Args:
        module: maps patches ``(M,C,P,P)`` to dense maps ``(M,D,P,P)``, to per-scale maps (a tuple, see
            :class:`~kornia_selc.maps.MultiScaleMaps`) or to :class:`DescriptorMaps`.
        run: what to call instead of ``module`` (a compiled or exported form of it); default ``module``.

    Example:
        >>> net = torch.nn.Conv2d(1, 8, 3, padding=1)
        >>> desc = ModuleDescriptor(net)
        >>> desc.in_channels, desc.descriptor_dim, type(desc.describe(torch.rand(2, 1, 16, 16))).__name__
        (1, 8, 'DenseMaps')
    """

    def __init__(self, module: nn.Module, run: Optional[Callable[[torch.Tensor], Any]] = None) -> None:
        if not isinstance(module, nn.Module):
            raise DTypeError(f"descriptor must be a torch.nn.Module, got {type(module).__name__}")
        self.module = module
        self.in_channels = int(getattr(module, "in_channels", 1))
        if self.in_channels not in (1, 3):
            raise ShapeError(f"descriptor.in_channels must be 1 or 3, got {self.in_channels}")
        self.run = run if run is not None else module
        self._dim: Optional[int] = getattr(module, "descriptor_dim", None)
        self._probe = _first_floating(module)

    @property
    def descriptor_dim(self) -> int:
        """``D``; a module without a ``descriptor_dim`` attribute is run once (in eval mode) to find it."""
        if self._dim is None:
            training = self.module.training
            self.module.eval()
            try:
                with torch.inference_mode():
                    probe = torch.zeros(1, self.in_channels, 16, 16, device=self.device, dtype=self.dtype)
                    output = self.run(probe)
                if isinstance(output, torch.Tensor) and (output.dim() != 4 or output.shape[-2:] != probe.shape[-2:]):
                    raise ShapeError(f"it returned shape {tuple(output.shape)} for patches {tuple(probe.shape)}")
                self._dim = int(_wrap(output).dim)
            except (RuntimeError, ValueError, TypeError, IndexError) as exc:
                raise DTypeError(
                    f"descriptor {type(self.module).__name__} does not map (M,{self.in_channels},P,P) patches to "
                    f"(M,D,P,P) dense maps: {exc}"
                ) from exc
            finally:
                self.module.train(training)
        return self._dim

    @property
    def device(self) -> torch.device:
        return self._probe.device if self._probe is not None else torch.device("cpu")

    @property
    def dtype(self) -> torch.dtype:
        return self._probe.dtype if self._probe is not None else torch.float32

    def describe(self, patches: torch.Tensor) -> DescriptorMaps:
        patches = _check_patches(patches, self)
        return _wrap(self.run(patches), getattr(self.module, "level_squared_norms", None))

    def match(
        self, maps0: DescriptorMaps, points0: torch.Tensor, maps1: DescriptorMaps, config: Any, mutual: bool
    ) -> Optional[dict[str, torch.Tensor]]:
        """The match of two sets of this descriptor's maps where the backend runs it itself (ONNX Runtime),
        else ``None`` (:func:`~kornia_selc.matching.run_match` then matches them in torch)."""
        return backend_call(self.run, "match", maps0, points0, maps1, config, mutual)  # type: ignore[no-any-return]

    def locate(self, descriptors: torch.Tensor, maps: DescriptorMaps, config: Any) -> Optional[dict[str, torch.Tensor]]:
        """The peaks of one descriptor per map of this descriptor's where the backend finds them itself (ONNX
        Runtime), else ``None`` (:func:`~kornia_selc.matching.run_locate` then finds them in torch)."""
        return backend_call(self.run, "locate", descriptors, maps, config)  # type: ignore[no-any-return]

    def refine_photometric(
        self,
        image: torch.Tensor,
        points: torch.Tensor,
        template: torch.Tensor,
        iterations: int,
        min_ncc: float,
        max_shift: float,
    ) -> Optional[dict[str, torch.Tensor]]:
        """The photometric step where the backend runs it itself (ONNX Runtime), else ``None``
        (:func:`~kornia_selc.photometric.run_photometric` then runs it in torch)."""
        args = (image, points, template, iterations, min_ncc, max_shift)
        return backend_call(self.run, "refine_photometric", *args)  # type: ignore[no-any-return]

    def __repr__(self) -> str:
        return f"{type(self).__name__}({type(self.module).__name__})"


def _wrap(output: object, squared_norms: Optional[Sequence[Any]] = None) -> DescriptorMaps:
    """A descriptor's output as maps; ``squared_norms``: the module's known per-level norms (see
    :class:`~kornia_selc.maps.MultiScaleMaps`)."""
    if isinstance(output, DescriptorMaps):
        return output
    if isinstance(output, torch.Tensor):
        return DenseMaps(output)
    if isinstance(output, (tuple, list)) and output and all(isinstance(t, torch.Tensor) for t in output):
        if len(output) == 1:
            return DenseMaps(output[0])
        known = squared_norms if squared_norms is not None and len(squared_norms) == len(output) else None
        return MultiScaleMaps(list(output), squared_norms=known)
    raise DTypeError(f"a descriptor must return a (M,D,P,P) tensor or DescriptorMaps, got {type(output).__name__}")


def _check_patches(patches: object, descriptor: DenseDescriptor) -> torch.Tensor:
    if not checks_enabled():
        return patches.to(descriptor.dtype)  # type: ignore[attr-defined]
    patches = check_tensor(patches, "patches")
    if patches.dim() != 4 or patches.shape[1] != descriptor.in_channels:
        raise ShapeError(
            f"patches must have shape (M,{descriptor.in_channels},P,P) for this descriptor, got {tuple(patches.shape)}"
        )
    if not patches.is_floating_point():
        raise DTypeError(f"patches must be a floating point tensor, got dtype {patches.dtype}")
    if patches.device != descriptor.device:
        raise DeviceError(f"patches are on {patches.device} but the descriptor is on {descriptor.device}")
    return patches.to(descriptor.dtype)


def as_descriptor(descriptor: object) -> DenseDescriptor:
    """Adapt ``descriptor`` to the :class:`DenseDescriptor` protocol (see the module docstring).

    Raises:
        DTypeError: it is neither a module nor an object with the protocol.

    Example:
        >>> as_descriptor(SELCDescriptor()).descriptor_dim
        32
    """
    if isinstance(descriptor, DenseDescriptor):
        return descriptor
    if isinstance(descriptor, nn.Module):
        adapted = ModuleDescriptor(descriptor)
        _ = adapted.descriptor_dim  # a module that is no dense descriptor fails here, with a typed error
        return adapted
    raise DTypeError(
        "descriptor must be a torch.nn.Module mapping (M,C,P,P) patches to (M,D,P,P) maps, or an object with "
        f"in_channels, descriptor_dim, device, dtype and describe(patches); got {type(descriptor).__name__}"
    )


def onnx_installed() -> bool:
    """Whether the ``onnx`` extra (ONNX and ONNX Runtime) is installed."""
    return importlib.util.find_spec("onnxruntime") is not None and importlib.util.find_spec("onnx") is not None


def use_numba() -> bool:
    """Whether the ONNX Runtime backend runs the match, the peak search, the norm map of per-scale maps and the
    photometric step as numba's compiled loops, and whether patches of float32 CPU images are cut by numba's
    loops in inference (:mod:`kornia_selc._patches_kernel`, whatever the backend): numba is installed and
    ``$KORNIA_SELC_NUMBA`` is not ``0`` (set it to ``0`` to run them as exported graphs and tensor code).

    Example:
        >>> isinstance(use_numba(), bool)
        True
    """
    if os.environ.get(NUMBA_ENV, "").strip() == "0":
        return False
    return _numba_installed()


def runs_loops(descriptor: Optional[object]) -> bool:
    """Whether ``descriptor`` is a backend that runs numba's compiled loops (the ONNX Runtime backend where
    :func:`use_numba`): the tracker then runs its geometric check as one loop too
    (:class:`~kornia_selc.tracker.acceptance.LocalMotionCheck`).

    Example:
        >>> runs_loops(make_backend(torch.nn.Conv2d(1, 8, 3, padding=1), "eager"))
        False
    """
    return isinstance(getattr(descriptor, "run", None), _OnnxRun) and use_numba()


@functools.lru_cache(maxsize=1)
def _numba_installed() -> bool:
    return importlib.util.find_spec("numba") is not None


def default_backend(descriptor: Optional[object] = None) -> str:
    """What ``backend="auto"`` means for ``descriptor``: ``$KORNIA_SELC_BACKEND`` when set; else
    ``"onnxruntime"`` when the ``onnx`` extra is installed and the descriptor is a
    :class:`~kornia_selc.SELCDescriptor` on the CPU in float32 (``None``: such a one), the network whose whole
    graph (maps and norm map) is exported; else ``"eager"``.

    Example:
        >>> default_backend() in BACKENDS
        True
    """
    chosen = os.environ.get(BACKEND_ENV, "").strip().lower()
    if chosen:
        check_choice(chosen, BACKEND_ENV, BACKENDS[1:])
        return chosen
    from .descriptor import SELCDescriptor

    exportable = descriptor is None or (
        isinstance(descriptor, SELCDescriptor) and descriptor.device.type == "cpu" and descriptor.dtype == torch.float32
    )
    return "onnxruntime" if exportable and onnx_installed() else "eager"


class _SELCInference(nn.Module):
    """The per-scale maps of a :class:`~kornia_selc.SELCDescriptor` with the batch norms folded in."""

    def __init__(self, descriptor: nn.Module) -> None:
        super().__init__()
        net: Any = copy.deepcopy(descriptor).eval()
        for block in net.blocks:
            block.conv = fuse_conv_bn_eval(block.conv, block.norm)
            block.norm = nn.Identity()
        self.net = net
        self.in_channels = net.in_channels
        self.descriptor_dim = net.descriptor_dim
        with torch.no_grad():
            self.level_squared_norms = tuple(float(w) for w in net.scale_weights)

    def forward(self, patches: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return self.net.scale_maps(patches)


class _WithInverseNorm(nn.Module):
    """A per-scale descriptor module whose graph also computes the maps' norm map
    (:attr:`~kornia_selc.maps.MultiScaleMaps.inverse_norm`): a runtime that runs the whole graph saves the
    dozen small operations of the norm, which a small batch pays per call in eager mode."""

    def __init__(self, module: nn.Module) -> None:
        super().__init__()
        self.module = module
        norms: Sequence[Any] = module.level_squared_norms  # type: ignore[assignment]
        self.level_squared_norms = tuple(norms)

    def forward(self, patches: torch.Tensor) -> tuple[torch.Tensor, ...]:
        levels = tuple(self.module(patches))
        return (*levels, MultiScaleMaps(list(levels), squared_norms=self.level_squared_norms).inverse_norm)

    def maps(self, outputs: Sequence[torch.Tensor]) -> MultiScaleMaps:
        """The maps of the graph's ``outputs`` (the levels, then the inverse norm)."""
        *levels, inverse = outputs
        return MultiScaleMaps(levels, inverse_norm=inverse, squared_norms=self.level_squared_norms)


def _inference_module(descriptor: DenseDescriptor) -> Optional[nn.Module]:
    """The module a backend runs for ``descriptor``, or ``None`` when it is not a module."""
    from .descriptor import SELCDescriptor

    if isinstance(descriptor, SELCDescriptor):
        return _SELCInference(descriptor)
    if isinstance(descriptor, ModuleDescriptor):
        return descriptor.module
    return None


def _have_cxx_compiler() -> bool:
    return any(shutil.which(cc) for cc in (os.environ.get("CXX", ""), "g++", "c++", "clang++") if cc)


def compile_bucket(batch: int) -> int:
    """The batch size ``backend="compile"`` pads ``batch`` patches to: the next power of two from 128 to
    1024, then the next multiple of 1024. Few sizes, so few compiles (a tracker meets three or four, in its
    first frames); at most twice the work of the batch, and a small batch (re-detection) costs little.

    Example:
        >>> [compile_bucket(n) for n in (1, 128, 129, 500, 1024, 1025, 3000)]
        [128, 128, 256, 512, 1024, 2048, 3072]
    """
    if batch <= 128:
        return 128
    if batch <= 1024:
        return 1 << (batch - 1).bit_length()
    return -(-batch // 1024) * 1024


class _BucketedRun:
    """Runs a module compiled with static shapes on batches padded to :func:`compile_bucket` sizes.

    The padding rows are zeros and are cut from every output (the network treats each patch on its own: in
    eval mode no layer mixes the batch). A shape not seen before is compiled, and the compile is logged.
    """

    def __init__(self, module: nn.Module) -> None:
        self.module = module
        self.compiled = torch.compile(module, dynamic=False)
        self.shapes: set[tuple[Any, ...]] = set()
        self._lock = threading.Lock()

    def __call__(self, patches: torch.Tensor) -> Any:
        n = int(patches.shape[0])
        if n == 0:
            return self.module(patches)
        size = compile_bucket(n)
        if size > n:
            patches = torch.cat([patches, patches.new_zeros((size - n, *patches.shape[1:]))])
        key = (tuple(patches.shape), patches.dtype, patches.device)
        if key in self.shapes:
            out = self._run(patches)
        else:
            with self._lock:
                first = key not in self.shapes
                if first:
                    logger.info(
                        "compiling the descriptor with torch.compile for patch batches of shape %s (%s); "
                        "first use of this bucket, seconds to a minute",
                        tuple(patches.shape),
                        str(patches.dtype).replace("torch.", ""),
                    )
                t0 = time.perf_counter()
                out = self._run(patches)
                if first:
                    logger.info("compiled in %.1f s", time.perf_counter() - t0)
                    self.shapes.add(key)
        if isinstance(out, (tuple, list)):
            return tuple(t[:n] for t in out)
        return out[:n]

    def _run(self, patches: torch.Tensor) -> Any:
        # one entry per bucket and patch shape: more than torch's default of 8 recompilations of one function
        limit = max(64, 2 * len(self.shapes) + 8)
        with torch._dynamo.config.patch(recompile_limit=limit):
            return self.compiled(patches)


def _compiled(descriptor: DenseDescriptor) -> DenseDescriptor:
    module = _inference_module(descriptor)
    if module is None:
        raise DTypeError("backend='compile' needs a torch.nn.Module descriptor")
    if not _have_cxx_compiler():
        warnings.warn(
            "backend='compile' needs a C++ compiler (g++ or clang++) for torch.compile's CPU code; "
            "none was found, running eager instead",
            RuntimeWarning,
            stacklevel=3,
        )
        return ModuleDescriptor(module.eval())
    compiled = ModuleDescriptor(module.eval(), run=_BucketedRun(module))
    compiled._dim = descriptor.descriptor_dim  # known: no probe through the compiler
    return compiled


def cache_dir() -> Path:
    """The folder of the package's on-disk caches (the ONNX exports): ``$KORNIA_SELC_CACHE`` when set, else
    ``~/.cache/kornia_selc``. It is made when first written to.

    Example:
        >>> cache_dir().name in ("kornia_selc", Path(os.environ.get("KORNIA_SELC_CACHE", "x")).name)
        True
    """
    chosen = os.environ.get(CACHE_ENV, "").strip()
    return Path(chosen).expanduser() if chosen else Path.home() / ".cache" / "kornia_selc"


def _weights_digest(module: nn.Module) -> str:
    """A hash of what the exported graph depends on: the module's layers (its repr) and every tensor of its
    state, with names, shapes and dtypes."""
    digest = hashlib.sha256(f"{type(module).__module__}.{type(module).__qualname__}\n{module!r}".encode())
    for name, value in module.state_dict().items():
        if not isinstance(value, torch.Tensor):
            continue
        t = value.detach().to("cpu").contiguous()
        digest.update(f"{name}:{tuple(t.shape)}:{t.dtype}".encode())
        digest.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def _onnx_session(model: Any) -> Any:
    """An ONNX Runtime session of ``model`` (a path or the bytes) on the CPU, with torch's thread count; its idle
    workers sleep instead of spinning (a front end shares its CPU with other threads)."""
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = max(1, torch.get_num_threads())
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    source = str(model) if isinstance(model, Path) else model
    return onnxruntime.InferenceSession(source, options, providers=["CPUExecutionProvider"])


def _onnx_cache_path(kind: str, shape: str, signature: str) -> Path:
    """The cache file of an export: ``kind`` and ``shape`` name it, ``signature`` (everything the graph
    depends on, with the versions of the package, torch and onnx) is hashed into it."""
    import onnx

    from . import __version__

    text = f"{signature}|opset {ONNX_OPSET}|kornia_selc {__version__}|torch {torch.__version__}|onnx {onnx.__version__}"
    return cache_dir() / "onnx" / f"{kind}-{shape}-{hashlib.sha256(text.encode()).hexdigest()[:32]}.onnx"


def _export_onnx(module: nn.Module, args: tuple, names: list[str], dynamic: tuple, target: Any) -> None:
    """Export ``module`` on the example ``args`` (dynamic axes ``dynamic``) to ``target`` (a path or a buffer)."""
    # the exporter's notes (torchvision's operators not registered, attribute types defaulted): not the user's
    quiet = [logging.getLogger(name) for name in ("torch.onnx", "onnx_ir", "onnxscript")]
    levels = [log.level for log in quiet]
    for log in quiet:
        log.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")
            program = torch.onnx.export(
                module, args, None, input_names=names, dynamic_shapes=dynamic, opset_version=ONNX_OPSET, dynamo=True
            )
    finally:
        for log, level in zip(quiet, levels):
            log.setLevel(level)
    if program is None:
        raise SELCError("torch.onnx.export returned no ONNX program")
    import onnx

    proto = program.model_proto
    if isinstance(target, io.BytesIO):
        target.write(proto.SerializeToString())
    else:
        onnx.save_model(proto, str(target), save_as_external_data=False)


def _load_or_export(
    path: Path, what: str, detail: str, export: Callable[[Any], None], check: Callable[[Any], None]
) -> Any:
    """The session of the cached export at ``path``, or of a new export (``export(target)``), written there
    atomically and logged (``what`` is exported ``detail``); ``check(session)`` refuses a session that does
    not take the expected inputs."""

    def opened(model: Any) -> Any:
        session = _onnx_session(model)
        check(session)
        return session

    if path.is_file():
        try:
            session = opened(path)
        except Exception as exc:  # ONNX Runtime raises its own exception classes for an unreadable model
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            warnings.warn(
                f"the cached ONNX export {path} cannot be loaded ({reason[:200]}); exporting it again",
                RuntimeWarning,
                stacklevel=3,
            )
        else:
            logger.info("loaded the ONNX export of %s %s from the cache: %s", what, detail, path)
            return session
    logger.info("exporting %s to ONNX %s to %s (first use of this shape, seconds)", what, detail, path)
    t0 = time.perf_counter()
    try:
        atomic_write(path, export)
    except OSError as exc:  # no cache folder to write to: run this export without keeping it
        warnings.warn(
            f"cannot write the ONNX cache file {path} ({exc}); the export is not kept", RuntimeWarning, stacklevel=3
        )
        data = io.BytesIO()
        export(data)
        logger.info("exported in %.1f s", time.perf_counter() - t0)
        return opened(data.getvalue())
    logger.info("exported in %.1f s", time.perf_counter() - t0)
    return opened(path)


class _MatchGraph(nn.Module):
    """:func:`~kornia_selc.matching.match_maps` with the mutual check, as a graph to export: two sets of
    per-scale maps with the known norms ``known`` (their levels and norm maps) and the source points in, the
    match out. The peak and refinement settings of ``config`` are constants of the graph."""

    def __init__(self, known: tuple[Any, ...], config: Any) -> None:
        super().__init__()
        self.known = known
        self.config = config

    def forward(
        self,
        levels0: list[torch.Tensor],
        inverse0: torch.Tensor,
        levels1: list[torch.Tensor],
        inverse1: torch.Tensor,
        points0: torch.Tensor,
    ) -> tuple[torch.Tensor, ...]:
        from .matching import match_maps

        maps0 = MultiScaleMaps._of(levels0, inverse0, self.known)
        maps1 = MultiScaleMaps._of(levels1, inverse1, self.known)
        with checks(False):
            out = match_maps(maps0, points0, maps1, self.config, mutual=True)
        return out["points1"], out["confidence"], out["margin"], out["points0_back"]


class _PeakGraph(nn.Module):
    """:func:`~kornia_selc.matching.match_descriptors` as a graph to export: one descriptor per map and the
    maps (levels and norm map) in, the peak out (see :class:`_MatchGraph`)."""

    def __init__(self, known: tuple[Any, ...], config: Any) -> None:
        super().__init__()
        self.known = known
        self.config = config

    def forward(
        self, descriptors: torch.Tensor, levels: list[torch.Tensor], inverse: torch.Tensor
    ) -> tuple[torch.Tensor, ...]:
        from .matching import match_descriptors

        with checks(False):
            out = match_descriptors(descriptors, MultiScaleMaps._of(levels, inverse, self.known), self.config)
        return out["points1"], out["confidence"], out["margin"]


def _source_digest(modules: Sequence[Any]) -> str:
    """A hash of the source files of ``modules``: an export of other code is not reused."""
    digest = hashlib.sha256()
    for module in modules:
        digest.update(Path(str(module.__file__)).read_bytes())
    return digest.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def _match_code() -> str:
    """The :func:`_source_digest` of the modules the match, peak and photometric graphs run."""
    from . import frames, maps, matching, patches, photometric, refine

    return _source_digest((frames, maps, matching, patches, photometric, refine))


@functools.lru_cache(maxsize=1)
def _descriptor_code() -> str:
    """The :func:`_source_digest` of the modules a :class:`~kornia_selc.SELCDescriptor`'s export runs (its
    layers, the folded batch norms and the norm map)."""
    from . import descriptor, maps

    return _source_digest((descriptor, maps, sys.modules[__name__]))


def _graph_takes(*tensors: torch.Tensor) -> bool:
    """Whether an exported graph (float32, run by ONNX Runtime on the CPU) can take ``tensors``: float32 on the
    CPU, none with a gradient to keep."""
    return all(not t.requires_grad and t.device.type == "cpu" and t.dtype == torch.float32 for t in tensors)


#: What the log calls each kind of exported graph.
_GRAPH_NAMES = {"match": "the match", "peak": "the peak search", "photometric": "the photometric step"}


class _PhotometricGraph(nn.Module):
    """:func:`~kornia_selc.photometric.photometric_refine` as a graph to export: a gray image, points and their
    templates in; its iterations, smallest NCC and largest shift are constants of the graph."""

    def __init__(self, iterations: int, min_ncc: float, max_shift: float) -> None:
        super().__init__()
        self.iterations, self.min_ncc, self.max_shift = iterations, min_ncc, max_shift

    def forward(self, gray: torch.Tensor, points: torch.Tensor, template: torch.Tensor) -> tuple[torch.Tensor, ...]:
        from .photometric import photometric_refine

        with checks(False):
            out = photometric_refine(gray, points, template, self.iterations, self.min_ncc, self.max_shift)
        return out["points"], out["ncc"], out["accepted"]


#: The settings of :class:`~kornia_selc.config.MatchConfig` that the match and peak graphs hold as constants.
_MATCH_SETTINGS = ("subpixel", "refine_window", "temperature", "nms_radius")


class _OnnxRun:
    """Runs an exported module in ONNX Runtime; one export and session per patch size, cached on disk. It
    also runs the match of its maps (:meth:`match`), their peak search (:meth:`locate`) and the photometric step
    (:meth:`refine_photometric`): as numba's loops where :func:`use_numba` (and the norm map of per-scale maps,
    which the export then leaves out), else as exported graphs, one per map layout and peak settings, or per
    window and step settings."""

    def __init__(self, module: nn.Module, in_channels: int) -> None:
        if not onnx_installed():
            raise BackendUnavailableError("backend='onnxruntime' needs ONNX Runtime: pip install kornia-selc[onnx]")
        self.module = module
        #: the graph that is exported: with the norm map when the maps are per scale with known norms
        self.graph: nn.Module = _WithInverseNorm(module) if hasattr(module, "level_squared_norms") else module
        self.in_channels = in_channels
        self._sessions: dict[Any, Any] = {}
        self._lock = threading.Lock()
        self._digest: Optional[str] = None

    def _exported(self) -> nn.Module:
        """The graph exported for the patches: the levels alone where numba's loop makes the norm map
        (:func:`use_numba`; a few hundred small nodes of the graph otherwise), else :attr:`graph`."""
        return self.module if isinstance(self.graph, _WithInverseNorm) and use_numba() else self.graph

    def _session(self, height: int, width: int, graph: nn.Module) -> Any:
        key = (height, width, type(graph).__name__)
        with self._lock:
            if key not in self._sessions:
                self._sessions[key] = _load_or_export(
                    self.cache_path(height, width, graph),
                    "the descriptor",
                    f"for (B,{self.in_channels},{height},{width}) patches",
                    lambda target: self._export(target, height, width, graph),
                    lambda session: self._check(session, height, width, graph),
                )
            return self._sessions[key]

    def cache_path(self, height: int, width: int, graph: Optional[nn.Module] = None) -> Path:
        """The cache file of the export of ``graph`` (default: the one this process exports) for ``(height,
        width)`` patches."""
        if self._digest is None:
            self._digest = _weights_digest(self.module)
        kind = type(self._exported() if graph is None else graph).__name__
        signature = f"{self._digest}|patches (B,{self.in_channels},{height},{width}) float32|graph {kind}"
        if isinstance(self.module, _SELCInference):
            signature += f"|code {_descriptor_code()}"
        return _onnx_cache_path("descriptor", f"{self.in_channels}x{height}x{width}", signature)

    def _export(self, target: Any, height: int, width: int, graph: nn.Module) -> None:
        example = torch.zeros(2, self.in_channels, height, width)
        module = copy.deepcopy(graph).to("cpu", torch.float32).eval()
        _export_onnx(module, (example,), ["patches"], ({0: torch.export.Dim("batch", min=1)},), target)

    def _check(self, session: Any, height: int, width: int, graph: nn.Module) -> None:
        inputs = [(i.name, list(i.shape[1:])) for i in session.get_inputs()]
        if inputs != [("patches", [self.in_channels, height, width])]:
            raise ShapeError(f"the model takes {inputs}, not (B,{self.in_channels},{height},{width}) patches")
        if isinstance(self.graph, _WithInverseNorm):  # the levels, and the norm map where the graph makes it
            wanted = len(self.graph.level_squared_norms) + int(graph is self.graph)
            if len(session.get_outputs()) != wanted:
                raise ShapeError(f"the model gives {len(session.get_outputs())} outputs, not {wanted}")

    def __call__(self, patches: torch.Tensor) -> Any:
        if patches.shape[0] == 0:
            with torch.inference_mode():
                out = self.module(patches)
            return tuple(out) if isinstance(out, (tuple, list)) else (out,)
        graph = self._exported()
        session = self._session(int(patches.shape[-2]), int(patches.shape[-1]), graph)
        feed = {"patches": patches.detach().to("cpu", torch.float32).contiguous().numpy()}
        outputs = tuple(torch.from_numpy(o) for o in session.run(None, feed))
        if not isinstance(self.graph, _WithInverseNorm):
            return tuple(o.to(patches.device, patches.dtype) for o in outputs)
        if graph is not self.graph:  # the levels alone: the norm map from numba's loop
            from ._maps_kernel import inverse_norm

            outputs = (*outputs, inverse_norm(outputs, self.graph.level_squared_norms))
        return self.graph.maps([o.to(patches.device, patches.dtype) for o in outputs])

    def match(
        self, maps0: DescriptorMaps, points0: torch.Tensor, maps1: DescriptorMaps, config: Any, mutual: bool
    ) -> Optional[dict[str, torch.Tensor]]:
        """:func:`~kornia_selc.matching.match_maps` of ``maps0`` and ``maps1`` in one call (numba's loop or an
        ONNX Runtime graph): its ``points1``, ``confidence``, ``margin`` and, with ``mutual``, ``points0_back``
        (not the similarity maps). ``None`` where neither applies (:meth:`_layout`): the caller matches them
        itself."""
        layout = self._layout(maps0, points0)
        if layout is None or self._layout(maps1, points0) != layout or tuple(points0.shape) != (maps0.num, 2):
            return None  # other arguments go to torch, whose checks name what is wrong
        inputs = ([*maps0.levels], maps0.inverse_norm, [*maps1.levels], maps1.inverse_norm, points0)  # type: ignore[attr-defined]
        if use_numba():
            from ._maps_kernel import match_maps

            points1, confidence, margin, back = match_maps(*inputs, config, mutual)
        else:
            points1, confidence, margin, back = self._run_maps_graph("match", _MatchGraph, layout, config, inputs)
        out = {"points1": points1, "confidence": confidence, "margin": margin}
        if mutual:
            out["points0_back"] = back
        return out

    def locate(self, descriptors: torch.Tensor, maps: DescriptorMaps, config: Any) -> Optional[dict[str, torch.Tensor]]:
        """:func:`~kornia_selc.matching.match_descriptors` of one descriptor per map in one call (numba's loop
        or an ONNX Runtime graph): its ``points1``, ``confidence`` and ``margin`` (not the similarity maps);
        ``None`` where neither applies."""
        layout = self._layout(maps, descriptors)
        if layout is None or descriptors.shape != (maps.num, maps.dim):
            return None
        inputs = (descriptors, [*maps.levels], maps.inverse_norm)  # type: ignore[attr-defined]
        if use_numba():
            from ._maps_kernel import locate_maps

            points1, confidence, margin = locate_maps(*inputs, config)
        else:
            points1, confidence, margin = self._run_maps_graph("peak", _PeakGraph, layout, config, inputs)
        return {"points1": points1, "confidence": confidence, "margin": margin}

    @staticmethod
    def _layout(maps: DescriptorMaps, other: torch.Tensor) -> Optional[tuple[Any, ...]]:
        """The layout of ``maps`` that a graph is exported for (each level's ``(D,h,w)`` and the known norms),
        or ``None`` where no graph applies: maps that are not per scale with known norms, no maps, or tensors
        (``other`` too) not float32 on the CPU or with a gradient to keep."""
        if not isinstance(maps, MultiScaleMaps) or maps.num == 0 or other.shape[0] != maps.num:
            return None
        known = maps._known  # noqa: SLF001
        if any(k is None for k in known):
            return None
        if not _graph_takes(*maps.levels, maps.inverse_norm, other):
            return None
        return (tuple(tuple(t.shape[1:]) for t in maps.levels), tuple(float(k) for k in known))  # type: ignore[arg-type]

    def refine_photometric(
        self,
        image: torch.Tensor,
        points: torch.Tensor,
        template: torch.Tensor,
        iterations: int,
        min_ncc: float,
        max_shift: float,
    ) -> Optional[dict[str, torch.Tensor]]:
        """:func:`~kornia_selc.photometric.photometric_refine` of one image's points in one call: numba's
        compiled loop where :func:`use_numba`, else ONNX Runtime (one graph per window and settings, for every
        image size); ``None`` where it does not apply (a batch of several images, no points, tensors not float32
        on the CPU or with a gradient to keep)."""
        from .frames import to_channels

        if image.dim() != 4 or image.shape[0] != 1 or points.dim() != 3 or points.shape[0] != 1 or points.shape[1] == 0:
            return None
        if template.dim() != 4 or template.shape[:2] != points.shape[:2]:
            return None
        gray = to_channels(image, 1)
        if not _graph_takes(gray, points, template):
            return None
        settings = (int(iterations), float(min_ncc), float(max_shift))
        if use_numba():
            from ._photometric_kernel import refine_photometric

            arrays = (gray[0, 0].numpy(), points[0].numpy(), template[0].numpy())
            refined, ncc, accepted = (torch.from_numpy(a)[None] for a in refine_photometric(*arrays, *settings))
            return {"points": refined, "ncc": ncc, "accepted": accepted}
        side = int(template.shape[-1])
        refined, ncc, accepted = self._run_graph(
            ("photometric", side, settings),
            lambda: (
                f"window{side}",
                f"photometric|image (1,1,H,W) float32|window {side}|settings {settings!r}|code {_match_code()}",
            ),
            lambda: _PhotometricGraph(*settings),
            (gray, points, template),
            ({2: "height", 3: "width"}, {1: "points"}, {1: "points"}),
        )
        return {"points": refined, "ncc": ncc, "accepted": accepted}

    def _run_maps_graph(
        self, kind: str, graph: Callable[..., nn.Module], layout: tuple[Any, ...], config: Any, inputs: tuple
    ) -> tuple[torch.Tensor, ...]:
        """Run the ``kind`` graph of maps (``graph(known, config)``) of ``layout`` and ``config``'s peak settings
        on ``inputs`` (tensors and lists of them, batch first)."""
        levels, known = layout
        settings = tuple(getattr(config, name) for name in _MATCH_SETTINGS)
        return self._run_graph(
            (kind, layout, settings),
            lambda: (
                "_".join("x".join(str(d) for d in level) for level in levels),
                f"{kind}|levels {levels} float32|known {known!r}|settings {settings!r}|code {_match_code()}",
            ),
            lambda: graph(known, config),
            inputs,
            tuple({0: "batch"} for _ in inputs),
        )

    def _run_graph(
        self,
        key: tuple[Any, ...],
        naming: Callable[[], tuple[str, str]],
        make: Callable[[], nn.Module],
        inputs: tuple,
        axes: tuple[dict[int, str], ...],
    ) -> tuple[torch.Tensor, ...]:
        """Run the graph ``make()`` on ``inputs`` (tensors and lists of tensors), its session found by ``key``;
        on first use it is exported with the axes ``axes[i]`` of input ``i`` dynamic (axis -> name; one name is
        one size across the inputs) and cached on disk under ``key[0]``, the shape and the hash of the signature
        that ``naming()`` gives (everything the graph depends on; made only then)."""
        kind = str(key[0])
        flat = [t for item in inputs for t in (item if isinstance(item, list) else [item])]
        names = [f"input{i}" for i in range(len(flat))]
        with self._lock:
            if key not in self._sessions:

                def export(target: Any) -> None:
                    dims = {n: torch.export.Dim(n, min=1) for a in axes for n in a.values()}

                    def grown(t: torch.Tensor, dynamic: dict[int, str]) -> torch.Tensor:
                        t = t.detach().clone()
                        for axis in dynamic:  # a size of 1 would be fixed in the graph: 3 copies instead
                            if t.shape[axis] == 1:
                                t = t.expand(*t.shape[:axis], 3, *t.shape[axis + 1 :]).contiguous()
                        return t

                    def spec(a: dict[int, str]) -> Optional[dict[int, Any]]:
                        return {axis: dims[n] for axis, n in a.items()} or None

                    dynamic = tuple(
                        [spec(a)] * len(item) if isinstance(item, list) else spec(a) for item, a in zip(inputs, axes)
                    )
                    with torch.inference_mode(False):  # an export traces outside inference mode, on ordinary tensors
                        example = tuple(
                            [grown(t, a) for t in item] if isinstance(item, list) else grown(item, a)
                            for item, a in zip(inputs, axes)
                        )
                        _export_onnx(make().eval(), example, names, dynamic, target)

                def check(session: Any) -> None:
                    got = [i.name for i in session.get_inputs()]
                    if got != names:
                        raise ShapeError(f"the {kind} model takes {got}, not {names}")

                shape, signature = naming()
                self._sessions[key] = _load_or_export(
                    _onnx_cache_path(kind, shape, signature),
                    _GRAPH_NAMES.get(kind, kind),
                    f"for {shape}",
                    export,
                    check,
                )
            session = self._sessions[key]
        feed = {name: t.detach().contiguous().numpy() for name, t in zip(names, flat)}
        return tuple(torch.from_numpy(o) for o in session.run(None, feed))


def _onnx(descriptor: DenseDescriptor) -> DenseDescriptor:
    module = _inference_module(descriptor)
    if module is None:
        raise DTypeError("backend='onnxruntime' needs a torch.nn.Module descriptor")
    return ModuleDescriptor(module, run=_OnnxRun(module.eval(), descriptor.in_channels))


def make_backend(descriptor: object, backend: str = "auto") -> DenseDescriptor:
    """Wrap ``descriptor`` to run on ``backend`` (``"auto"``, ``"eager"``, ``"compile"``, ``"onnxruntime"``).

    Raises:
        BackendUnavailableError: ``"onnxruntime"`` without the ``onnx`` extra installed.
        ValueRangeError: an unknown backend name.

    Example:
        >>> desc = make_backend(SELCDescriptor(), "eager")
        >>> type(desc.describe(torch.rand(3, 1, 16, 16))).__name__
        'MultiScaleMaps'
    """
    check_choice(backend, "backend", BACKENDS)
    chosen = default_backend(descriptor) if backend == "auto" else backend
    base = as_descriptor(descriptor)
    if chosen == "compile":
        return _compiled(base)
    if chosen == "onnxruntime":
        return _onnx(base)
    module = _inference_module(base)
    return ModuleDescriptor(module.eval()) if module is not None else base


def _resolve_descriptor(
    descriptor: Optional[object], pretrained: bool = True, backend: Optional[str] = None
) -> tuple[object, DenseDescriptor]:
    """The descriptor a matcher or tracker is given, and how it runs: what every constructor does with them.

    Args:
        descriptor: the descriptor, or ``None`` for :class:`~kornia_selc.SELCDescriptor` with the packaged
            weights (:meth:`~kornia_selc.SELCDescriptor.from_pretrained`), random weights with
            ``pretrained=False``.
        pretrained: whether the default descriptor loads the packaged weights (read only for ``None``).
        backend: ``None`` runs the descriptor as given (:func:`as_descriptor`); a name picks a backend
            (:func:`make_backend`).

    Returns:
        the descriptor (the one given, or the default one made) and its runnable form.

    Example:
        >>> module, run = _resolve_descriptor(None, pretrained=False, backend="eager")
        >>> type(module).__name__, type(run).__name__
        ('SELCDescriptor', 'ModuleDescriptor')
    """
    if descriptor is None:
        from .descriptor import SELCDescriptor

        descriptor = SELCDescriptor.from_pretrained() if check_bool(pretrained, "pretrained") else SELCDescriptor()
    run = as_descriptor(descriptor) if backend is None else make_backend(descriptor, backend)
    return descriptor, run
