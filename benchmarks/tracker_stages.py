"""Where a frame of SELCTracker goes: per-stage time on real footage, against an LK front end in the same run.

Sizes (real clips of :mod:`kornia_selc.data.footage`):

- ``176x144``: ``carphone_pristine`` at its own size;
- ``640x480``: ``tum_desk`` when the footage folder holds it (``KORNIA_SELC_FOOTAGE``), else ``bikes_4``
  resized to 640x480;
- ``1296x720``: ``bigbuckbunny`` resized to 1296x720;
- ``1920x1080``: ``bigbuckbunny`` upscaled to 1920x1080.

Per size, the tracker finds its own corners on the first frame (``--points`` of them at most) and follows them
through ``--frames`` frames; :class:`~kornia_selc.eval.tracking.LKTracker` (OpenCV pyramidal LK, 21x21, 3
levels, forward-backward check) starts from the same points on the same uint8 frames, in the same process, and
refills to the same count with the tracker's own corners (``--peer-corners tracker``: a
:class:`~kornia_selc.tracker.redetect.Redetector` of the tracker's config, its adaptive FAST threshold and grid,
and the tracker's ``border``; ``--peer-corners fast``: the front end's own FAST at one threshold, which finds
fewer corners on small frames, so LK then follows fewer tracks than the tracker). The tracks per frame of both
are recorded. The two alternate frame by frame (each first on every other frame, the order swapped from one
pass to the next), over ``--repeats`` passes of the frames (3 by default); per frame each method's fastest pass
counts (the tracker's stages are those of its fastest pass), so a slow spell of the machine meets both and is
left out. The first frame (detection only) is not timed.

The stages are timed from outside, without editing the tracker: the benchmark wraps the callables the tracker
calls (its descriptor backend's ``describe``, the maps' ``sample`` / ``similarity``, the peak and sub-pixel
functions, the acceptance parts, the photometric step, the coarse levels and anchor re-acquisition, the
re-detector, patch extraction and the frame conversion) with timers. Each stage gets its *own* time, the
time of the stages called inside it removed, so the stages add up to the frame: ``bookkeeping`` is what is
left (prediction, the track table, the output, the small tensors between the steps). ``re-acquisition``
is the coarse levels' and the anchor's own glue; ``re-acq. incl.`` is their whole time (the descriptor,
similarity and peaks they run included), not added to the sum. The Python function calls per frame are
counted with :mod:`cProfile` on a separate pass, and the FLOPs of one frame with
:class:`torch.utils.flop_counter.FlopCounterMode`; their rate is printed beside a 2048x2048 float32 matmul's
from the same run.

With one thread the times are the process's CPU time (``--clock``), which leaves out what other processes
of a busy machine take; they still vary with its load (caches, memory bandwidth): compare the stages and
the SELC / LK ratio within one run (the load average is recorded).

Run::

    python benchmarks/tracker_stages.py                          # 1 thread, 20 frames, all sizes
    python benchmarks/tracker_stages.py --threads 2 --frames 40 --sizes 176x144,640x480
    python benchmarks/tracker_stages.py --preset lk-first --busy 1    # another process keeps a core busy
    python benchmarks/tracker_stages.py --tracker lk_pass.refresh_by=anchor   # a setting over the preset
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import multiprocessing
import os
import pstats
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Optional

import cv2
import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from kornia_selc import SELCDescriptor, SELCTracker
from kornia_selc.backends import BACKENDS, default_backend
from kornia_selc.data import available_footage, read_footage
from kornia_selc.eval.tracking import LKTracker
from kornia_selc.tracker import TrackerConfig
from kornia_selc.tracker.redetect import Redetector

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tracker_speed import fastest_per_frame, matmul_gflops, run_environment, write_results  # noqa: E402  (the same matmul reference as the speed benchmark)
from tracking import _tracker_kwargs  # noqa: E402

#: Sizes (W x H) and the clip each reads: (name, clip, resized).
SIZES = {
    "176x144": ("carphone_pristine", None),
    "640x480": ("tum_desk", "bikes_4"),
    "1296x720": ("bigbuckbunny", None),
    "1920x1080": ("bigbuckbunny", None),
}

#: The clocks of ``--clock``.
CLOCKS: dict[str, Callable[[], float]] = {"cpu": time.process_time, "wall": time.perf_counter}

#: Stages in table order; ``bookkeeping`` is the rest of the frame. ``backend match``: the similarity, peaks and
#: refinement of a match or an anchor's peak search run by the backend in one call (``run_match`` /
#: ``run_locate``; ONNX Runtime: numba's loop, or one exported graph without numba), which the ``similarity``,
#: ``peaks`` and ``refine`` stages then do not see.
STAGES = (
    "frame",
    "lk pass",
    "detect",
    "patches",
    "describe",
    "similarity",
    "peaks",
    "refine",
    "backend match",
    "acceptance",
    "photometric",
    "re-acquisition",
    "bookkeeping",
)


class StageTimer:
    """Own time per stage of nested timed calls (a stage called inside another is not counted twice).

    Args:
        clock: the clock in seconds (:func:`time.process_time` or :func:`time.perf_counter`).
    """

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self.clock = clock
        self.own: dict[str, float] = {}
        self.inclusive: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[list[Any]] = []

    def reset(self) -> None:
        self.own, self.inclusive, self.calls = {}, {}, {}

    def wrap(self, stage: str, fn: Callable[..., Any], inclusive: Optional[str] = None) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            entry: list[Any] = [stage, self.clock(), 0.0]
            self._stack.append(entry)
            try:
                return fn(*args, **kwargs)
            finally:
                self._stack.pop()
                elapsed = self.clock() - entry[1]
                self.own[stage] = self.own.get(stage, 0.0) + elapsed - entry[2]
                self.calls[stage] = self.calls.get(stage, 0) + 1
                if inclusive is not None and not any(e[0] == stage for e in self._stack):
                    self.inclusive[inclusive] = self.inclusive.get(inclusive, 0.0) + elapsed
                if self._stack:
                    self._stack[-1][2] += elapsed

        return timed


class _Proxy:
    """Times ``__call__`` of an object (the re-detector) and forwards everything else to it."""

    def __init__(self, inner: Any, call: Callable[..., Any]) -> None:
        self._inner, self._call = inner, call

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self._call(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


@contextlib.contextmanager
def instrument(tracker: SELCTracker, timer: StageTimer) -> Iterator[list[str]]:
    """Wrap the tracker's internal callables with ``timer``; yields the names that were not found."""
    import kornia_selc.maps as maps_mod
    import kornia_selc.matching as matching_mod
    import kornia_selc.pyramid as pyramid_mod
    import kornia_selc.tracker.tracker as tracker_mod

    undo: list[Callable[[], None]] = []
    missing: list[str] = []

    def patch(owner: Any, name: str, stage: str, label: str, inclusive: Optional[str] = None) -> None:
        if not hasattr(owner, name):
            missing.append(label)
            return
        old = owner.__dict__.get(name, None) if hasattr(owner, "__dict__") else None
        setattr(owner, name, timer.wrap(stage, getattr(owner, name), inclusive))
        if old is None:
            undo.append(lambda: delattr(owner, name))
        else:
            undo.append(lambda: setattr(owner, name, old))

    # instance methods (the tracker's own steps and its descriptor backend)
    patch(tracker, "_frame", "frame", "SELCTracker._frame")
    patch(tracker, "_lk_pass", "lk pass", "SELCTracker._lk_pass")
    patch(tracker, "_coarse", "re-acquisition", "SELCTracker._coarse", "re-acq. incl.")
    patch(tracker, "_anchor_reacquire", "re-acquisition", "SELCTracker._anchor_reacquire", "re-acq. incl.")
    patch(tracker, "_verdict", "acceptance", "SELCTracker._verdict")
    patch(tracker, "_photometric", "photometric", "SELCTracker._photometric")
    patch(tracker._desc, "describe", "describe", "backend.describe")  # noqa: SLF001
    for name in ("match", "locate"):  # the backend's one-graph match and peak search, where it has them
        if callable(getattr(getattr(tracker._desc, "run", None), name, None)):  # noqa: SLF001
            patch(tracker._desc, name, "backend match", f"backend.{name}")  # noqa: SLF001
    # class methods of the maps and the search levels
    for cls in (maps_mod.MultiScaleMaps, maps_mod.DenseMaps):
        patch(cls, "sample", "similarity", f"{cls.__name__}.sample")
        patch(cls, "similarity", "similarity", f"{cls.__name__}.similarity")
    patch(pyramid_mod.SearchLevel, "extract", "patches", "SearchLevel.extract")
    # module-level functions, where the one peak locator (matching.match_descriptors) looks them up
    patch(matching_mod, "find_peaks", "peaks", "matching.find_peaks")
    patch(matching_mod, "refine_peaks", "refine", "matching.refine_peaks")
    patch(tracker_mod, "run_acceptance", "acceptance", "tracker.run_acceptance")
    patch(tracker_mod, "sample_windows", "photometric", "tracker.sample_windows")
    redetector = tracker.redetector
    tracker.redetector = _Proxy(redetector, timer.wrap("detect", redetector))  # type: ignore[assignment]
    undo.append(lambda: setattr(tracker, "redetector", redetector))
    try:
        yield missing
    finally:
        for step in reversed(undo):
            step()


