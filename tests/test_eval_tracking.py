"""Tracking benchmarks: the LK front end, the runner, truth-based and round-trip figures, the benchmark script."""

from __future__ import annotations

import enum
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import skimage.data
import torch

from kornia_selc import SELCDescriptor, SELCTracker, TrackerOutput, TrackStatus
from kornia_selc.data import ForegroundObjects, RealisticSequence, round_trip_clip
from kornia_selc.errors import DTypeError, ShapeError, ValueRangeError
from kornia_selc.eval.tracking import (
    LKLossReason,
    LKTracker,
    TrackRun,
    evaluate_round_trip,
    evaluate_tracking,
    round_trip_metrics,
    run_tracker,
    track_rows,
    truth_metrics,
)
from kornia_selc.eval.tracking_report import plot_survival, reasons_table, round_trip_table, truth_table

ROOT = Path(__file__).resolve().parents[1]
CAMERA = skimage.data.camera()
IMAGE = CAMERA[100:340, 100:420]  # (240, 320) uint8


def moved(dx: int, dy: int) -> np.ndarray:
    """IMAGE with its content moved by (dx, dy) pixels (a shifted crop, no wrap-around)."""
    return CAMERA[100 - dy : 340 - dy, 100 - dx : 420 - dx]


class FakeReason(enum.IntEnum):
    """Loss reasons of the scripted tracker (found by name, as the benchmarks find a tracker's)."""

    NONE = 0
    WANDERED = 7


class ScriptedTracker:
    """Reports a fixed script: 3 tracks; id 1 is lost in frame 2 (reason WANDERED), id 2 in frame 3."""

    def __init__(self) -> None:
        self.t = -1

    def update(self, frame: object) -> TrackerOutput:
        self.t += 1
        t = self.t
        ids = [0, 1, 2] if t < 2 else ([0, 2, 1] if t == 2 else [0, 2])
        status = {0: [1, 1, 1], 1: [0, 0, 0], 2: [0, 0, 2], 3: [0, 2]}[min(t, 3)]
        if t > 3:
            ids, status = [0], [0]
        positions = torch.tensor([[10.0 + t, 20.0], [30.0, 40.0 + t], [50.0, 60.0]])[ids]
        out = TrackerOutput(
            ids=torch.tensor(ids),
            positions=positions,
            status=torch.tensor(status, dtype=torch.uint8),
            confidence=torch.full((len(ids),), 0.9),
            age=torch.full((len(ids),), t),
            frame_index=t,
        )
        reason = [int(FakeReason.WANDERED) if s == 2 else 0 for s in status]
        out.reason = torch.tensor(reason)  # type: ignore[attr-defined]
        out.score = torch.full((len(ids),), 0.5)  # type: ignore[attr-defined]
        return out


# ----------------------------------------------------------------------------------------------- LK front end


def test_lk_tracker_follows_a_shift_and_keeps_ids() -> None:
    lk = LKTracker(max_points=40, redetect=False)
    first = lk.update(IMAGE)
    assert int(first.new.sum()) == 40 and first.ids.tolist() == list(range(40))
    out = lk.update(moved(3, 2))
    tracked = out.tracked
    assert int(tracked.sum()) >= 36 and out.frame_index == 1
    shift = out.positions[tracked] - first.positions[out.ids[tracked]]
    error = (shift - torch.tensor([3.0, 2.0])).norm(dim=1)
    assert float(error.median()) < 0.02 and float((error < 0.1).float().mean()) > 0.9
    assert bool((out.reason[tracked] == int(LKLossReason.NONE)).all()) and bool((out.confidence <= 1).all())


