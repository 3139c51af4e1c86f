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
- **Pretrained peers** (:class:`~kornia_selc.peers.PeerMatcher` with the weights of the installed wheels,
  ``num_features = num_keypoints``): ``disk-lightglue`` (DISK + its LightGlue), ``xfeat-mnn`` (XFeat + mutual
  nearest neighbours) and ``xfeat-lighterglue`` (XFeat + LighterGlue), one whole pair per run: detection and
  description of *both* frames, matching and the matches' LAFs, from the frames to the matched positions;
  *network* = the time inside the feature network (DISK's U-Net, XFeat's backbone) and LightGlue during those
  same runs, and their FLOPs. LightGlue stops early and prunes keypoints by confidence (kornia's defaults), so
  its cost depends on the pair: these are the figures of this pair. DISK's U-Net takes seconds per frame on a
  CPU, so by default ``disk-lightglue`` runs at 480p and 720p only (:data:`METHOD_RESOLUTIONS`).

FLOPs are counted by :class:`torch.utils.flop_counter.FlopCounterMode` (convolutions, matrix products,
einsums and, through a formula added here, CPU scaled-dot-product attention; element-wise operations,
normalisation, pooling, interpolation, grid sampling, top-k and non-maximum suppression are not counted). For
SELC they are counted on 16 keypoints and scaled to ``num_keypoints``: every keypoint runs the same
operations, so the count is linear in the number of keypoints. Times are the median over the timed runs after
one warm-up run; a run stops repeating once ``time_budget`` seconds are spent on one entry (at least one timed
run); the minimum is recorded too.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from typing import TYPE_CHECKING, Any, Callable, Mapping, Optional, Sequence, Union

import cv2
import numpy as np
import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode, sdpa_flop_count

from .._checks import check_positive
from ..backends import DenseDescriptor, make_backend
from ..config import MatchConfig
from ..detection import detect_fast
from ..errors import DTypeError, ValueRangeError
from ..maps import DescriptorMaps
from ..pyramid import SearchPyramid, build_pyramid
from ..supervision import bidirectional_lk
from .hpatches import describe_descriptor
from .methods import SELCMethod

if TYPE_CHECKING:
    from ..peers import PeerMatcher

__all__ = [
    "EFFICIENCY_METHODS",
    "METHOD_RESOLUTIONS",
    "PAPER_PATCH_SIZES",
    "PEER_EFFICIENCY_METHODS",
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

#: Entries :func:`benchmark_efficiency` runs by default.
EFFICIENCY_METHODS: tuple[str, ...] = ("selc-single", "selc-pyramid", "lk", "lk-bidirectional", "xfeat")

#: The pretrained peers it can run too (names of :data:`kornia_selc.peers.PEER_MATCHERS`; their wheels needed).
PEER_EFFICIENCY_METHODS: tuple[str, ...] = ("disk-lightglue", "xfeat-mnn", "xfeat-lighterglue")

#: The resolutions a method runs at by default, where not all of them (DISK's U-Net: about 15 s per 480p pair
#: and 40 s per 720p pair on one CPU thread, growing with the area).
METHOD_RESOLUTIONS: dict[str, tuple[str, ...]] = {"disk-lightglue": ("480p", "720p")}


def count_parameters(module: nn.Module) -> int:
    """Number of parameters (trainable or not) of a module.

    Example:
        >>> count_parameters(SELCDescriptor())
        4256
    """
    if not isinstance(module, nn.Module):
        raise DTypeError(f"module must be a torch.nn.Module, got {type(module).__name__}")
    return sum(p.numel() for p in module.parameters())


def _sdpa_flops(query_shape: Any, key_shape: Any, value_shape: Any, *args: Any, **kwargs: Any) -> int:
    """FLOPs of the CPU kernel of scaled-dot-product attention, which the counter does not know."""
    return int(sdpa_flop_count(query_shape, key_shape, value_shape))


def _flops_by_module(fn: Callable[[], Any]) -> dict[str, int]:
    """FLOPs of one call of ``fn``: ``"Global"`` and per module (``Parent.child`` names)."""
    mapping = {torch.ops.aten._scaled_dot_product_flash_attention_for_cpu: _sdpa_flops}
    with torch.inference_mode(), FlopCounterMode(display=False, custom_mapping=mapping) as counter:
        fn()
    return {name: int(sum(ops.values())) for name, ops in counter.get_flop_counts().items()}


def count_flops(fn: Callable[[], Any]) -> int:
    """FLOPs of one call of ``fn`` counted by :class:`~torch.utils.flop_counter.FlopCounterMode`.

    Scaled-dot-product attention on the CPU (LightGlue's) is counted too, as the counter counts it on a GPU.

    Example:
        >>> count_flops(lambda: torch.ones(2, 3) @ torch.ones(3, 4))
        48
        >>> q = torch.ones(1, 1, 10, 8)  # attention of 10 tokens of 8 channels: two 10x8x10 products
        >>> count_flops(lambda: torch.nn.functional.scaled_dot_product_attention(q, q, q))
        3200
    """
    if not callable(fn):
        raise DTypeError(f"fn must be a callable (the work to count), got {type(fn).__name__}")
    return _flops_by_module(fn).get("Global", 0)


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


class ModuleTimer:
    """Adds the seconds spent inside the forward of some modules to ``seconds`` (forward hooks).

    Example:
        >>> layer = torch.nn.Linear(4, 4)
        >>> timer = ModuleTimer([layer])
        >>> _ = layer(torch.ones(2, 4))
        >>> timer.seconds > 0, timer.calls
        (True, 1)
    """

    def __init__(self, modules: Sequence[nn.Module]) -> None:
        self.seconds = 0.0
        self.calls = 0
        self._start: dict[int, float] = {}
        self._handles = [h for m in modules for h in (m.register_forward_pre_hook(self._enter),
                                                      m.register_forward_hook(self._leave))]  # fmt: skip

    def remove(self) -> None:
        """Take the hooks off the modules."""
        for handle in self._handles:
            handle.remove()

    def _enter(self, module: nn.Module, args: Any) -> None:
        self._start[id(module)] = time.perf_counter()

    def _leave(self, module: nn.Module, args: Any, output: Any) -> None:
        self.seconds += time.perf_counter() - self._start.pop(id(module))
        self.calls += 1


def _time(
    fn: Callable[[], Any],
    repetitions: int,
    budget: float,
    inner: Optional[Union[TimedDescriptor, ModuleTimer]] = None,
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


def _peer_networks(matcher: PeerMatcher) -> dict[str, nn.Module]:
    """The networks of a :class:`~kornia_selc.peers.PeerMatcher` by the counter's module names."""
    features = matcher.features
    inner = "unet" if hasattr(features, "unet") else "net"
    nets = {f"PeerMatcher.features.{inner}": getattr(features, inner)}
    if matcher.lightglue is not None:
        nets["PeerMatcher.lightglue"] = matcher.lightglue
    return nets


def _peer_parameters(matcher: PeerMatcher) -> int:
    """Parameters a peer's pair uses: the feature network (XFeat's without its fine matcher) and LightGlue."""
    features = matcher.features
    own = count_parameters(features) if hasattr(features, "unet") else _xfeat_parameters(features)
    return own + (count_parameters(matcher.lightglue) if matcher.lightglue is not None else 0)


def _bench_peer(
    matcher: PeerMatcher, frames: tuple[torch.Tensor, torch.Tensor], repetitions: int, budget: float
) -> dict[str, Any]:
    """One pretrained peer on the pair: both frames detected and described, then matched."""
    frame0, frame1 = frames
    data = {"image0": frame0, "image1": frame1}
    nets = _peer_networks(matcher)
    found: list[dict[str, torch.Tensor]] = []
    by_module = _flops_by_module(lambda: found.append(matcher(data)))  # also the warm-up run
    timer = ModuleTimer(list(nets.values()))
    cell = _time(lambda: matcher(data), repetitions, budget, timer)
    timer.remove()
    matches = int(found[0]["keypoints0"].shape[0])
    cell.update(
        gflops=_gflops(by_module.get("Global", 0)),
        network_gflops=_gflops(sum(by_module.get(name, 0) for name in nets)),
        matches=matches,
        warm_up="the FLOP-counting run",
    )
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
    method_resolutions: Optional[Mapping[str, Sequence[str]]] = None,
) -> dict[str, Any]:
    """Measure parameters, GFLOPs, CPU ms and FPS of SELC (single patch and pyramid), OpenCV LK, XFeat and the
    pretrained peers (DISK + LightGlue, XFeat + MNN or LighterGlue; their wheels must be installed).

    Runs on the CPU with the current thread settings (``torch.get_num_threads()``, ``cv2.getNumThreads()``:
    both are recorded); see the module notes for exactly what each entry times.

    Args:
        descriptor: the SELC descriptor (default :meth:`~kornia_selc.SELCDescriptor.from_pretrained`);
            its cost does not depend on its weights.
        resolutions: keys of :data:`RESOLUTIONS`.
        methods: entries of :data:`EFFICIENCY_METHODS` and :data:`PEER_EFFICIENCY_METHODS`.
        num_keypoints: keypoints per frame.
        repetitions: most timed runs per entry.
        time_budget: seconds after which an entry stops repeating.
        patch_sizes: single-patch side / pyramid window per resolution (default :data:`PAPER_PATCH_SIZES`).
        pyramid_patch_size: patch side of both pyramid levels.
        descriptor_source: how the descriptor was obtained, for the report.
        progress: called with a short message after each entry.
        method_resolutions: method -> the resolutions it runs at, where not all of ``resolutions``
            (default :data:`METHOD_RESOLUTIONS`); its other resolutions are listed in its ``not_run``.

    Returns:
        dict with ``benchmark``, ``machine`` (CPU, cores, threads, load), ``settings``, ``descriptor``,
        ``resolutions``, and ``methods``: name -> ``label``, ``params``, ``not_run`` (resolutions left out)
        and ``per_resolution``: resolution -> ``ms`` (end to end, median), ``min_ms``, ``fps`` (from the
        median), ``network_ms``, ``gflops``, ``network_gflops`` and ``runs`` (the peers: also ``matches``).

    Raises:
        WeightsError: a peer is asked for and its wheel is not installed.

    Example:
        >>> res = benchmark_efficiency(SELCDescriptor(), resolutions=["480p"], methods=["selc-single", "lk"],
        ...                            num_keypoints=8, repetitions=1)
        >>> sorted(res["methods"]), res["methods"]["selc-single"]["params"]
        (['lk', 'selc-single'], 4256)
    """
    unknown = [r for r in resolutions if r not in RESOLUTIONS]
    if unknown:
        raise ValueRangeError(f"unknown resolution(s) {unknown}; choose from {tuple(RESOLUTIONS)}")
    known = EFFICIENCY_METHODS + PEER_EFFICIENCY_METHODS
    bad = [m for m in methods if m not in known]
    if bad:
        raise ValueRangeError(f"unknown method(s) {bad}; choose from {known}")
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
    only = dict(METHOD_RESOLUTIONS if method_resolutions is None else method_resolutions)
    bad = [m for m in only if m not in known]
    if bad:
        raise ValueRangeError(f"method_resolutions names unknown method(s) {bad}; choose from {known}")
    peers: dict[str, PeerMatcher] = {}
    for m in methods:
        if m in PEER_EFFICIENCY_METHODS:
            from ..peers import PeerMatcher

            peers[m] = PeerMatcher.from_pretrained(m, num_features=num_keypoints)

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
        "disk-lightglue": "DISK + LightGlue (pretrained, pair)",
        "xfeat-mnn": "XFeat + MNN (pretrained, pair)",
        "xfeat-lighterglue": "XFeat + LighterGlue (pretrained, pair)",
    }
    params = {
        "selc-single": count_parameters(descriptor) if descriptor is not None else 0,
        "selc-pyramid": count_parameters(descriptor) if descriptor is not None else 0,
        "lk": 0,
        "lk-bidirectional": 0,
        "xfeat": _xfeat_parameters(xfeat) if xfeat is not None else 0,
        **{m: _peer_parameters(peer) for m, peer in peers.items()},
    }
    table: dict[str, dict[str, Any]] = {}
    for m in methods:
        not_run = [r for r in resolutions if m in only and r not in only[m]]
        label = labels[m] + (f" (not run at {', '.join(not_run)})" if not_run else "")
        table[m] = {"label": label, "params": params[m], "not_run": not_run, "per_resolution": {}}
    for res in resolutions:
        h, w = RESOLUTIONS[res]
        frames = make_benchmark_pair(h, w)
        keypoints = _keypoints(frames[0], num_keypoints)
        for m in methods:
            if res in table[m]["not_run"]:
                continue
            if m in peers:
                cell = _bench_peer(peers[m], frames, repetitions, time_budget)
            elif m == "selc-single":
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
            "method_resolutions": {m: list(v) for m, v in only.items() if m in methods},
        },
        "descriptor": describe_descriptor(descriptor, descriptor_source),
        "resolutions": list(resolutions),
        "methods": table,
    }
