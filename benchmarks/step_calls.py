"""Per-call time of the tracker's steps that a backend runs itself: ONNX Runtime against torch (eager).

For a few track counts, the median time of one call of

- ``describe``: the network on 32x32 patches (maps and norm map);
- ``match``: :func:`~kornia_selc.matching.run_match` of the maps of those patches, with the mutual back-match;
- ``locate``: :func:`~kornia_selc.matching.run_locate`, an anchor's peak search in them;
- ``photometric``: :func:`~kornia_selc.photometric.run_photometric`, five Gauss-Newton iterations on 13x13
  windows of a 1296x720 frame;
- ``geometric``: the tracker's geometric check (:class:`~kornia_selc.tracker.acceptance.LocalMotionCheck`) of
  that many tracks spread over the frame, as the tracker runs it with that backend,

with ``backend="onnxruntime"`` and ``backend="eager"`` of the shipped network, one thread, in the same run
(the first call of each, which exports, compiles or loads a graph, is not timed). Where numba is installed,
the ONNX Runtime backend runs the match, the peak search, the maps' norm map and the photometric step as
numba's compiled loops (and the tracker its geometric check); each step is then also timed as the backend
runs it without numba (``KORNIA_SELC_NUMBA=0``: exported graphs, the network's with its norm map, and the
geometric check as tensor operations; ``onnxruntime_graph``). A
2048x2048 matmul's GFLOP/s is recorded beside them. Writes ``step_calls.json`` and ``step_calls_table.rst`` (``--out``).

    python benchmarks/step_calls.py
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Callable, Optional
from unittest import mock

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tracker_speed import matmul_gflops, run_environment, write_results  # noqa: E402

from kornia_selc import SELCDescriptor, backends  # noqa: E402
from kornia_selc.backends import make_backend, runs_loops  # noqa: E402
from kornia_selc.config import MatchConfig  # noqa: E402
from kornia_selc.matching import run_locate, run_match  # noqa: E402
from kornia_selc.photometric import run_photometric, sample_windows  # noqa: E402
from kornia_selc.pyramid import SearchLevel  # noqa: E402
from kornia_selc.tracker.acceptance import FrameMatches, LocalMotionCheck  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
STEPS = ("describe", "match", "locate", "photometric", "geometric")


def _median_ms(call: Callable[[], Any], repeats: int) -> float:
    call()  # the first call exports or loads a graph, and allocates
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(times)


def _calls(desc: Any, frame: torch.Tensor, n: int, g: torch.Generator) -> dict[str, Callable[[], Any]]:
    """One call of each step for ``n`` tracks."""
    cfg = MatchConfig()
    patches = torch.rand(n, 1, 32, 32, generator=g)
    maps0, maps1 = desc.describe(patches), desc.describe(patches.flip(-1))
    points0 = torch.full((n, 2), 15.5)
    anchor = maps0.sample(points0)
    points = torch.rand(1, n, 2, generator=g) * torch.tensor([1200.0, 640.0]) + 40.0
    template = sample_windows(frame, points + 0.3, 13)
    previous = points[0]
    moved = previous + torch.tensor([2.0, -1.0]) + torch.randn(n, 2, generator=g) * 0.3
    check = LocalMotionCheck(2.0, compiled=runs_loops(desc))  # compiled as the tracker's acceptance makes it

    def geometric() -> torch.Tensor:
        matches = FrameMatches(
            previous=previous,
            predicted=previous,
            positions=moved,
            confidence=torch.ones(n),
            ok=torch.ones(n, dtype=torch.bool),
            maps=None,
            centres=previous,
            anchor=anchor,
            level=SearchLevel(32),
            image_size=(720, 1296),
            velocity=torch.zeros(n, 2),
        )
        return check(matches)

    return {
        "describe": lambda: desc.describe(patches),
        "match": lambda: run_match(desc, maps0, points0, maps1, cfg, mutual=True),
        "locate": lambda: run_locate(desc, anchor, maps1, cfg),
        "photometric": lambda: run_photometric(desc, frame, points, template, 5, 0.8, 1.0),
        "geometric": geometric,
    }


def time_steps(backend: str, counts: list[int], repeats: int, seed: int = 0) -> dict[str, dict[int, float]]:
    """Median ms of one call of each step with ``backend``, per track count."""
    desc = make_backend(SELCDescriptor.from_pretrained(), backend)
    g = torch.Generator().manual_seed(seed)
    frame = torch.nn.functional.avg_pool2d(torch.rand(1, 1, 720, 1296, generator=g), 5, 1, 2)
    out: dict[str, dict[int, float]] = {step: {} for step in STEPS}
    with torch.inference_mode():
        for n in counts:
            for step, call in _calls(desc, frame, n, g).items():
                out[step][n] = _median_ms(call, repeats)
    return out


def time_graphs(counts: list[int], repeats: int) -> dict[str, dict[int, float]]:
    """Each step as ONNX Runtime's exported graphs: the backend as it runs without numba."""
    with mock.patch.dict(os.environ, {backends.NUMBA_ENV: "0"}):
        return time_steps("onnxruntime", counts, repeats)


def rst_table(payload: dict[str, Any]) -> str:
    """The docs' table: one row per step and track count, the two backends' ms and their ratio."""
    head = (
        f"Median ms of one call, {payload['repeats']} calls, 1 thread; 2048x2048 float32 matmul "
        f"{payload['matmul_gflops']:.1f} GFLOP/s in the same run.\n\n"
    )
    graph = payload["ms"].get("onnxruntime_graph", {})
    if graph:
        head += (
            "The ONNX Runtime backend ran the match, the peak search, the norm map (in ``describe``), the "
            "photometric step and the tracker's geometric check as numba's compiled loops; ``graph`` is each step "
            "as the backend runs it without numba, as exported graphs (the geometric check as tensor "
            "operations).\n\n"
        )
    lines = [".. list-table::", "   :header-rows: 1", ""]
    lines += ["   * - step", "     - tracks", "     - ONNX Runtime", "     - eager", "     - eager / ONNX Runtime"]
    if graph:
        lines += ["     - graph", "     - graph / ONNX Runtime"]
    for step in STEPS:
        for n in payload["counts"]:
            ort, eager = payload["ms"]["onnxruntime"][step][str(n)], payload["ms"]["eager"][step][str(n)]
            cells = [str(n), f"{ort:.2f}", f"{eager:.2f}", f"{eager / ort:.2f}"]
            if graph:
                alone = graph.get(step, {}).get(str(n))
                cells += ["-", "-"] if alone is None else [f"{alone:.2f}", f"{alone / ort:.2f}"]
            lines += [f"   * - {step}", *(f"     - {c}" for c in cells)]
    return head + "\n".join(lines) + "\n"


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--counts", default="1,5,40,300", help="track counts")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--out", type=Path, default=RESULTS / "step_calls.json")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    counts = [int(c) for c in args.counts.split(",") if c]
    if not counts or min(counts) < 1 or args.repeats < 1:
        raise SystemExit("--counts takes positive track counts and --repeats a positive number")
    ms = {backend: time_steps(backend, counts, args.repeats) for backend in ("onnxruntime", "eager")}
    if backends.use_numba():
        ms["onnxruntime_graph"] = time_graphs(counts, args.repeats)
    payload = {
        "counts": counts,
        "repeats": args.repeats,
        "matmul_gflops": matmul_gflops(),
        "ms": {b: {s: {str(n): v for n, v in per.items()} for s, per in steps.items()} for b, steps in ms.items()},
        **run_environment(),
    }
    print(rst_table(payload))
    write_results(payload, args.out, rst_table)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