def test_lk_tracker_loss_reasons_and_refill() -> None:
    lk = LKTracker(max_points=40, redetect=True)
    lk.update(IMAGE)
    noise = (np.random.default_rng(0).random(IMAGE.shape) * 255).astype(np.uint8)
    out = lk.update(noise)
    assert int(out.lost.sum()) >= 30
    reasons = set(out.reason[out.lost].tolist())
    assert reasons <= {int(LKLossReason.FORWARD_BACKWARD), int(LKLossReason.LK_FAILED)} and reasons
    assert int(out.alive.sum()) == 40  # refilled with new corners
    start = torch.tensor([[150.0, 120.0], [290.0, 120.0]])  # the second ends 15 px from the right edge
    border = LKTracker(points=start, border=20, redetect=False)
    border.update(IMAGE)
    out = border.update(moved(14, 0))
    assert out.ids[out.tracked].tolist() == [0] and out.ids[out.lost].tolist() == [1]
    assert out.reason[out.lost].tolist() == [int(LKLossReason.BORDER)]


def test_lk_tracker_start_points_and_errors() -> None:
    points = torch.tensor([[100.0, 100.0], [150.5, 80.25], [-5.0, 10.0]])
    lk = LKTracker(points=points)
    assert torch.equal(lk.update(IMAGE).positions, points[:2])  # the point outside is not started
    with pytest.raises(ShapeError):
        lk.update(IMAGE[:100])
    with pytest.raises(ShapeError):
        LKTracker(points=torch.zeros(3))
    with pytest.raises(ValueRangeError):
        LKTracker(fb_threshold=float("nan"))
    with pytest.raises(ValueRangeError):
        LKTracker(max_points=0)


def test_lk_tracker_refills_with_the_trackers_corners_where_its_own_fast_finds_few() -> None:
    from kornia_selc.tracker import TrackerConfig
    from kornia_selc.tracker.redetect import Redetector

    dim = skimage.data.camera() // 8 + 100  # low contrast: FAST at threshold 20 finds 3 corners
    config = TrackerConfig(min_distance=8.0, min_fast_threshold=3)  # the tracker's threshold falls to 3
    own = LKTracker(max_points=300, min_distance=8.0, border=0)
    same = LKTracker(max_points=300, border=0, detector=Redetector.from_config(config))
    tracker_corners = Redetector.from_config(config).detect(dim, None, 300)
    assert int(own.update(dim).new.sum()) < 10
    first = same.update(dim)
    assert int(first.new.sum()) == 300 and torch.equal(first.positions, tracker_corners)
    dropped = LKTracker(max_points=300, border=20, detector=Redetector.from_config(config)).update(dim)
    h, w = dim.shape
    assert bool(((dropped.positions >= 20) & (dropped.positions <= torch.tensor([w - 21, h - 21]))).all())
    with pytest.raises(DTypeError, match="detector"):
        LKTracker(detector=object())  # type: ignore[arg-type]


# ----------------------------------------------------------------------------------------------- runner, metrics


def test_run_tracker_records_tracks_rows_and_reasons() -> None:
    run = run_tracker(ScriptedTracker(), [None] * 5)
    assert run.ids0.tolist() == [0, 1, 2] and run.num_tracks == 3
    assert run.alive.tolist() == [
        [True] * 3,
        [True] * 3,
        [True, False, True],
        [True, False, False],
        [True, False, False],
    ]
    assert run.end_frame.tolist() == [-1, 2, 3] and run.end_reason.tolist() == [-1, 7, 7]
    assert run.reason_names[7] == "WANDERED"
    assert math.isnan(float(run.positions[2, 1, 0])) and float(run.positions[4, 0, 0]) == 14.0
    assert set(run.rows) >= {"frame", "id", "status", "x", "y", "confidence", "age", "reason", "score"}
    assert run.rows["frame"].shape == (3 + 3 + 3 + 2 + 1,)
    with pytest.raises(ValueRangeError):
        run_tracker(ScriptedTracker(), [])


def _run(positions: torch.Tensor, alive: torch.Tensor, end_frame: list[int], reasons: list[int]) -> TrackRun:
    t, n = alive.shape
    return TrackRun(
        ids0=torch.arange(n),
        points0=positions[0].clone(),
        positions=torch.where(alive[..., None], positions, torch.full_like(positions, math.nan)),
        alive=alive,
        confidence=torch.ones(t, n, dtype=torch.float64),
        end_frame=torch.tensor(end_frame),
        end_reason=torch.tensor(reasons),
        reason_names={1: "ANCHOR", 2: "BORDER"},
        rows={},
        seconds=torch.ones(t, dtype=torch.float64),
    )


