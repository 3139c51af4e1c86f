"""Efficiency in the form of the paper's Table II: parameters, GFLOPs, CPU ms and FPS per resolution.

What is measured, per resolution (480p, 720p, 1080p, 2K) on one pair of frames (a photo resized to the
resolution and its copy shifted by a few pixels) and ``num_keypoints`` FAST keypoints of the first frame:

- **SELC single patch**: :func:`~kornia_selc.local_match` with one level whose patch grows with the
  resolution as in the paper (32, 64, 128, 256 px); **SELC pyramid**: a coarse level of that window
  resampled to 32x32, then a fine 32x32 level at full resolution. End to end = patch extraction, the
  network on the patches of both frames, similarity, peak, soft-argmax refinement and the mutual check, from
  the frames and keypoints to the matched positions; *network* = the time spent inside the descriptor's
  forward during those same runs.
  Keypoints go through in chunks of about :math:`2^{21}` patch pixels so that 256x256 patches fit in memory.
- **OpenCV LK**: ``cv2.calcOpticalFlowPyrLK`` (21x21 window, 3 levels) one way, and bidirectional
  (:func:`~kornia_selc.supervision.bidirectional_lk`, the evaluation's baseline), from the same tensors.
- **XFeat** (:class:`kornia.feature.XFeat`, *randomly initialised*: cost only, nothing is downloaded):
  ``detectAndCompute`` on the second frame (``top_k = num_keypoints``) plus mutual nearest neighbour matching
  with the first frame's descriptors; *network* = its backbone alone. Its parameters are those
  ``detectAndCompute`` uses (kornia's module also holds the fine matcher of XFeat*, 0.89M, left out).

FLOPs are counted by :class:`torch.utils.flop_counter.FlopCounterMode` (convolutions, matrix products and
einsums; element-wise operations, pooling and interpolation are not counted). For SELC they are counted on 16
keypoints and scaled to ``num_keypoints``: every keypoint runs the same operations, so the count is linear in
the number of keypoints. Times are the median over the timed runs after one warm-up run; a run stops repeating
once ``time_budget`` seconds are spent on one entry (at least one timed run); the minimum is recorded too.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from typing import Any, Callable, Optional, Sequence

import cv2
import numpy as np
import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from .._checks import check_positive
from ..backends import DenseDescriptor, make_backend
from ..config import MatchConfig
from ..detection import detect_fast
from ..errors import ValueRangeError
from ..maps import DescriptorMaps
from ..pyramid import SearchPyramid, build_pyramid
from ..supervision import bidirectional_lk
from .hpatches import describe_descriptor
from .methods import SELCMethod

__all__ = [
    "EFFICIENCY_METHODS",
    "PAPER_PATCH_SIZES",
    "RESOLUTIONS",
    "benchmark_efficiency",
    "count_flops",
    "count_parameters",
    "cpu_name",
    "make_benchmark_pair",
]

#: Frame sizes ``(height, width)`` of the benchmark.
RESOLUTIONS: dict[str, tuple[int, int]] = {
    "480p": (480, 640),
    "720p": (720, 1280),
    "1080p": (1080, 1920),
    "2K": (1440, 2560),
}

#: Single-patch side (and pyramid window) per resolution, as in the paper (Sec. VI-D).
PAPER_PATCH_SIZES: dict[str, int] = {"480p": 32, "720p": 64, "1080p": 128, "2K": 256}

#: Entries :func:`benchmark_efficiency` can run.
EFFICIENCY_METHODS: tuple[str, ...] = ("selc-single", "selc-pyramid", "lk", "lk-bidirectional", "xfeat")


def count_parameters(module: nn.Module) -> int:
    """Number of parameters (trainable or not) of a module.

    Example:
        >>> count_parameters(SELCDescriptor())
        4256
    """
    return sum(p.numel() for p in module.parameters())


def count_flops(fn: Callable[[], Any]) -> int:
    """FLOPs of one call of ``fn`` counted by :class:`~torch.utils.flop_counter.FlopCounterMode`.

    Example:
        >>> count_flops(lambda: torch.ones(2, 3) @ torch.ones(3, 4))
        48
    """
    with torch.inference_mode(), FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops())


def cpu_name() -> str:
    """The CPU model (``lscpu``'s "Model name", from ``/proc/cpuinfo``), or the platform's description."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def make_benchmark_pair(
    height: int, width: int, shift: tuple[float, float] = (3.3, -2.1), photo: str = "astronaut"
) -> tuple[torch.Tensor, torch.Tensor]:
    """Two grayscale frames ``(1,1,H,W)`` in [0, 1]: a scikit-image photo resized to ``height x width`` and
    the same frame shifted by ``shift`` pixels (x, y) with bilinear interpolation.

    Example:
        >>> frame0, frame1 = make_benchmark_pair(48, 64)
        >>> frame0.shape, frame1.shape
        (torch.Size([1, 1, 48, 64]), torch.Size([1, 1, 48, 64]))
    """
    from ..data.photos import load_photo

    check_positive(height, "height", integer=True)
    check_positive(width, "width", integer=True)
    image = cv2.resize(load_photo(photo), (width, height), interpolation=cv2.INTER_AREA)
    matrix = np.array([[1.0, 0.0, shift[0]], [0.0, 1.0, shift[1]]], dtype=np.float64)
    moved = cv2.warpAffine(image, matrix, (width, height), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return torch.from_numpy(image)[None, None].clone(), torch.from_numpy(moved)[None, None].clone()


def _keypoints(frame: torch.Tensor, num: int, seed: int = 0) -> torch.Tensor:
    """``num`` FAST keypoints (NMS, strongest first), topped up with random points if FAST finds fewer."""
    kps, _ = detect_fast(frame[0], max_points=num, min_distance=10.0, threshold=20)
    if kps.shape[0] < num:
        gen = torch.Generator().manual_seed(seed)
        h, w = frame.shape[-2:]
        extra = torch.rand(num - kps.shape[0], 2, generator=gen) * torch.tensor([w - 1.0, h - 1.0])
        kps = torch.cat([kps, extra.round()])
    return kps[None]


def _xfeat_parameters(model: nn.Module) -> int:
    """XFeat's parameters that ``detectAndCompute`` uses: backbone and heads, without the fine matcher."""
    fine = getattr(getattr(model, "net", None), "fine_matcher", None)
    return count_parameters(model) - (count_parameters(fine) if isinstance(fine, nn.Module) else 0)


class TimedDescriptor:
    """A :class:`~kornia_selc.backends.DenseDescriptor` that adds the seconds spent describing to ``seconds``.

    Example:
        >>> timed = TimedDescriptor(make_backend(SELCDescriptor(), "eager"))
        >>> _ = timed.describe(torch.rand(4, 1, 16, 16))
        >>> timed.seconds > 0, timed.patches
        (True, 4)
    """

    def __init__(self, descriptor: DenseDescriptor) -> None:
        self.inner = descriptor
        self.in_channels = descriptor.in_channels
        self.descriptor_dim = descriptor.descriptor_dim
        self.device, self.dtype = descriptor.device, descriptor.dtype
        self.seconds = 0.0
        self.patches = 0

    def describe(self, patches: torch.Tensor) -> DescriptorMaps:
        start = time.perf_counter()
        out = self.inner.describe(patches)
        self.seconds += time.perf_counter() - start
        self.patches += int(patches.shape[0])
        return out


def _time(
    fn: Callable[[], Any], repetitions: int, budget: float, inner: Optional[TimedDescriptor] = None
) -> dict[str, Any]:
    """Median and minimum ms of ``fn`` (and the median time spent in ``inner``) over up to ``repetitions``
    runs, stopping once ``budget`` seconds are spent."""
    totals: list[float] = []
    inners: list[float] = []
    spent = 0.0
    with torch.inference_mode():
        for _ in range(repetitions):
            if inner is not None:
                inner.seconds = 0.0
            start = time.perf_counter()
            fn()
            elapsed = time.perf_counter() - start
            totals.append(1000.0 * elapsed)
            if inner is not None:
                inners.append(1000.0 * inner.seconds)
            spent += elapsed
            if spent >= budget:
                break
    ms = statistics.median(totals)
    return {
        "ms": ms,
        "min_ms": min(totals),
        "fps": 1000.0 / ms if ms > 0 else float("inf"),
        "network_ms": statistics.median(inners) if inners else None,
        "runs": len(totals),
    }


def _gflops(flops: Optional[float]) -> Optional[float]:
    return None if flops is None else flops / 1e9


def _bench_selc(
    descriptor: nn.Module,
    frames: tuple[torch.Tensor, torch.Tensor],
    keypoints: torch.Tensor,
    patch_size: int,
    window_size: Optional[int],
    repetitions: int,
    budget: float,
) -> dict[str, Any]:
    timed = TimedDescriptor(make_backend(descriptor, "eager"))
    levels = 1 if window_size is None or window_size <= patch_size else 2
    config = MatchConfig(patch_size=patch_size, levels=levels, window_size=window_size if levels > 1 else None)
    method = SELCMethod(timed, config)
    frame0, frame1 = frames
    n = keypoints.shape[1]
    sub = keypoints[:, : min(n, 16)]
    per_point = n / max(sub.shape[1], 1)
    flops = count_flops(lambda: method(frame0, frame1, sub)) * per_point
    pyramid = build_pyramid((int(frame0.shape[-2]), int(frame0.shape[-1])), config)
    net_flops = count_flops(lambda: _network_only(timed, frame0, sub, pyramid)) * per_point
    with torch.inference_mode():  # warm-up: one chunk
        method(frame0, frame1, keypoints[:, : method._chunk()])
    cell = _time(lambda: method(frame0, frame1, keypoints), repetitions, budget, timed)
    cell.update(
        gflops=_gflops(flops),
        network_gflops=_gflops(net_flops),
        patch_size=patch_size,
        window_size=window_size if levels > 1 else None,
    )
    return cell


def _network_only(
    descriptor: DenseDescriptor, frame: torch.Tensor, keypoints: torch.Tensor, pyramid: SearchPyramid
) -> None:
    """The descriptor on the patches one pair needs (both frames: counted twice the patches of one)."""
    for level in pyramid.levels:
        patches = level.extract(frame, keypoints).flatten(0, 1)
        descriptor.describe(torch.cat([patches, patches]))


def _bench_lk(
    frames: tuple[torch.Tensor, torch.Tensor],
    keypoints: torch.Tensor,
    bidirectional: bool,
    repetitions: int,
    budget: float,
) -> dict[str, Any]:
    frame0, frame1 = frames
    if bidirectional:

        def run() -> Any:
            return bidirectional_lk(frame0, frame1, keypoints, win_size=21, levels=3, fb_threshold=1.0)

    else:
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)

        def run() -> Any:
            g0 = np.clip(np.rint(frame0[0, 0].numpy() * 255.0), 0, 255).astype(np.uint8)
            g1 = np.clip(np.rint(frame1[0, 0].numpy() * 255.0), 0, 255).astype(np.uint8)
            pts = keypoints[0].numpy().astype(np.float32).reshape(-1, 1, 2)
            return cv2.calcOpticalFlowPyrLK(g0, g1, pts, None, winSize=(21, 21), maxLevel=2, criteria=criteria)

    run()
    cell = _time(run, repetitions, budget)
    cell.update(gflops=None, network_gflops=None)
    return cell