def load_frames(size: str, count: int) -> tuple[list[np.ndarray], str]:
    """``count`` uint8 gray frames of the clip of ``size`` (``WxH``), and what they are."""
    w, h = (int(v) for v in size.split("x"))
    clip, fallback = SIZES[size]
    here = set(available_footage())
    if clip not in here:
        if fallback is None or fallback not in here:
            raise SystemExit(f"clip {clip!r} for {size} is not on this machine (see kornia_selc.data.footage)")
        clip = fallback
    full = read_footage(clip, frames=(0, 1))
    native = (int(full.shape[-2]), int(full.shape[-1]))
    total = _clip_length(clip)
    video = read_footage(clip, size=None if native == (h, w) else (h, w), frames=(0, min(count, total)))
    frames = [(f[0].numpy() * 255.0).round().astype(np.uint8) for f in video]
    note = clip if native == (h, w) else f"{clip} resized from {native[1]}x{native[0]}"
    return frames, note


def _clip_length(name: str) -> int:
    from kornia_selc.data.footage import FOOTAGE

    start, stop = FOOTAGE[name].frames
    return int(stop - start)


#: The LK front end's refill (``--peer-corners``), as the table's caption names it.
_PEER_CORNERS = {
    "tracker": "the tracker's own corners (its re-detector and border)",
    "fast": "its own FAST corners (one threshold, border 4)",
}