def test_truth_metrics_by_hand() -> None:
    truth = torch.zeros(3, 4, 2, dtype=torch.float64)
    est = truth.clone()
    est[2, :, 0] = torch.tensor([0.5, 2.0, 5.0, 0.0])  # errors at the last frame: 0.5, 2, 5, (lost)
    alive = torch.tensor([[True] * 4, [True] * 4, [True, True, True, False]])
    visible = torch.tensor([[True] * 4, [True] * 4, [True, True, False, True]])  # track 2's point is hidden
    run = _run(est, alive, [-1, -1, -1, 2], [-1, -1, -1, 1])
    m = truth_metrics(run, truth, visible, layer=torch.tensor([0, 1, 0, 1]))
    end = m["end"]
    assert end["alive"] == 0.75 and end["visible"] == 0.75 and end["trackable"] == 0.75
    assert end["recall@1"] == 0.25 and end["recall@3"] == 0.5
    assert end["precision@3"] == pytest.approx(2 / 3) and end["alive_hidden"] == pytest.approx(1 / 3)
    assert end["median_error"] == pytest.approx(1.25) and end["mean_error"] == pytest.approx(1.25)
    assert m["per_frame"]["recall@1"] == [1.0, 1.0, 0.25]
    assert m["lost_visible"] == 1 and m["lost_hidden"] == 0 and m["reasons"] == {"ANCHOR": 1}
    assert m["foreground"] == {"num_tracks": 2, "alive": 0.5, "recall@1": 0.0, "recall@3": 0.5}
    with pytest.raises(ShapeError):
        truth_metrics(run, truth[:2], visible)


def test_round_trip_metrics_by_hand() -> None:
    pos = torch.zeros(3, 3, 2, dtype=torch.float64)
    pos[2, :, 1] = torch.tensor([0.5, 2.5, 9.0])
    run = _run(pos, torch.tensor([[True] * 3, [True] * 3, [True, True, False]]), [-1, -1, 2], [-1, -1, 2])
    m = round_trip_metrics(run)
    assert m["alive"] == pytest.approx(2 / 3) and m["recall@1"] == pytest.approx(1 / 3)
    assert m["recall@3"] == pytest.approx(2 / 3) and m["median_error"] == pytest.approx(1.5)
    assert m["survival"] == [1.0, 1.0, pytest.approx(2 / 3)]
    assert m["alive_every_frame"] == m["alive"] and m["came_back"] == 0.0


class MissingTracker:
    """Two tracks: id 0 seen in every frame, id 1 MISSING in frames 1-2 (at a far-off prediction), back in 3."""

    def __init__(self) -> None:
        self.t = -1

    def update(self, frame: object) -> TrackerOutput:
        self.t += 1
        t = self.t
        status = [int(TrackStatus.NEW)] * 2 if t == 0 else [int(TrackStatus.TRACKED)] * 2
        if t in (1, 2):
            status[1] = int(TrackStatus.MISSING)
        positions = torch.tensor([[10.0, 20.0], [30.0 + (50.0 if t in (1, 2) else 0.0), 40.0]])
        return TrackerOutput(
            ids=torch.tensor([0, 1]),
            positions=positions,
            status=torch.tensor(status, dtype=torch.uint8),
            confidence=torch.tensor([0.9, math.nan if t in (1, 2) else 0.9]),
            age=torch.full((2,), t),
            frame_index=t,
        )


