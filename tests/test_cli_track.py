"""The ``kornia-selc track`` and ``kornia-selc demo`` commands on tiny inputs written by the tests."""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

import cv2
import numpy as np
import pytest
import skimage.data

from kornia_selc import descriptor as descriptor_module
from kornia_selc.cli import main

_CAMERA = skimage.data.camera()
COLUMNS = ["frame", "id", "x", "y", "status", "confidence", "age", "reason"]
STATUS_NAMES = ["tracked", "new", "lost", "missing"]


def _frames(n: int = 6) -> list[np.ndarray]:
    return [np.ascontiguousarray(_CAMERA[150 : 150 + 96, 150 + 2 * k : 150 + 2 * k + 128]) for k in range(n)]


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("video") / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 10.0, (128, 96))
    assert writer.isOpened()
    for frame in _frames():
        writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    writer.release()
    return path


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("frames")
    for k, frame in enumerate(_frames(5)):
        cv2.imwrite(str(path / f"frame{k}.png"), frame)
    return path


def _read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_track_video_writes_npz_csv_and_video(video: Path, weights: Path, tmp_path: Path, capsys) -> None:
    prefix = tmp_path / "out" / "clip"
    annotated = tmp_path / "out" / "annotated.avi"
    rc = main(
        [
            "track",
            str(video),
            "--weights",
            str(weights),
            "--out",
            str(prefix),
            "--max-points",
            "20",
            "--video-out",
            str(annotated),
            "--threads",
            "1",
        ]
    )
    assert rc == 0
    captured = capsys.readouterr()
    note, line = captured.out.strip().splitlines()[-2:]
    assert line.startswith("frames=6 ") and "ms_per_frame=" in line
    assert "ms_per_frame leaves out the first frame (warm-up)" in note
    fields = dict(item.split("=", 1) for item in line.split())
    assert float(fields["first_frame_ms"]) > 0 and float(fields["ms_per_frame"]) > 0
    data = np.load(prefix.with_suffix(".npz"))
    assert sorted(data.files) == sorted([*COLUMNS, "status_names", "reason_names"])
    assert data["status_names"].tolist() == STATUS_NAMES and data["reason_names"][2] == "low_confidence"
    assert set(data["frame"].tolist()) == set(range(6))
    assert data["x"].dtype == np.float32 and data["id"].dtype == np.int64 and data["reason"].dtype == np.uint8
    rows = _read_csv(prefix.with_suffix(".csv"))
    assert list(rows[0]) == COLUMNS and len(rows) == len(data["id"])
    assert {r["status"] for r in rows} <= set(STATUS_NAMES) and rows[0]["status"] == "new"
    # names in the CSV, codes in the npz, the same rows; live rows have no reason, lost rows have one
    assert [r["status"] for r in rows] == data["status_names"][data["status"]].tolist()
    assert [r["reason"] for r in rows] == data["reason_names"][data["reason"]].tolist()
    live = np.isin(data["status"], [0, 1])
    assert (data["reason"][live] == 0).all() and (data["reason"][data["status"] == 2] > 0).all()
    # the summary counts the rows written
    assert int(fields["rows"]) == len(rows) and int(fields["tracks"]) == len(np.unique(data["id"]))
    for code, name in enumerate(STATUS_NAMES):
        assert int(fields[f"{name}_rows"]) == int((data["status"] == code).sum())
    # the progress bar's last count is the last frame's rows
    last = data["frame"] == 5
    assert f"rows={len(rows)}" in captured.err and f"tracked={int((data['status'][last] == 0).sum())}" in captured.err
    capture = cv2.VideoCapture(str(annotated))
    heights = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        heights.append(frame.shape[0])
        assert frame.shape[1:] == (128, 3)
    # six frames, each the picture below a band (frame number, counts, legend) of one height
    assert len(heights) == 6 and len(set(heights)) == 1 and 96 + 30 < heights[0] < 96 + 90


