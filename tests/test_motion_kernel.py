"""The geometric check as a compiled loop (numba, :mod:`kornia_selc._motion_kernel`) against its definition in
torch (:class:`~kornia_selc.tracker.acceptance.LocalMotionCheck` with ``compiled=False``)."""

from __future__ import annotations

import importlib.util
import logging

import pytest
import torch
from _handmade import frame_matches

from kornia_selc import SELCDescriptor
from kornia_selc.backends import make_backend, runs_loops
from kornia_selc.tracker import SELCTracker, TrackerConfig
from kornia_selc.tracker.acceptance import LocalMotionCheck, default_acceptance

pytestmark = pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba is not installed")


def _scene(count: int, seed: int, outliers: int = 5) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``count`` tracks at random sub-pixel positions of a 320x240 frame (no two neighbours at one distance), a
    smooth camera motion (a rotation and a zoom), two independently moving objects, ``outliers`` wrong matches
    and a few rows already refused (one with a motion that is not finite); returns previous, positions, ok."""
    generator = torch.Generator().manual_seed(seed)
    prev = torch.rand(count, 2, generator=generator) * torch.tensor([320.0, 240.0])
    centre = torch.tensor([160.0, 120.0])
    angle, zoom = 0.02, 1.01
    rot = torch.tensor([[1.0, -angle], [angle, 1.0]]) * zoom
    positions = (prev - centre) @ rot.T + centre + torch.tensor([2.0, -1.0])
    positions[prev[:, 0] < 60] += torch.tensor([-7.0, 3.0])  # an object of its own
    positions[(prev[:, 0] > 250) & (prev[:, 1] > 180)] += torch.tensor([0.0, 9.0])  # and another
    positions += torch.randn(count, 2, generator=generator) * 0.3
    bad = torch.randperm(count, generator=generator)[:outliers]
    positions[bad] += torch.randn(int(bad.numel()), 2, generator=generator) * 15.0
    ok = torch.rand(count, generator=generator) > 0.1
    ok[0] = False
    positions[0] = float("nan")
    return prev, positions, ok


def _both(check: LocalMotionCheck, prev: torch.Tensor, positions: torch.Tensor, ok: torch.Tensor) -> tuple:
    out = []
    for compiled in (False, True):
        matches = frame_matches(prev, positions.clone(), ok=ok.clone())
        part = LocalMotionCheck(**{**vars(check), "compiled": compiled})
        reject = part(matches)
        out.append((reject & ok, matches.scores["motion_residual"], matches.scores.get("motion_threshold")))
    return out[0], out[1]


@pytest.mark.parametrize("count", [4, 9, 60, 300])
@pytest.mark.parametrize(
    "settings",
    [
        {},
        {"adaptive": 0.0},
        {"radius": 25.0},
        {"neighbours": 4, "min_neighbours": 2, "min_agree": 1, "relative": 0.0},
        {"neighbours": 12, "min_agree": 3, "max_growth": 4.0, "adaptive": 10.0},
    ],
)
def test_compiled_check_decides_as_the_torch_check(count: int, settings: dict) -> None:
    check = LocalMotionCheck(threshold=2.0, **settings)
    for seed in range(3):
        (reject_t, residual_t, limit_t), (reject_c, residual_c, limit_c) = _both(check, *_scene(count, seed))
        assert torch.equal(reject_t, reject_c)
        torch.testing.assert_close(residual_c, residual_t, atol=1e-4, rtol=1e-5, equal_nan=True)
        if limit_t is not None:
            assert limit_c is not None
            assert abs(float(limit_c[0]) - float(limit_t[0])) < 1e-4


def test_compiled_check_rejects_the_outliers_and_keeps_the_objects() -> None:
    ys, xs = torch.meshgrid(torch.arange(20.0, 220.0, 20.0), torch.arange(20.0, 300.0, 20.0), indexing="ij")
    prev = torch.stack([xs.flatten(), ys.flatten()], dim=1) + torch.rand(140, 2) * 0.01  # no exact ties
    motion = torch.tensor([3.0, 0.0]).expand_as(prev).clone()
    box = (prev[:, 0] > 200) & (prev[:, 1] > 120)
    motion[box] = torch.tensor([-6.0, 4.0])
    motion[40] = torch.tensor([3.0, 9.0])
    check = LocalMotionCheck(threshold=1.5, compiled=True)
    matches = frame_matches(prev, prev + motion)
    assert check(matches).nonzero().flatten().tolist() == [40]
    assert float(matches.scores["motion_residual"][40]) == pytest.approx(9.0, abs=1e-3)
    ok = torch.zeros(140, dtype=torch.bool)
    ok[[5, 77]] = True
    assert check(frame_matches(prev, prev + motion, ok=ok))[[5, 77]].all()  # no support: rejected


def test_compiled_check_logs_its_first_call(caplog: pytest.LogCaptureFixture) -> None:
    from kornia_selc import _motion_kernel

    caplog.set_level(logging.INFO, logger="kornia_selc.backends")
    _motion_kernel._loop.ready = False  # noqa: SLF001
    prev, positions, ok = _scene(20, 0)
    LocalMotionCheck(threshold=2.0, compiled=True)(frame_matches(prev, positions, ok=ok))
    assert any("the geometric check's loop" in r.getMessage() for r in caplog.records)


def test_the_onnxruntime_backend_runs_the_compiled_check(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("onnxruntime")
    net = SELCDescriptor.from_pretrained()
    cfg = TrackerConfig()
    ort, eager = make_backend(net, "onnxruntime"), make_backend(net, "eager")
    assert runs_loops(ort) and not runs_loops(eager)
    for backend, compiled in ((ort, True), (eager, False)):
        parts = default_acceptance(cfg, (144, 176), backend)
        assert [p.compiled for p in parts if isinstance(p, LocalMotionCheck)] == [compiled]
    monkeypatch.setenv("KORNIA_SELC_NUMBA", "0")
    assert not runs_loops(ort)
    tracker = SELCTracker(net, backend="onnxruntime", max_points=20)
    tracker.update(torch.rand(1, 1, 96, 128))
    assert not any(getattr(p, "compiled", False) for p in tracker._parts)  # noqa: SLF001