def _peer(tracker: SELCTracker, start: torch.Tensor, args: argparse.Namespace) -> LKTracker:
    """The LK front end started from ``start`` and refilled to ``--points`` (``--peer-corners``)."""
    if args.peer_corners == "fast":
        return LKTracker(max_points=args.points, points=start)
    cfg = tracker.config
    return LKTracker(max_points=args.points, points=start, border=cfg.border, detector=Redetector.from_config(cfg))


def _timed(clock: Callable[[], float], update: Callable[[Any], Any], frame: Any) -> tuple[Any, float]:
    """``update(frame)`` and its time in seconds on ``clock``."""
    t0 = clock()
    out = update(frame)
    return out, clock() - t0


def run_size(size: str, args: argparse.Namespace, descriptor: SELCDescriptor) -> dict[str, Any]:
    frames, note = load_frames(size, args.frames)
    settings = _tracker_kwargs(args.tracker)
    if args.color == "bgr":  # what a camera or cv2.VideoCapture gives: both sides convert it themselves
        frames = [cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) for frame in frames]
        settings.setdefault("color_order", "bgr")
    tracker = SELCTracker(
        descriptor,
        args.preset,
        max_points=args.points,
        backend=args.backend,
        torch_threads=args.torch_threads,
        **settings,
    )
    for frame in frames[:3]:  # warm-up: first-call allocations and caches (and a backend's export or load)
        tracker.update(frame)
    tracker.reset()
    clock = CLOCKS[args.clock]
    timer = StageTimer(clock)
    # ``--repeats`` passes over the frames; in each, frame by frame, the LK front end (from the tracker's start
    # points, refilled to the same count) and the tracker, in turn first: a slow spell of the machine meets both
    passes: list[tuple[list[float], list[float], list[dict[str, float]], list[float], list[int], list[int]]] = []
    start = torch.zeros(0, 2)
    with instrument(tracker, timer) as missing:
        for _ in range(args.repeats):
            tracker.reset()
            first = tracker.update(frames[0])
            start = first.positions[first.new].clone()
            lk = _peer(tracker, start, args)
            lk.update(frames[0])
            totals: list[float] = []
            lk_times: list[float] = []
            stages_per_frame: list[dict[str, float]] = []
            reacq: list[float] = []
            tracked: list[int] = []
            lk_tracked: list[int] = []
            for i, frame in enumerate(frames[1:]):
                # which of the two goes first alternates by frame and by pass: each frame's passes see both orders
                lk_first = (i + len(passes)) % 2 == 0
                if lk_first:
                    lk_out, lk_ms = _timed(clock, lk.update, frame)
                timer.reset()
                out, total = _timed(clock, tracker.update, frame)
                if not lk_first:
                    lk_out, lk_ms = _timed(clock, lk.update, frame)
                lk_times.append(lk_ms * 1000)
                lk_tracked.append(int(lk_out.tracked.sum()))
                totals.append(total * 1000)
                own = {k: timer.own.get(k, 0.0) * 1000 for k in STAGES if k != "bookkeeping"}
                own["bookkeeping"] = total * 1000 - sum(own.values())
                stages_per_frame.append(own)
                reacq.append(timer.inclusive.get("re-acq. incl.", 0.0) * 1000)
                tracked.append(int(out.tracked.sum()))
            passes.append((totals, lk_times, stages_per_frame, reacq, tracked, lk_tracked))
    # per frame, each method's fastest pass (the tracker's stages from its fastest pass)
    timed = len(frames) - 1
    best = [min(range(len(passes)), key=lambda p: passes[p][0][i]) for i in range(timed)]
    totals = [passes[best[i]][0][i] for i in range(timed)]
    lk_times = fastest_per_frame([p[1] for p in passes])
    stages_per_frame = [passes[best[i]][2][i] for i in range(timed)]
    reacq = [passes[best[i]][3][i] for i in range(timed)]
    tracked, lk_tracked = passes[0][4], passes[0][5]
    # Python calls per frame (a separate pass: cProfile slows everything down)
    tracker.reset()
    tracker.update(frames[0])
    profiler = cProfile.Profile()
    profiler.enable()
    for frame in frames[1:]:
        tracker.update(frame)
    profiler.disable()
    calls = pstats.Stats(profiler).total_calls / max(1, len(frames) - 1)  # type: ignore[attr-defined]
    # FLOPs of one frame (the last pair again), on an eager twin: the counter sees torch operators only
    twin = SELCTracker(descriptor, args.preset, max_points=args.points, backend="eager", **settings)
    twin.update(frames[-2])
    with FlopCounterMode(display=False) as counter:
        twin.update(frames[-1])
    flops = float(counter.get_total_flops())
    mean = statistics.fmean
    stage_ms = {k: mean(s[k] for s in stages_per_frame) for k in STAGES}
    selc_mean, lk_mean = mean(totals), mean(lk_times)
    return {
        "size": size,
        "clip": note,
        "points": int(start.shape[0]),
        "timed_frames": len(totals),
        "tracked_per_frame": mean(tracked),
        "lk_tracked_per_frame": mean(lk_tracked),
        "selc_ms": selc_mean,
        "selc_ms_median": statistics.median(totals),
        "lk_ms": lk_mean,
        "lk_ms_median": statistics.median(lk_times),
        "ratio_selc_over_lk": selc_mean / lk_mean,
        "repeats": len(passes),
        "ratio_per_pass": [statistics.fmean(p[0]) / statistics.fmean(p[1]) for p in passes],
        "stage_ms": stage_ms,
        "stage_share": {k: v / selc_mean for k, v in stage_ms.items()},
        "reacquisition_inclusive_ms": mean(reacq),
        "stage_calls_last_frame": dict(timer.calls),
        "python_calls_per_frame": calls,
        "gflop_per_frame": flops / 1e9,
        "gflops_achieved": flops / 1e9 / (selc_mean / 1000.0),
        "not_wrapped": missing,
    }