def test_track_video_out_keeps_colour(weights: Path, tmp_path: Path) -> None:
    astronaut = skimage.data.astronaut()[100:196, 150:278]  # RGB
    path = tmp_path / "colour.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 10.0, (128, 96))
    for k in range(3):
        writer.write(cv2.cvtColor(np.ascontiguousarray(np.roll(astronaut, k, axis=1)), cv2.COLOR_RGB2BGR))
    writer.release()
    annotated = tmp_path / "annotated.avi"
    argv = ["track", str(path), "--weights", str(weights), "--out", str(tmp_path / "t"), "--quiet"]
    assert main([*argv, "--max-points", "5", "--video-out", str(annotated)]) == 0
    ok, frame = cv2.VideoCapture(str(annotated)).read()
    assert ok and frame.shape[1:] == (128, 3)
    frame = frame[-96:]  # below the band
    expected = cv2.cvtColor(astronaut, cv2.COLOR_RGB2BGR).astype(int)
    assert np.abs(frame[..., 0].astype(int) - frame[..., 2]).mean() > 20  # not gray
    assert np.median(np.abs(frame.astype(int) - expected)) < 12  # the frame's own colours (MJPG twice)


def test_track_folder_with_options(folder: Path, weights: Path, tmp_path: Path, capsys) -> None:
    prefix = tmp_path / "tracks"
    rc = main(
        [
            "track",
            str(folder),
            "--weights",
            str(weights),
            "--out",
            str(prefix),
            "--max-points",
            "10",
            "--patch-size",
            "16",
            "--levels",
            "1",
            "--backend",
            "eager",
            "--device",
            "cpu",
            "--max-frames",
            "3",
            "--detector",
            "shi-tomasi",
            "--quiet",
        ]
    )
    assert rc == 0 and capsys.readouterr().out == ""
    data = np.load(prefix.with_suffix(".npz"))
    assert set(data["frame"].tolist()) == {0, 1, 2}
    assert int((data["frame"] == 0).sum()) == 10


def test_track_default_output_name(folder: Path, weights: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["track", str(folder), "--weights", str(weights), "--max-frames", "2", "--quiet"]) == 0
    out = tmp_path / "selc_outputs"
    assert sorted(p.name for p in out.iterdir()) == [f"{folder.name}_tracks.csv", f"{folder.name}_tracks.npz"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["selc_outputs"]  # nothing beside it


def test_track_errors(tmp_path: Path, weights: Path, video: Path, capsys) -> None:
    missing = tmp_path / "nothing.mp4"
    assert main(["track", str(missing), "--weights", str(weights)]) == 1
    assert str(missing) in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["track", str(empty), "--weights", str(weights)]) == 1
    err = capsys.readouterr().err
    assert "no image files" in err and str(empty) in err
    garbage = tmp_path / "broken.avi"
    garbage.write_bytes(b"this is not a video" * 50)
    assert main(["track", str(garbage), "--weights", str(weights)]) == 1
    assert str(garbage) in capsys.readouterr().err
    assert main(["track", str(video), "--weights", str(tmp_path / "none.pt")]) == 1
    err = capsys.readouterr().err
    assert "none.pt" in err and "kornia-selc train" in err


def test_demo_without_weights_names_the_file_and_how_to_train(tmp_path: Path, monkeypatch, capsys) -> None:
    missing = tmp_path / "weights" / "selc.pt"
    monkeypatch.setattr(descriptor_module, "default_weights_path", lambda name="selc.pt": missing)
    monkeypatch.chdir(tmp_path)
    assert main(["demo"]) == 1
    err = capsys.readouterr().err
    assert str(missing) in err and "kornia-selc train" in err
    assert not list(tmp_path.iterdir())


