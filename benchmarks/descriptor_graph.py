"""The exported descriptor in ONNX Runtime: its 2x2 pooling as a depthwise convolution against ONNX's
``AveragePool``, its 1x1 heads with the weight broadcast against the weight expanded over the batch, and
against OpenVINO where that is installed.

The shipped network's per-scale maps (:class:`~kornia_selc.backends` folds the batch norms) are exported three
times with the exporter the ONNX Runtime backend uses: as the package exports them (the pooling between the
blocks as a depthwise 2x2 convolution of stride 2 with weights 1/4, each scale's 1x1 head as a ``MatMul`` of
the weight broadcast over the batch and an ``Add`` of the bias), with ``F.avg_pool2d`` (an ``AveragePool``
node), and with the heads in eager mode's form (the weight and the bias expanded to the batch, one
``torch.baddbmm``). The sessions take the same random 32x32 patches, one thread each, for batches of 1 to 300
patches (the tracker describes 8-130 a frame on real footage). Each batch size is timed over ``--rounds``
rounds, the forms alternating which goes first; per round each form's fastest of ``--repeats`` calls counts,
and the table
gives the median over the rounds. The largest difference of their outputs is recorded (the same values up
to float32 rounding), with each form's slowest graph nodes (ONNX Runtime's profiler, at 26 patches) and a
2048x2048 matmul's GFLOP/s from the same run. With ``openvino`` installed, the package's export also runs in
OpenVINO's CPU plugin (one thread, latency hint, float32), as a third column.

Run::

    python benchmarks/descriptor_graph.py
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import io
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Optional
from unittest import mock

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tracker_speed import matmul_gflops, run_environment, write_results  # noqa: E402

from kornia_selc import SELCDescriptor  # noqa: E402
from kornia_selc import descriptor as descriptor_module  # noqa: E402
from kornia_selc.backends import _export_onnx, _onnx_session, _SELCInference  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
FORMS = ("convolution", "AveragePool", "expanded heads")


def export(module: torch.nn.Module, form: str, patch: int) -> bytes:
    """The ONNX model of ``module`` in ``form``: the package's export, its pooling as ``F.avg_pool2d``, or its
    heads in eager mode's form."""
    buffer = io.BytesIO()
    forms = {
        "AveragePool": mock.patch.object(descriptor_module, "_half", lambda x: F.avg_pool2d(x, 2)),
        "expanded heads": mock.patch.object(descriptor_module, "_project", descriptor_module._project_fused),
    }
    with forms.get(form, contextlib.nullcontext()):
        example = (torch.zeros(2, 1, patch, patch),)
        _export_onnx(module, example, ["patches"], ({0: torch.export.Dim("batch", min=1)},), buffer)
    return buffer.getvalue()


def profiled_session(model: bytes, prefix: str) -> Any:
    """A session of ``model`` with the backend's options (:func:`~kornia_selc.backends._onnx_session`: torch's
    thread count, idle workers sleeping) and ONNX Runtime's profiler on, writing to ``prefix``."""
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = max(1, torch.get_num_threads())
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    options.enable_profiling = True
    options.profile_file_prefix = prefix
    return onnxruntime.InferenceSession(model, options, providers=["CPUExecutionProvider"])


def openvino_call(model: bytes) -> Optional[Callable[[np.ndarray], list[np.ndarray]]]:
    """OpenVINO's CPU plugin on ``model`` (one thread, latency hint, float32), or ``None`` without openvino."""
    try:
        import openvino
    except ImportError:
        return None
    core = openvino.Core()
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "descriptor.onnx"
        path.write_bytes(model)
        compiled = core.compile_model(
            core.read_model(str(path)),
            "CPU",
            {"INFERENCE_NUM_THREADS": 1, "PERFORMANCE_HINT": "LATENCY", "INFERENCE_PRECISION_HINT": "f32"},
        )
    request = compiled.create_infer_request()
    outputs = list(compiled.outputs)

    def run(x: np.ndarray) -> list[np.ndarray]:
        result = request.infer({0: x})
        return [result[o] for o in outputs]

    return run


