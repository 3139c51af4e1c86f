"""The switch of the argument checks (``kornia_selc.checks``) and the tracker's use of it."""

import contextlib
import threading

import numpy as np
import pytest
import torch

import kornia_selc.tracker.tracker as tracker_module
from kornia_selc import DTypeError, SELCDescriptor, SELCTracker, ValueRangeError, checks, checks_enabled
from kornia_selc._checks import check_positive
from kornia_selc.frames import check_unit_range


def test_checks_off_skip_the_checks_and_keep_the_conversions() -> None:
    with pytest.raises(ValueRangeError, match="x must be > 0"):
        check_positive(-1, "x")
    with checks(False):
        assert not checks_enabled()
        assert check_positive(-1, "x") == -1.0  # skipped, still a float
        check_unit_range(torch.full((1, 1, 4, 4), 200.0), "frame")  # a value check (a sync) skipped too
        with checks(True):  # blocks nest
            with pytest.raises(ValueRangeError, match="frame must hold values in"):
                check_unit_range(torch.full((1, 1, 4, 4), 200.0), "frame")
        assert not checks_enabled()
    assert checks_enabled()
    with pytest.raises(ValueRangeError):
        check_positive(-1, "x")


def test_checks_are_restored_after_an_error_and_are_per_thread() -> None:
    with pytest.raises(RuntimeError, match="inside"), checks(False):
        raise RuntimeError("inside")
    assert checks_enabled()
    seen: list[bool] = []
    with checks(False):
        worker = threading.Thread(target=lambda: seen.append(checks_enabled()))
        worker.start()
        worker.join()
    assert seen == [True]  # another thread keeps its own setting
    with pytest.raises(DTypeError, match="enabled must be True or False"):
        with checks("off"):  # type: ignore[arg-type]
            pass


def _run(frames: list[np.ndarray]) -> list[tuple[torch.Tensor, ...]]:
    torch.manual_seed(0)
    tracker = SELCTracker(SELCDescriptor(), max_points=40)
    outs = []
    for frame in frames:
        o = tracker.update(frame)
        outs.append((o.ids, o.positions, o.status, o.confidence, o.reason))
    return outs


def test_tracker_checks_its_inputs_then_runs_its_steps_unchecked(camera: np.ndarray, monkeypatch) -> None:
    tracker = SELCTracker(SELCDescriptor(), max_points=20)
    image = camera[:160, :200]
    with pytest.raises(ValueRangeError, match="frame"):
        tracker.update(image * 255.0)  # a 0..255 float frame is refused with the checks on
    with pytest.raises(ValueRangeError, match="finite"):
        tracker.update(image, points=np.array([[np.nan, 3.0]]))
    seen: list[bool] = []
    track = tracker._track

    def spy(*args, **kwargs):  # type: ignore[no-untyped-def]
        seen.append(checks_enabled())
        return track(*args, **kwargs)

    monkeypatch.setattr(tracker, "_track", spy)
    tracker.update(image)
    tracker.update(np.roll(image, 1, axis=1))
    assert seen == [False] and checks_enabled()
    # the same tracks with the checks left on inside
    frames = [np.roll(image, s, axis=1) for s in range(4)]
    unchecked = _run(frames)
    monkeypatch.setattr(tracker_module, "argument_checks", lambda enabled: contextlib.nullcontext())
    checked = _run(frames)
    for a, b in zip(unchecked, checked):
        for x, y in zip(a, b):
            assert torch.equal(torch.nan_to_num(x.float(), nan=-1.0), torch.nan_to_num(y.float(), nan=-1.0))