def rst_table(payload: dict[str, Any]) -> str:
    """The docs' table of a run (stages as rows, sizes as columns), as an RST list-table."""
    rows = payload["rows"]
    cfg = payload["config"]
    settings = "".join(f" ``{t}``" for t in cfg.get("tracker", []))
    head = (
        f"Preset ``{cfg.get('preset', 'default')}``{settings}, "
        f"backend ``{cfg.get('resolved_backend', 'eager')}``, up to "
        f"{cfg['points']} points (the tracker's own corners), "
        f"{cfg['threads']} thread(s) (the tracker's ``torch_threads``: {cfg.get('torch_threads', cfg['threads'])}), "
        f"{cfg.get('busy', 0)} busy process(es) beside, "
        f"the LK front end refilled with {_PEER_CORNERS[cfg['peer_corners']]}, "
        f"{'BGR' if cfg.get('color') == 'bgr' else '8-bit gray'} frames, "
        f"{rows[0]['timed_frames'] if rows else 0} timed frames per size; mean ms per frame of {cfg['clock']} "
        f"time, each frame's fastest of {cfg['repeats']} passes that alternate LK and SELC frame by frame; "
        "2048x2048 float32 "
        f"matmul {payload['matmul_gflops']:.1f} GFLOP/s in the same run; 1-min load average "
        f"{payload['load_average_1min_at_start']:.1f} at the start.\n\n"
    )
    lines = [".. list-table::", "   :header-rows: 1", "", "   * - stage"]
    lines += [f"     - {r['size']}" for r in rows]

    def add(label: str, cells: list[str]) -> None:
        lines.append(f"   * - {label}")
        lines.extend(f"     - {c}" for c in cells)

    add("clip", [r["clip"] for r in rows])
    add("points", [str(r["points"]) for r in rows])
    add("tracks / frame, SELC / LK", [f"{r['tracked_per_frame']:.0f} / {r['lk_tracked_per_frame']:.0f}" for r in rows])
    for stage in STAGES:
        add(stage, [f"{r['stage_ms'][stage]:.1f} ({100 * r['stage_share'][stage]:.0f} %)" for r in rows])
    add("re-acq. incl.", [f"{r['reacquisition_inclusive_ms']:.1f}" for r in rows])
    add("**SELCTracker**", [f"**{r['selc_ms']:.1f}**" for r in rows])
    add("**LK front end**", [f"**{r['lk_ms']:.1f}**" for r in rows])
    add("**SELC / LK**", [f"**{r['ratio_selc_over_lk']:.1f}x**" for r in rows])
    add("Python calls / frame", [f"{r['python_calls_per_frame']:.0f}" for r in rows])
    add("GFLOP / frame", [f"{r['gflop_per_frame']:.3f}" for r in rows])
    add("GFLOP/s", [f"{r['gflops_achieved']:.1f}" for r in rows])
    return head + "\n".join(lines) + "\n"