def test_demo_runs_once_weights_exist(tmp_path: Path, weights: Path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(descriptor_module, "default_weights_path", lambda name="selc.pt": weights)
    monkeypatch.chdir(tmp_path)
    rc = main(["demo", "--frames", "4", "--size", "96x128", "--max-points", "20", "--threads", "1"])
    assert rc == 0
    captured = capsys.readouterr()
    assert "demo: 100%" in captured.err and "4/4" in captured.err  # the progress bar, on stderr
    lines = captured.out.strip().splitlines()
    assert len(lines) == 1
    fields = dict(item.split("=", 1) for item in lines[0].split())
    assert fields["frames"] == "4" and int(fields["tracks"]) >= 20
    assert float(fields["mean_error_px"]) >= 0 and 0 <= float(fields["within_1px"]) <= 1
    assert float(fields["ms_per_frame"]) > 0
    assert fields["out"] == str(Path("selc_outputs") / "selc_demo.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["selc_outputs"]
    image = cv2.imread(str(tmp_path / "selc_outputs" / "selc_demo.png"))
    # the tracks drawn on the last frame, under a caption band (title, settings, metrics, legend)
    assert image is not None and image.shape[1:] == (128, 3) and image.shape[0] > 96 + 40
    band = image[: image.shape[0] - 96]
    assert band.std() > 10  # text was drawn on the band
    # the legend shows each status in the colour the drawing gives it (the PNG keeps the exact pixels)
    from test_visualization import _has_colour

    from kornia_selc.visualization import STATUS_COLORS

    assert all(_has_colour(band, c, (32, 32, 32)) for c in STATUS_COLORS.values())
    out = tmp_path / "sub" / "demo.png"
    assert main(["demo", "--frames", "3", "--size", "64x80", "--max-points", "5", "--out", str(out)]) == 0
    assert cv2.imread(str(out)).shape[1:] == (80, 3)


def test_track_streams_rows_to_disk_as_it_goes(tmp_path: Path) -> None:
    import torch

    from kornia_selc.commands.track import _TrackFiles
    from kornia_selc.tracker import TrackerOutput

    def output(t: int) -> TrackerOutput:
        return TrackerOutput(
            ids=torch.arange(3) + t,
            positions=torch.full((3, 2), float(t)),
            status=torch.tensor([0, 3, 2], dtype=torch.uint8),
            confidence=torch.tensor([0.9, float("nan"), 0.5]),
            age=torch.full((3,), t, dtype=torch.long),
            frame_index=t,
            reason=torch.tensor([0, 2, 6], dtype=torch.uint8),
        )

    files = _TrackFiles(tmp_path / "run")
    for t in range(4):
        files.add(output(t), t)
        # each frame's rows are on disk once added (not held until the end)
        assert (files._tmp / "frame.bin").stat().st_size == 8 * 3 * (t + 1)
    assert not (tmp_path / "run.npz").exists()
    npz, csv_path = files.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.npz"]  # no temporary file left
    data = np.load(npz)
    assert data["frame"].tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3]
    assert data["status"][:3].tolist() == [0, 3, 2] and data["reason"][:3].tolist() == [0, 2, 6]
    rows = _read_csv(csv_path)
    assert [r["status"] for r in rows[:3]] == ["tracked", "missing", "lost"]
    assert [r["reason"] for r in rows[:3]] == ["none", "low_confidence", "anchor_drift"]
    assert rows[1]["confidence"] == "nan" and files.rows == 12 and files.counts["missing"] == 4
    assert files.tracks == 6


def test_video_out_with_an_unknown_ending_fails_before_any_work(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["track", str(tmp_path / "none.avi"), "--video-out", str(tmp_path / "x.gif")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--video-out" in err and ".avi" in err and "x.gif" in err
    assert not list(tmp_path.iterdir())


@pytest.mark.slow  # two exports of the descriptor: a minute on a loaded 2-core CPU
@pytest.mark.skipif(importlib.util.find_spec("onnxruntime") is None, reason="the onnx extra is not installed")
def test_track_says_when_it_exports_and_when_it_loads_the_cache(
    folder: Path, weights: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    monkeypatch.setenv("KORNIA_SELC_CACHE", str(tmp_path / "cache"))
    argv = ["track", str(folder), "--weights", str(weights), "--max-points", "10", "--backend", "onnxruntime"]
    assert main([*argv, "--out", str(tmp_path / "a")]) == 0
    first = capsys.readouterr().err
    assert "kornia-selc: exporting the descriptor to ONNX" in first and str(tmp_path / "cache") in first
    assert "from the cache" not in first
    assert main([*argv, "--out", str(tmp_path / "b")]) == 0
    second = capsys.readouterr().err
    assert "kornia-selc: loaded the ONNX export of the descriptor from the cache" in second
    assert "exporting" not in second
    assert main([*argv, "--out", str(tmp_path / "c"), "--quiet"]) == 0
    assert "kornia-selc:" not in capsys.readouterr().err  # --quiet: no log lines
    assert np.load(tmp_path / "a.npz")["x"].tolist() == np.load(tmp_path / "b.npz")["x"].tolist()


def test_the_package_log_is_one_line_each_on_stderr_unless_quiet(folder: Path, monkeypatch, capsys) -> None:
    import logging

    import kornia_selc.commands.track as track_module

    def run(args) -> int:
        logging.getLogger("kornia_selc.backends").info("compiling the descriptor (test)")
        logging.getLogger("kornia_selc.backends").debug("not shown")
        return 0

    monkeypatch.setattr(track_module, "run", run)
    assert main(["track", str(folder)]) == 0
    assert capsys.readouterr().err == "kornia-selc: compiling the descriptor (test)\n"
    assert main(["track", str(folder), "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    logging.getLogger("kornia_selc.backends").info("after the command")  # the handler is gone again
    assert capsys.readouterr().err == ""