def slowest_nodes(model: bytes, batch: int, calls: int = 200, top: int = 8) -> list[dict[str, Any]]:
    """The ``top`` graph nodes by time per call (ONNX Runtime's profiler) at ``batch`` patches."""
    with tempfile.TemporaryDirectory() as folder:
        session = profiled_session(model, str(Path(folder) / "profile"))
        x = np.random.default_rng(1).random((batch, 1, 32, 32), dtype=np.float32)
        for _ in range(calls):
            session.run(None, {"patches": x})
        events = json.loads(Path(session.end_profiling()).read_text())
    times: collections.Counter = collections.Counter()
    for event in events:
        if event.get("cat") == "Node" and event["name"].endswith("_kernel_time"):
            times[f"{event['args']['op_name']} {event['name'][: -len('_kernel_time')]}"] += event["dur"]
    total = sum(times.values()) or 1
    return [
        {"node": name, "us_per_call": us / calls, "share": us / total} for name, us in times.most_common(top)
    ] + [{"node": "all nodes", "us_per_call": total / calls, "share": 1.0}]


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", default="1,8,26,64,130,300", help="patches per call")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--repeats", type=int, default=25)
    parser.add_argument("--out", type=Path, default=RESULTS / "descriptor_graph.json")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    gflops = matmul_gflops()
    module = _SELCInference(SELCDescriptor.from_pretrained()).eval()
    models = {form: export(module, form, 32) for form in FORMS}
    calls: dict[str, Callable[[np.ndarray], list[np.ndarray]]] = {}
    for form in FORMS:
        session = _onnx_session(models[form])  # the session the backend opens
        calls[form] = lambda x, s=session: s.run(None, {"patches": x})
    vino = openvino_call(models["convolution"])
    if vino is not None:
        calls["OpenVINO"] = vino
    rng = np.random.default_rng(0)
    rows = []
    for batch in [int(b) for b in args.batches.split(",") if b.strip()]:
        x = rng.random((batch, 1, 32, 32), dtype=np.float32)
        outs = {name: call(x) for name, call in calls.items()}
        diff = {
            name: max(float(np.abs(a - b).max()) for a, b in zip(outs["AveragePool"], out))
            for name, out in outs.items()
        }
        per: dict[str, list[float]] = {name: [] for name in calls}
        names = list(calls)
        for r in range(args.rounds):
            for name in names if r % 2 == 0 else names[::-1]:
                best = float("inf")
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    calls[name](x)
                    best = min(best, time.perf_counter() - t0)
                per[name].append(1000.0 * best)
        ms = {name: statistics.median(v) for name, v in per.items()}
        row = {
            "patches": batch,
            "ms": ms,
            "convolution_over_averagepool": ms["convolution"] / ms["AveragePool"],
            "broadcast_over_expanded_heads": ms["convolution"] / ms["expanded heads"],
            "max_abs_difference_from_averagepool": diff,
        }
        if "OpenVINO" in ms:
            row["openvino_over_onnxruntime"] = ms["OpenVINO"] / ms["convolution"]
        rows.append(row)
        line = " ".join(f"{k} {v:.3f} ms" for k, v in ms.items())
        print(f"# {batch} patches: {line}", file=sys.stderr)
    payload = {
        "command": "python benchmarks/descriptor_graph.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "patch": 32,
        "threads": 1,
        "matmul_gflops": gflops,
        "runtimes": list(calls),
        "rows": rows,
        "slowest_nodes_26_patches": {form: slowest_nodes(models[form], 26) for form in FORMS},
        **run_environment(),
    }
    write_results(payload, args.out, rst_table)
    print(rst_table(payload))
    return 0


def rst_table(payload: dict[str, Any]) -> str:
    """The timing table (reStructuredText list-table)."""
    runtimes = payload["runtimes"]
    head = ["patches"] + [f"{name} ms" for name in runtimes] + ["convolution / AveragePool"]
    head.append("broadcast / expanded heads")
    if "OpenVINO" in runtimes:
        head.append("OpenVINO / ONNX Runtime")
    lines = [".. list-table::", "   :header-rows: 1", ""]
    lines.append("   * - " + "\n     - ".join(head))
    for row in payload["rows"]:
        cells = [str(row["patches"])] + [f"{row['ms'][name]:.3f}" for name in runtimes]
        cells.append(f"{row['convolution_over_averagepool']:.2f}")
        cells.append(f"{row['broadcast_over_expanded_heads']:.2f}")
        if "OpenVINO" in runtimes:
            cells.append(f"{row['openvino_over_onnxruntime']:.2f}")
        lines.append("   * - " + "\n     - ".join(cells))
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