def test_missing_rows_are_not_alive_and_a_track_that_came_back_is_counted_apart() -> None:
    run = run_tracker(MissingTracker(), [None] * 4)
    assert run.alive.tolist() == [[True, True], [True, False], [True, False], [True, True]]
    assert math.isnan(float(run.positions[1, 1, 0])) and run.end_frame.tolist() == [-1, -1]
    assert int((run.rows["status"] == int(TrackStatus.MISSING)).sum()) == 2  # the rows are kept
    m = round_trip_metrics(run)
    assert m["alive"] == 1.0 and m["alive_every_frame"] == 0.5 and m["came_back"] == 0.5
    assert m["recall@1"] == 1.0 and m["recall@1_every_frame"] == 0.5
    assert m["survival"] == [1.0, 0.5, 0.5, 1.0]
    truth = run.points0[None].expand(4, -1, -1)
    per_frame = truth_metrics(run, truth, torch.ones(4, 2, dtype=torch.bool))["per_frame"]
    assert per_frame["alive"] == [1.0, 0.5, 0.5, 1.0]
    assert per_frame["alive_every_frame"] == [1.0, 0.5, 0.5, 0.5] and per_frame["came_back"] == [0.0, 0.0, 0.0, 0.5]
    assert per_frame["recall@1"] == [1.0, 0.5, 0.5, 1.0]  # the MISSING rows' far-off prediction is not scored


def test_track_rows_errors_from_each_tracks_start() -> None:
    run = run_tracker(ScriptedTracker(), [None] * 4)

    def truth(points: torch.Tensor, frame: int) -> tuple[torch.Tensor, torch.Tensor]:
        steps = torch.arange(4, dtype=torch.float64)[:, None, None] - frame  # the truth moves +1 px in x per frame
        positions = points[None] + torch.cat([steps, torch.zeros_like(steps)], dim=-1)
        return positions, torch.ones(4, points.shape[0], dtype=torch.bool)

    rows = track_rows(run, truth)
    zero = rows["id"] == 0
    assert np.allclose(rows["error"][zero], 0.0)  # id 0 moves exactly as the truth does
    one = (rows["id"] == 1) & (rows["frame"] == 1)
    assert np.allclose(rows["error"][one], math.hypot(1.0, 1.0))
    assert rows["visible"].all() and rows["score"].shape == rows["error"].shape


class OracleTracker:
    """Reports the exact truth of its start points while they are visible (the best any tracker can do)."""

    def __init__(self, sequence: RealisticSequence, points: torch.Tensor) -> None:
        self.truth = sequence.truth(points)
        self.t = -1

    def update(self, frame: object) -> TrackerOutput:
        self.t += 1
        n = self.truth.layer.shape[0]
        seen = self.truth.visible[: self.t + 1].all(dim=0)
        ended = ~seen & self.truth.visible[: self.t].all(dim=0) if self.t else torch.zeros(n, dtype=torch.bool)
        rows = seen | ended
        status = torch.where(seen, int(TrackStatus.TRACKED if self.t else TrackStatus.NEW), int(TrackStatus.LOST))
        return TrackerOutput(
            ids=torch.arange(n)[rows],
            positions=self.truth.positions[self.t][rows].float(),
            status=status[rows].to(torch.uint8),
            confidence=torch.ones(int(rows.sum())),
            age=torch.full((int(rows.sum()),), self.t),
            frame_index=self.t,
        )


def test_evaluate_tracking_oracle_and_lk_share_start_points() -> None:
    seq = RealisticSequence("coins", num_frames=8, image_size=(96, 128), seed=0)
    grid = torch.stack(torch.meshgrid(torch.arange(8.0, 120, 8), torch.arange(8.0, 90, 8), indexing="xy"), -1)
    points = grid.reshape(-1, 2).double()
    points = points[seq.truth(points).visible[0]]
    trackers = {
        "oracle": lambda start: OracleTracker(seq, points),
        "lk": lambda start: LKTracker(points=start, redetect=False),
    }
    res = evaluate_tracking(trackers, [seq], rows=True)
    oracle, lk = res["methods"]["oracle"]["metrics"], res["methods"]["lk"]["metrics"]
    assert oracle["num_tracks"] == lk["num_tracks"] == points.shape[0]
    for t in range(8):
        assert oracle["per_frame"]["recall@1"][t] == pytest.approx(oracle["per_frame"]["alive"][t])
        assert oracle["per_frame"]["alive"][t] == pytest.approx(oracle["per_frame"]["trackable"][t])
    assert oracle["end"]["precision@1"] == 1.0 and oracle["lost_visible"] == 0
    assert "foreground" in oracle and oracle["foreground"]["num_tracks"] > 0
    assert 0 < lk["end"]["alive"] <= 1 and lk["reasons"]
    rows = res["methods"]["oracle"]["rows"]
    assert np.allclose(rows["error"][rows["status"] != int(TrackStatus.LOST)], 0.0, atol=1e-3)
    assert res["clips"] == ["coins"]


