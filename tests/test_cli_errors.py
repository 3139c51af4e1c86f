"""Bad command lines get one line on stderr and exit code 1 or 2, never a traceback; Ctrl-C during ``track``
keeps what was tracked; Ctrl-C while the program starts is one line and exit code 130."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import skimage.data
import torch

import kornia_selc.commands.track as track_module
from kornia_selc.cli import main
from kornia_selc.commands._common import resolve_device
from kornia_selc.errors import DeviceError

NO_CUDA = not torch.cuda.is_available()


def _run(argv: list[str], capsys) -> tuple[int, str]:
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse usage errors
        rc = int(exc.code)
    return rc, capsys.readouterr().err


def _one_line(err: str) -> str:
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("frames")
    camera = skimage.data.camera()
    for k in range(6):
        cv2.imwrite(str(path / f"frame{k}.png"), np.ascontiguousarray(camera[150:246, 150 + 2 * k : 278 + 2 * k]))
    return path


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--device", "bogus"], "argument --device: --device 'bogus' is not a torch device"),
        (["--max-frames", "-3"], "argument --max-frames: must be >= 1, got -3"),
        (["--threads", "0"], "argument --threads: must be >= 1, got 0"),
        (["--threads", "-2"], "argument --threads: must be >= 1, got -2"),
        (["--patch-size", "x"], "argument --patch-size: expected a patch side or FINE,COARSE (e.g. 16,32), got 'x'"),
        (["--levels", "two"], "argument --levels: expected a whole number, got 'two'"),
        (["--preset", "slow"], "argument --preset: invalid choice: 'slow'"),
    ],
)
def test_track_usage_errors(folder: Path, argv: list[str], says: str, capsys) -> None:
    rc, err = _run(["track", str(folder), *argv], capsys)
    assert rc == 2 and says in _one_line(err) and err.startswith("kornia-selc track: error:")


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--max-points", "0"], "max_points must be > 0, got 0"),
        (["--min-confidence", "nan"], "min_confidence must be a finite number, got nan"),
        (["--backend", "tensorrt"], "backend must be one of"),
        (["--patch-size", "16,4"], "patch_size (coarse) must be >= 8, got 4"),
    ],
)
def test_track_config_errors(folder: Path, argv: list[str], says: str, capsys) -> None:
    rc, err = _run(["track", str(folder), *argv], capsys)
    assert rc == 1 and says in _one_line(err) and err.startswith("kornia-selc track: error:")


@pytest.mark.skipif(not NO_CUDA, reason="this machine has a CUDA device")
@pytest.mark.parametrize("command", [["track", "in"], ["demo"]])
def test_cuda_on_a_cpu_only_machine(command: list[str], capsys) -> None:
    rc, err = _run([*command, "--device", "cuda"], capsys)
    line = _one_line(err)
    assert rc == 2 and "argument --device" in line and "use --device cpu" in line


def test_resolve_device() -> None:
    assert resolve_device("cpu") == torch.device("cpu")
    with pytest.raises(DeviceError, match="'gpu0' is not a torch device"):
        resolve_device("gpu0")
    with pytest.raises(DeviceError, match="run on cpu, cuda or mps, not meta"):
        resolve_device("meta")
    if NO_CUDA:
        with pytest.raises(DeviceError, match="--device cuda:1: this machine has"):
            resolve_device("cuda:1")


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--keypoints", "0"], "argument --keypoints: must be >= 1, got 0"),
        (["--repetitions", "0"], "argument --repetitions: must be >= 1, got 0"),
        (["--threads", "0"], "argument --threads: must be >= 1, got 0"),
        (["--threads", "-2"], "argument --threads: must be >= 1, got -2"),
        (["--time-budget", "nan"], "argument --time-budget: must be a finite number > 0, got nan"),
    ],
)
def test_bench_usage_errors(argv: list[str], says: str, capsys) -> None:
    rc, err = _run(["bench", "--quick", "--random-init", *argv], capsys)
    assert rc == 2 and says in _one_line(err)


def test_demo_and_eval_usage_errors(capsys) -> None:
    rc, err = _run(["demo", "--frames", "1"], capsys)
    assert rc == 2 and "argument --frames: must be >= 2, got 1" in _one_line(err)
    rc, err = _run(["eval", "drift", "--max-points", "0"], capsys)
    assert rc == 2 and "argument --max-points: must be >= 1" in _one_line(err)


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--photo", "nosuch"], "argument --photo: 'nosuch' is neither an image file nor a photo name (astronaut,"),
        (["--motion", "bad"], "argument --motion: invalid choice: 'bad'"),
        (["--out", "x.xyz"], "argument --out: the picture's format follows its name: give one ending in .png"),
        (["--threads", "1000000"], "argument --threads: must be at most "),
    ],
)
def test_demo_arguments_fail_before_any_work(argv: list[str], says: str, capsys) -> None:
    rc, err = _run(["demo", "--frames", "2", "--size", "64x64", "--quiet", *argv], capsys)
    assert rc == 2 and says in _one_line(err)


def test_missing_weights_file_does_not_suggest_overwriting_the_shipped_one(capsys) -> None:
    rc, err = _run(["demo", "--weights", "nosuch.pt", "--frames", "2"], capsys)
    line = _one_line(err)
    assert rc == 1 and "the --weights file nosuch.pt does not exist" in line and "leave out --weights" in line
    assert "kornia_selc/weights" not in line and "copy" not in line


def test_drift_says_why_summaries_are_missing(tmp_path: Path, capsys) -> None:
    argv = ["eval", "drift", "--methods", "lk", "--photos", "camera", "--frames", "12", "--max-points", "10"]
    argv += ["--image-size", "64", "96", "--summary-frames", "10", "50", "100", "--out", str(tmp_path), "--quiet"]
    assert main(argv) == 0
    says = "no summary at frame 50, 100: the sequences have frames 0 to 11; give --frames 101 or more"
    assert says in capsys.readouterr().out and says in (tmp_path / "drift.md").read_text()


TRAIN_FAST = ["--stage1-steps", "1", "--progress", "false"]


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--checkpoint-every", "0"], "checkpoint_every must be >= 1, got 0"),
        (["--log-every", "0"], "log_every must be >= 1, got 0"),
        (["--clip-length", "1"], "clip_length must be >= 2, got 1"),
        (["--pair-gap-max", "0"], "pair_gap_max must be >= 1, got 0"),
        (["--channels", "a,b"], "channels must be a list of whole numbers such as 4,8,16,16, got item 'a'"),
        (["--channels", "4,8"], "channels must be four whole numbers >= 1, got [4, 8]"),
        (["--lr", "nan"], "lr must be a finite number, got nan"),
        (["--lr", "fast"], "lr must be a number, got 'fast'"),
        (["--seed", "1.5"], "seed must be a whole number, got '1.5'"),
        (["--device", "bogus"], "device 'bogus' is not a torch device"),
        (["--config", "no_such_recipe"], "config file not found: no_such_recipe; give a TOML file or the name"),
        (["--threads", "1000000"], "threads must be in [1, "),
    ],
)
def test_train_setting_errors(argv: list[str], says: str, tmp_path: Path, capsys) -> None:
    rc, err = _run(["train", "--out-dir", str(tmp_path / "run"), *TRAIN_FAST, *argv], capsys)
    assert rc == 1 and says in _one_line(err), err
    assert not (tmp_path / "run").exists()


@pytest.mark.skipif(not NO_CUDA, reason="this machine has a CUDA device")
def test_train_on_cuda_without_cuda(tmp_path: Path, capsys) -> None:
    rc, err = _run(["train", "--out-dir", str(tmp_path / "run"), "--device", "cuda", *TRAIN_FAST], capsys)
    assert rc == 1 and "--device cuda: this machine has a CPU-only torch build" in _one_line(err)


def test_train_recipe_errors(tmp_path: Path, capsys) -> None:
    broken = tmp_path / "broken.toml"
    broken.write_text("[optim\nlr = 1e-3\n")
    rc, err = _run(["train", "--config", str(broken), *TRAIN_FAST], capsys)
    assert rc == 1 and f"config file {broken} is not valid TOML" in _one_line(err)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text('[optim]\nbatch_size = "two"\n')
    rc, err = _run(["train", "--config", str(wrong), *TRAIN_FAST], capsys)
    assert rc == 1 and "batch_size must be a whole number, got 'two'" in _one_line(err)
    wrong.write_text("[optim]\nbatch_size = [2]\nprogress = false\n")
    rc, err = _run(["train", "--config", str(wrong), *TRAIN_FAST], capsys)
    assert rc == 1 and "batch_size must be a whole number, got list [2]" in _one_line(err)
    wrong.write_text("data = 3\n")
    rc, err = _run(["train", "--config", str(wrong), *TRAIN_FAST], capsys)
    assert rc == 1 and "data must be a string, got int 3" in _one_line(err)
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    rc, err = _run(["train", "--out-dir", str(afile), *TRAIN_FAST], capsys)
    assert rc == 1 and f"out_dir {afile} is a file" in _one_line(err)
    assert afile.read_text() == "not a folder"


def test_errors_are_one_line_in_a_real_process(folder: Path) -> None:
    for argv, code in ((["track", str(folder), "--device", "bogus"], 2), (["train", "--lr", "nan"], 1)):
        proc = subprocess.run([sys.executable, "-m", "kornia_selc", *argv], capture_output=True, text=True, timeout=120)
        assert proc.returncode == code and proc.stdout == ""
        _one_line(proc.stderr)


class _Interrupting:
    """A frame dataset whose frame ``at`` raises KeyboardInterrupt, as Ctrl-C does."""

    def __init__(self, frames, at: int) -> None:
        self.frames, self.at, self.fps = frames, at, 10.0

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, k: int):
        if k == self.at:
            raise KeyboardInterrupt
        return self.frames[k]


def test_ctrl_c_during_track_writes_what_was_tracked(folder: Path, weights: Path, tmp_path: Path, monkeypatch, capsys):
    real_open = track_module.open_frames
    monkeypatch.setattr(track_module, "open_frames", lambda source: _Interrupting(real_open(source), at=4))
    prefix, video = tmp_path / "t", tmp_path / "t.avi"
    argv = ["track", str(folder), "--weights", str(weights), "--out", str(prefix), "--video-out", str(video)]
    rc, err = _run([*argv, "--max-points", "10", "--quiet"], capsys)
    assert rc == 130
    assert "interrupted after 4 of 6 frames" in _one_line(err) and str(prefix) + ".npz" in err
    data = np.load(prefix.with_suffix(".npz"))
    assert set(data["frame"].tolist()) == {0, 1, 2, 3}
    assert len(prefix.with_suffix(".csv").read_text().splitlines()) == 1 + len(data["id"])
    capture = cv2.VideoCapture(str(video))
    count = 0
    while capture.read()[0]:
        count += 1
    assert count == 4  # the video was closed properly: every written frame decodes
    assert not [p.name for p in tmp_path.iterdir() if ".tmp" in p.name]


def test_commands_run_one_thread_unless_told_and_the_count_is_bounded(monkeypatch) -> None:
    from kornia_selc._threads import default_threads, max_threads, set_threads
    from kornia_selc.commands._common import apply_threads
    from kornia_selc.errors import DTypeError, ValueRangeError

    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert default_threads() == 1
    monkeypatch.setenv("OMP_NUM_THREADS", str(max_threads()))
    assert default_threads() == max_threads()
    monkeypatch.setenv("OMP_NUM_THREADS", str(max_threads() + 1))  # more than the CPUs: ignored
    assert default_threads() == 1
    monkeypatch.delenv("OMP_NUM_THREADS")
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(max_threads())
        apply_threads(None)  # a command without --threads
        assert torch.get_num_threads() == 1 and cv2.getNumThreads() == 1
        with pytest.raises(ValueRangeError, match=rf"--threads must be in \[1, {max_threads()}\], got 1000000"):
            set_threads(1000000, "--threads")
        with pytest.raises(DTypeError, match="threads must be an int"):
            set_threads(1.5)  # type: ignore[arg-type]
    finally:
        torch.set_num_threads(before)


def test_the_commands_thread_count_is_the_trackers_unless_torch_threads_is_given() -> None:
    from kornia_selc._threads import max_threads
    from kornia_selc.cli import build_parser
    from kornia_selc.commands._common import tracker_config

    parser = build_parser()
    n = max_threads()
    assert tracker_config(parser.parse_args(["track", "clip.mp4"]), n).torch_threads == n
    given = parser.parse_args(["track", "clip.mp4", "--torch-threads", "none", "--preset", "lk-first"])
    config = tracker_config(given, n)
    assert config.torch_threads is None and config.lk_pass.enabled


@pytest.mark.parametrize(
    "argv, words",
    [
        (["demo", "--size", "99999x99999"], ["--size", "4096x4096"]),
        (["eval", "drift", "--out", ""], ["--out", "empty"]),
        (["train", "--config", "tiny", "--out-dir", ""], ["out_dir", "empty"]),
    ],
)
def test_empty_or_huge_output_arguments_fail_before_any_work(argv, words, tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    assert code not in (0, None)
    err = capsys.readouterr().err
    assert all(w in err for w in words), err
    assert not list(tmp_path.iterdir())


def test_ctrl_c_while_starting_is_one_line_and_exit_code_130(folder: Path, weights: Path, tmp_path: Path) -> None:
    argv = [sys.executable, "-m", "kornia_selc", "track", str(folder), "--weights", str(weights), "--quiet"]
    lines = []
    # the import of torch takes seconds: most delays land in it (Python's own start-up, before the package,
    # takes well under 1 s); a later one lands in the tracking, which is one line and 130 as well
    for delay in (1.0, 2.0, 3.0, 5.0):
        proc = subprocess.Popen(
            [*argv, "--out", str(tmp_path / f"t{delay}")],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # not ignored, as in a terminal
        )
        time.sleep(delay)
        if proc.poll() is not None:  # done before the signal (a fast machine): nothing to interrupt
            proc.communicate()
            continue
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert "Traceback" not in err
        if proc.returncode == 0:  # the signal came as the finished command was exiting: nothing left to stop
            assert (tmp_path / f"t{delay}.npz").is_file() and err == ""
            continue
        assert proc.returncode == 130, err
        lines.append(_one_line(err))
        assert "interrupted" in lines[-1]
    assert any(line == "kornia-selc: interrupted while starting" for line in lines), lines


_REAL_WRITER = cv2.VideoWriter


class _FullDiskWriter:
    """A cv2.VideoWriter on a disk that fills up after ``room`` frames: later frames are dropped without an
    error (as OpenCV does), or with ``raises``, the write raises ENOSPC."""

    fourcc = staticmethod(_REAL_WRITER.fourcc)
    room, raises = 0, False

    def __init__(self, *args) -> None:
        self.inner = _REAL_WRITER(*args)

    def isOpened(self) -> bool:  # noqa: N802 (OpenCV's name)
        return self.inner.isOpened()

    def write(self, frame: np.ndarray) -> None:
        if self.room == 0:
            if self.raises:
                raise OSError(28, "No space left on device")
            return
        self.room -= 1
        self.inner.write(frame)

    def release(self) -> None:
        self.inner.release()


@pytest.mark.parametrize("raises", [False, True])
def test_video_onto_a_full_disk_is_an_error(
    folder: Path, weights: Path, tmp_path: Path, monkeypatch, capsys, raises: bool
) -> None:
    monkeypatch.setattr(cv2, "VideoWriter", type("W", (_FullDiskWriter,), {"room": 3, "raises": raises}))
    prefix, video = tmp_path / "t", tmp_path / "t.avi"
    argv = ["track", str(folder), "--weights", str(weights), "--out", str(prefix), "--video-out", str(video)]
    rc, err = _run([*argv, "--max-points", "10", "--quiet"], capsys)
    assert rc == 1
    line = _one_line(err)
    if raises:
        assert line == f"kornia-selc track: error: cannot write the video {video}: [Errno 28] No space left on device"
        assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing half written is left
    else:
        assert f"the video {video} is incomplete" in line and "holds 3 of the 6 frames" in line and "disk full" in line
        assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv", "t.npz"]  # the rows are fine; no video


def test_video_with_room_is_moved_in_place(folder: Path, weights: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(cv2, "VideoWriter", type("W", (_FullDiskWriter,), {"room": 6}))
    prefix, video = tmp_path / "t", tmp_path / "t.avi"
    argv = ["track", str(folder), "--weights", str(weights), "--out", str(prefix), "--video-out", str(video)]
    rc, _ = _run([*argv, "--max-points", "10", "--quiet"], capsys)
    assert rc == 0 and sorted(p.name for p in tmp_path.iterdir()) == ["t.avi", "t.csv", "t.npz"]
    assert int(cv2.VideoCapture(str(video)).get(cv2.CAP_PROP_FRAME_COUNT)) == 6