def _spin() -> None:  # pragma: no cover - runs in a child process
    while True:
        pass


@contextlib.contextmanager
def busy(processes: int) -> Iterator[None]:
    """``processes`` child processes that each keep a core busy while the block runs (other work on the machine)."""
    children = [multiprocessing.Process(target=_spin, daemon=True) for _ in range(processes)]
    for child in children:
        child.start()
    try:
        yield
    finally:
        for child in children:
            child.terminate()
            child.join()


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1, help="torch and OpenCV threads")
    parser.add_argument("--frames", type=int, default=20, help="frames per size (the first one untimed)")
    parser.add_argument("--busy", type=int, default=0, help="processes that keep a core busy beside the run")
    parser.add_argument(
        "--repeats", type=int, default=3, help="passes over the frames; per frame each method's fastest counts"
    )
    parser.add_argument(
        "--torch-threads",
        type=lambda v: None if v == "none" else int(v),
        default=TrackerConfig().torch_threads,
        help="the tracker's torch_threads (default: the config's; 'none': torch's count, --threads)",
    )
    parser.add_argument("--points", type=int, default=300, help="most tracked points")
    parser.add_argument(
        "--peer-corners",
        choices=tuple(_PEER_CORNERS),
        default="tracker",
        help="the LK front end's refill: the tracker's own corners (its Redetector and border) or its own FAST",
    )
    parser.add_argument(
        "--color",
        choices=("gray", "bgr"),
        default="gray",
        help="the frames as 8-bit gray, or as 8-bit BGR (the gray clip in three channels) that both sides convert",
    )
    parser.add_argument("--sizes", default=",".join(SIZES), help="comma list of " + ",".join(SIZES))
    parser.add_argument("--preset", default="default", help="TrackerConfig preset of the tracker (e.g. hybrid)")
    parser.add_argument("--backend", default="auto", choices=BACKENDS, help="the descriptor's inference backend")
    parser.add_argument(
        "--tracker", nargs="*", default=[], metavar="KEY=VALUE", help="SELCTracker settings over the preset's"
    )
    parser.add_argument(
        "--clock",
        choices=("auto", "cpu", "wall"),
        default="auto",
        help="cpu: this process's CPU time (what other processes of a busy machine take is left out; every thread "
        "counted); wall: elapsed time; auto: cpu with one thread, else wall",
    )
    parser.add_argument("--out", default="benchmarks/results/tracker_stages.json", help="JSON output path")
    args = parser.parse_args(argv)
    if args.clock == "auto":
        args.clock = "cpu" if args.threads == 1 else "wall"
    sizes = [s.strip() for s in args.sizes.split(",") if s.strip()]
    for size in sizes:
        if size not in SIZES:
            parser.error(f"unknown size {size!r}; choose from {', '.join(SIZES)}")
    if args.frames < 3:
        parser.error("--frames must be at least 3")
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    load_before = os.getloadavg()[0]
    gflops_mm = matmul_gflops()
    descriptor = SELCDescriptor.from_pretrained()
    args.resolved_backend = default_backend(descriptor) if args.backend == "auto" else args.backend
    rows = []
    with busy(args.busy):
        for size in sizes:
            rows.append(run_size(size, args, descriptor))
    for row in rows:
        print(
            f"# {row['size']} ({row['clip']}, {row['points']} points): SELC {row['selc_ms']:.1f} ms, "
            f"LK {row['lk_ms']:.1f} ms, {row['ratio_selc_over_lk']:.1f}x",
            file=sys.stderr,
        )
    print(
        f"\nSELCTracker stages ({args.preset}{''.join(' ' + t for t in args.tracker)}, {args.resolved_backend}, "
        f"torch_threads {args.torch_threads}) vs LK "
        f"front end, {args.threads} thread(s), "
        f"{args.busy} busy process(es) beside, {args.clock} time, fastest of {args.repeats} interleaved passes; "
        f"matmul {gflops_mm:.1f} GFLOP/s; "
        f"load {load_before:.1f} -> {os.getloadavg()[0]:.1f} ({os.cpu_count()} CPUs)\n"
    )
    print("| stage | " + " | ".join(r["size"] for r in rows) + " |")
    print("|---" * (len(rows) + 1) + "|")
    for stage in STAGES:
        cells = [f"{r['stage_ms'][stage]:.1f} ({100 * r['stage_share'][stage]:.0f}%)" for r in rows]
        print(f"| {stage} | " + " | ".join(cells) + " |")
    extra = [
        ("re-acq. incl.", lambda r: f"{r['reacquisition_inclusive_ms']:.1f}"),
        ("tracks / frame, SELC / LK", lambda r: f"{r['tracked_per_frame']:.0f} / {r['lk_tracked_per_frame']:.0f}"),
        ("SELCTracker ms", lambda r: f"{r['selc_ms']:.1f}"),
        ("LK front end ms", lambda r: f"{r['lk_ms']:.1f}"),
        ("SELC / LK", lambda r: f"{r['ratio_selc_over_lk']:.1f}x"),
        ("Python calls / frame", lambda r: f"{r['python_calls_per_frame']:.0f}"),
        ("GFLOP / frame", lambda r: f"{r['gflop_per_frame']:.3f}"),
        ("GFLOP/s", lambda r: f"{r['gflops_achieved']:.1f}"),
    ]
    for label, cell in extra:
        print(f"| {label} | " + " | ".join(cell(r) for r in rows) + " |")
    unwrapped = sorted({name for r in rows for name in r["not_wrapped"]})
    if unwrapped:
        print(f"\nnot found (their time is in bookkeeping): {', '.join(unwrapped)}")
    payload = {
        "config": vars(args),
        "load_average_1min_at_start": load_before,
        "matmul_gflops": gflops_mm,
        "rows": rows,
        **run_environment(),
    }
    write_results(payload, Path(args.out), rst_table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