def test_evaluate_round_trip_of_a_still_clip_and_selc_defaults() -> None:
    frames = torch.from_numpy(IMAGE[:96, :128].copy()).float()[None].div(255).expand(3, 1, -1, -1)
    clip = round_trip_clip(frames, camera="clean", name="still")
    trackers = {
        "selc": lambda start: SELCTracker(SELCDescriptor(), max_points=15),
        "lk": lambda start: LKTracker(max_points=15, points=start, border=0),  # the tracker's border (0)
    }
    res = evaluate_round_trip(trackers, [clip])
    lk, selc = res["methods"]["lk"]["metrics"], res["methods"]["selc"]["metrics"]
    assert lk["num_tracks"] == selc["num_tracks"] == 15
    assert lk["alive"] > 0.9 and lk["recall@1"] > 0.9 and lk["median_error"] < 0.1
    assert len(lk["survival"]) == 5 and res["methods"]["lk"]["clips"][0]["name"] == "still"


def test_reports_tables_and_plot(tmp_path: Path) -> None:
    seq = RealisticSequence(
        "coins", num_frames=4, image_size=(96, 128), seed=1, objects=ForegroundObjects(count=(0, 0))
    )
    trackers = {"lk": lambda start: LKTracker(max_points=20)}
    report = {
        "labels": {"lk": "LK"},
        "conditions": {
            "clean": {
                "truth": evaluate_tracking(trackers, [seq]),
                "round_trip": evaluate_round_trip(trackers, [seq.round_trip(2)]),
            }
        },
    }
    assert truth_table(report).splitlines()[2].startswith("| clean | LK | 20 |")
    assert round_trip_table(report).splitlines()[2].startswith("| clean | LK | 20 |")
    assert "FORWARD_BACKWARD" in reasons_table(report) or "alive at end" in reasons_table(report)
    path = plot_survival(report, tmp_path / "survival.png")
    assert Path(path).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_benchmark_script_end_to_end(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import tracking as bench  # noqa: E402

    code = bench.main(
        [
            "--descriptor",
            "random",
            "--sequences",
            "1",
            "--frames",
            "3",
            "--round-trip",
            "1",
            "--image-size",
            "64",
            "96",
            "--max-points",
            "10",
            "--out",
            str(tmp_path),
            "--rows",
        ]
    )
    assert code == 0
    report = json.loads((tmp_path / "tracking.json").read_text())
    assert set(report["conditions"]) == {"clean", "low_quality"}
    assert set(report["conditions"]["clean"]["truth"]["methods"]) == {"selc", "lk"}
    for name in ("tracking.md", "tracking.png", "tracking_truth_table.rst", "tracking_rows.npz"):
        assert (tmp_path / name).is_file()
    assert "## Round trip" in (tmp_path / "tracking.md").read_text()


def test_benchmark_reads_a_folder_of_frames_or_a_video(tmp_path: Path) -> None:
    import cv2

    sys.path.insert(0, str(ROOT / "benchmarks"))
    import tracking as bench  # noqa: E402

    folder = tmp_path / "frames"
    folder.mkdir()
    writer = cv2.VideoWriter(str(tmp_path / "clip.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (128, 96))
    for k in range(5):
        frame = moved(2 * k, 0)[:96, :128]
        cv2.imwrite(str(folder / f"frame{k}.png"), frame)
        writer.write(cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_GRAY2BGR))
    writer.release()
    for source in (folder, tmp_path / "clip.avi"):
        frames = bench._load_clip(source, 4)
        assert len(frames) == 4 and frames[0].shape == (1, 96, 128)
        clip = round_trip_clip(frames, camera="low_quality")
        res = evaluate_round_trip({"lk": lambda start: LKTracker(max_points=20)}, [clip])
        assert 5 < res["methods"]["lk"]["metrics"]["num_tracks"] <= 20


def test_compare_real_tracking_puts_runs_side_by_side(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import compare_real_tracking as bench  # noqa: E402

    def run(alive: float, recall: float) -> dict:
        methods = {name: {"metrics": {"alive": alive, "recall@3": recall}} for name in ("selc", "lk")}
        return {"benchmark": "real_tracking", "results": {"clip, round trip, clean": {"methods": methods}}}

    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(run(0.8, 0.75)))
    b.write_text(json.dumps(run(0.9, 0.5)))
    args = [f"32 px={a}", f"patch_size=16={b}", "--methods", "selc", "--out", str(tmp_path), "--name", "c"]
    assert bench.main(args) == 0
    lines = (tmp_path / "c.md").read_text().splitlines()
    assert lines[0] == "| footage | method | 32 px: alive / R@3 % | patch_size=16: alive / R@3 % |"
    assert lines[2] == "| clip, round trip, clean | selc | 80.0 / 75.0 | 90.0 / 50.0 |" and len(lines) == 3
    assert (tmp_path / "c_table.rst").read_text().startswith(".. list-table::")
    (tmp_path / "other.json").write_text(json.dumps({"benchmark": "drift"}))
    with pytest.raises(SystemExit, match="not a results file"):
        bench.main([f"x={tmp_path / 'other.json'}", "--out", str(tmp_path)])
    with pytest.raises(SystemExit, match="no results file"):
        bench.main([f"x={tmp_path / 'missing.json'}", "--out", str(tmp_path)])


def test_step_calls_times_each_step_and_writes_its_table() -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import step_calls as bench  # noqa: E402

    ms = bench.time_steps("eager", [2], repeats=1)
    assert set(ms) == set(bench.STEPS) and all(ms[s][2] > 0 for s in bench.STEPS)
    per = {"onnxruntime": {s: {"2": 1.0} for s in bench.STEPS}, "eager": {s: {"2": 3.0} for s in bench.STEPS}}
    payload = {"counts": [2], "repeats": 1, "matmul_gflops": 50.0, "ms": per}
    table = bench.rst_table(payload)
    assert "   * - photometric\n     - 2\n     - 1.00\n     - 3.00\n     - 3.00\n" in table and "graph" not in table
    # with numba, each step also as the exported graphs that run without it, in their own columns
    graph = bench.time_graphs([2], repeats=1)
    assert set(graph) == set(bench.STEPS) and all(graph[s][2] > 0 for s in bench.STEPS)
    payload["ms"]["onnxruntime_graph"] = {"photometric": {"2": 4.0}}
    table = bench.rst_table(payload)
    assert "   * - photometric\n     - 2\n     - 1.00\n     - 3.00\n     - 3.00\n     - 4.00\n     - 4.00" in table
    assert "   * - match\n     - 2\n     - 1.00\n     - 3.00\n     - 3.00\n     - -\n     - -" in table
    with pytest.raises(SystemExit, match="positive"):
        bench.main(["--counts", "0"])


def test_lk_track_loop_alternates_the_loops_and_keeps_each_frames_fastest_pass() -> None:
    """The loops take turns frame by frame; a loop's time per frame is its fastest pass, and a slow loop does not
    slow the others' figures."""
    import time

    import cv2

    sys.path.insert(0, str(ROOT / "benchmarks"))
    import lk_track_loop as bench  # noqa: E402

    frames = [np.ascontiguousarray(moved(k, 0)[:96, :128]) for k in range(4)]
    order: list[str] = []

    def fast(*args, **kwargs):  # type: ignore[no-untyped-def]
        order.append("fast")
        return cv2.calcOpticalFlowPyrLK(*args, **kwargs)

    def slow(*args, **kwargs):  # type: ignore[no-untyped-def]
        order.append("slow")
        time.sleep(0.01)
        return cv2.calcOpticalFlowPyrLK(*args, **kwargs)

    runs = bench.lk_track(frames, {"fast": fast, "slow": slow}, repeats=2)
    assert order[:4] == ["fast", "fast", "slow", "slow"]  # frame 1: each loop's two calls, then the next loop
    (fast_ms, fast_alive), (slow_ms, slow_alive) = runs["fast"], runs["slow"]
    assert len(fast_ms) == len(slow_ms) == 3 and fast_alive == slow_alive > 0
    assert min(slow_ms) >= 20.0 > max(fast_ms)  # two sleeps of 10 ms per frame in the slow loop only
    assert order.count("fast") == 2 * 2 * 3  # two passes, three tracked frames, forward and backward
    row = {"clip": "c", "size": "128x96", "opencv_ms": 1.0, "selc_ms": 4.0, "lk_pass_ms": 2.0, "selc_ratio": 4.0}
    row |= {"lk_pass_ratio": 2.0, "opencv_alive": 3, "selc_alive": 3, "lk_pass_alive": 3}
    payload = {"rows": [row], "config": {"frames": 4, "repeats": 2}, "matmul_gflops": 71.25}
    assert "matmul 71.2 GFLOP/s in the same run" in bench.rst_table(payload)  # the caption's figures filled in


def test_stage_benchmark_interleaves_the_lk_front_end_and_reports_each_pass(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from kornia_selc.data import available_footage

    if "carphone_pristine" not in set(available_footage()):
        pytest.skip("carphone_pristine is not on this machine")
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import tracker_stages as bench  # noqa: E402

    out = tmp_path / "stages.json"
    args = ["--sizes", "176x144", "--frames", "3", "--repeats", "2", "--backend", "eager", "--out", str(out)]
    order: list[str] = []
    timed = bench._timed

    def record(clock, update, frame):  # type: ignore[no-untyped-def]
        order.append(type(update.__self__).__name__)
        return timed(clock, update, frame)

    monkeypatch.setattr(bench, "_timed", record)
    assert bench.main(args) == 0
    lk, selc = "LKTracker", "SELCTracker"  # each goes first on every other frame, swapped from pass to pass
    assert order == [lk, selc, selc, lk] + [selc, lk, lk, selc]
    (row,) = json.loads(out.read_text())["rows"]
    assert row["repeats"] == 2 and len(row["ratio_per_pass"]) == 2 and row["timed_frames"] == 2
    assert row["ratio_selc_over_lk"] == pytest.approx(row["selc_ms"] / row["lk_ms"])
    assert sum(row["stage_ms"].values()) == pytest.approx(row["selc_ms"], rel=1e-6)
    # the LK front end refills with the tracker's corners: on the carphone clip both follow about as many tracks
    assert abs(row["lk_tracked_per_frame"] - row["tracked_per_frame"]) <= 0.1 * row["tracked_per_frame"]
    with pytest.raises(SystemExit):
        bench.main(["--repeats", "0", "--out", str(out)])
    # --color bgr: both sides get the 8-bit BGR frame and convert it themselves
    shapes: list[tuple[str, tuple[int, ...]]] = []

    def shape(clock, update, frame):  # type: ignore[no-untyped-def]
        shapes.append((type(update.__self__).__name__, frame.shape))
        return timed(clock, update, frame)

    monkeypatch.setattr(bench, "_timed", shape)
    colour = ["--color", "bgr", "--repeats", "1"]
    assert bench.main(args[:4] + colour + args[6:]) == 0
    assert len(shapes) == 4 and set(shapes) == {(lk, (144, 176, 3)), (selc, (144, 176, 3))}
    payload = json.loads(out.read_text())
    assert payload["config"]["color"] == "bgr" and "BGR frames" in bench.rst_table(payload)
    assert "8-bit gray frames" in bench.rst_table({**payload, "config": {**payload["config"], "color": "gray"}})