def _bench_xfeat(
    model: nn.Module, frames: tuple[torch.Tensor, torch.Tensor], num: int, repetitions: int, budget: float
) -> dict[str, Any]:
    import kornia.feature

    frame0, frame1 = frames
    with torch.inference_mode():
        desc0 = model.detectAndCompute(frame0, top_k=num)[0]["descriptors"]  # type: ignore[operator]

    def run() -> Any:
        out = model.detectAndCompute(frame1, top_k=num)[0]  # type: ignore[operator]
        return kornia.feature.match_mnn(desc0, out["descriptors"])

    x, _, _ = model._preprocess_tensor(frame1)  # type: ignore[operator]
    flops = count_flops(run)
    net_flops = count_flops(lambda: model.net(x))  # type: ignore[operator]
    with torch.inference_mode():
        run()
        model.net(x)  # type: ignore[operator]
    cell = _time(run, repetitions, budget)
    net = _time(lambda: model.net(x), repetitions, budget)  # type: ignore[operator]
    cell.update(gflops=_gflops(flops), network_gflops=_gflops(net_flops), network_ms=net["ms"])
    return cell


def benchmark_efficiency(
    descriptor: Optional[nn.Module] = None,
    resolutions: Sequence[str] = tuple(RESOLUTIONS),
    methods: Sequence[str] = EFFICIENCY_METHODS,
    num_keypoints: int = 500,
    repetitions: int = 5,
    time_budget: float = 10.0,
    patch_sizes: Optional[dict[str, int]] = None,
    pyramid_patch_size: int = 32,
    descriptor_source: Optional[str] = None,
    progress: Optional[Callable[[str], None]] = None,
) -> dict[str, Any]:
    """Measure parameters, GFLOPs, CPU ms and FPS of SELC (single patch and pyramid), OpenCV LK and XFeat.

    Runs on the CPU with the current thread settings (``torch.get_num_threads()``, ``cv2.getNumThreads()``:
    both are recorded); see the module notes for exactly what each entry times.

    Args:
        descriptor: the SELC descriptor (default :meth:`~kornia_selc.SELCDescriptor.from_pretrained`);
            its cost does not depend on its weights.
        resolutions: keys of :data:`RESOLUTIONS`.
        methods: entries of :data:`EFFICIENCY_METHODS`.
        num_keypoints: keypoints per frame.
        repetitions: most timed runs per entry.
        time_budget: seconds after which an entry stops repeating.
        patch_sizes: single-patch side / pyramid window per resolution (default :data:`PAPER_PATCH_SIZES`).
        pyramid_patch_size: patch side of both pyramid levels.
        descriptor_source: how the descriptor was obtained, for the report.
        progress: called with a short message after each entry.

    Returns:
        dict with ``benchmark``, ``machine`` (CPU, cores, threads, load), ``settings``, ``descriptor``,
        ``resolutions``, and ``methods``: name -> ``label``, ``params`` and ``per_resolution``: resolution ->
        ``ms`` (end to end, median), ``min_ms``, ``fps`` (from the median), ``network_ms``, ``gflops``,
        ``network_gflops`` and ``runs``.

    Example:
        >>> res = benchmark_efficiency(SELCDescriptor(), resolutions=["480p"], methods=["selc-single", "lk"],
        ...                            num_keypoints=8, repetitions=1)
        >>> sorted(res["methods"]), res["methods"]["selc-single"]["params"]
        (['lk', 'selc-single'], 4256)
    """
    unknown = [r for r in resolutions if r not in RESOLUTIONS]
    if unknown:
        raise ValueRangeError(f"unknown resolution(s) {unknown}; choose from {tuple(RESOLUTIONS)}")
    bad = [m for m in methods if m not in EFFICIENCY_METHODS]
    if bad:
        raise ValueRangeError(f"unknown method(s) {bad}; choose from {EFFICIENCY_METHODS}")
    check_positive(num_keypoints, "num_keypoints", integer=True)
    check_positive(repetitions, "repetitions", integer=True)
    check_positive(time_budget, "time_budget")
    sizes = dict(PAPER_PATCH_SIZES if patch_sizes is None else patch_sizes)
    missing = [r for r in resolutions if r not in sizes]
    if missing:
        raise ValueRangeError(f"patch_sizes has no entry for {missing}")
    if descriptor is None and any(m.startswith("selc") for m in methods):
        from ..descriptor import SELCDescriptor

        descriptor = SELCDescriptor.from_pretrained()
        descriptor_source = descriptor_source or "shipped weights (from_pretrained)"
    if descriptor is not None:
        descriptor = descriptor.eval()

    xfeat: Optional[nn.Module] = None
    if "xfeat" in methods:
        import kornia.feature

        xfeat = kornia.feature.XFeat(top_k=num_keypoints).eval()  # random weights: nothing downloaded
    labels = {
        "selc-single": "SELC single patch",
        "selc-pyramid": f"SELC pyramid ({pyramid_patch_size}x{pyramid_patch_size} x 2 levels)",
        "lk": "OpenCV LK (one way)",
        "lk-bidirectional": "OpenCV LK (bidirectional)",
        "xfeat": "XFeat (random init, cost only)",
    }
    params = {
        "selc-single": count_parameters(descriptor) if descriptor is not None else 0,
        "selc-pyramid": count_parameters(descriptor) if descriptor is not None else 0,
        "lk": 0,
        "lk-bidirectional": 0,
        "xfeat": _xfeat_parameters(xfeat) if xfeat is not None else 0,
    }
    table: dict[str, dict[str, Any]] = {
        m: {"label": labels[m], "params": params[m], "per_resolution": {}} for m in methods
    }
    for res in resolutions:
        h, w = RESOLUTIONS[res]
        frames = make_benchmark_pair(h, w)
        keypoints = _keypoints(frames[0], num_keypoints)
        for m in methods:
            if m == "selc-single":
                cell = _bench_selc(
                    descriptor,  # type: ignore[arg-type]
                    frames,
                    keypoints,
                    sizes[res],
                    None,
                    repetitions,
                    time_budget,
                )
            elif m == "selc-pyramid":
                cell = _bench_selc(
                    descriptor,  # type: ignore[arg-type]
                    frames,
                    keypoints,
                    pyramid_patch_size,
                    sizes[res],
                    repetitions,
                    time_budget,
                )
            elif m in ("lk", "lk-bidirectional"):
                cell = _bench_lk(frames, keypoints, m == "lk-bidirectional", repetitions, time_budget)
            else:
                cell = _bench_xfeat(xfeat, frames, num_keypoints, repetitions, time_budget)  # type: ignore[arg-type]
            table[m]["per_resolution"][res] = cell
            if progress is not None:
                progress(f"{res} {m}: {cell['ms']:.1f} ms ({cell['runs']} runs)")
    try:
        load = list(os.getloadavg())
    except OSError:
        load = []
    return {
        "benchmark": "efficiency",
        "machine": {
            "cpu": cpu_name(),
            "logical_cores": os.cpu_count(),
            "torch_threads": torch.get_num_threads(),
            "opencv_threads": cv2.getNumThreads(),
            "load_average": load,
            "torch": torch.__version__,
            "opencv": cv2.__version__,
        },
        "settings": {
            "num_keypoints": num_keypoints,
            "repetitions": repetitions,
            "time_budget_s": time_budget,
            "patch_sizes": {r: sizes[r] for r in resolutions},
            "pyramid_patch_size": pyramid_patch_size,
        },
        "descriptor": describe_descriptor(descriptor, descriptor_source),
        "resolutions": list(resolutions),
        "methods": table,
    }
