"""The photometric step's compiled loop (numba) against its definition, :func:`photometric_refine` in torch."""

from __future__ import annotations

import importlib.util
import logging

import numpy as np
import pytest
import torch

from kornia_selc.photometric import photometric_refine, sample_windows

pytestmark = pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba is not installed")


def _scene(height: int, width: int, seed: int) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    noise = torch.rand(1, 1, height, width, generator=generator)
    return torch.nn.functional.avg_pool2d(noise, 5, 1, 2)  # smooth texture: the step converges


def _both(image: torch.Tensor, start: torch.Tensor, template: torch.Tensor, *settings: float) -> tuple[dict, dict]:
    from kornia_selc._photometric_kernel import refine_photometric

    ref = photometric_refine(image, start[None], template[None], *settings)  # type: ignore[arg-type]
    points, ncc, accepted = refine_photometric(image[0, 0].numpy(), start.numpy(), template.numpy(), *settings)
    got = {"points": torch.from_numpy(points), "ncc": torch.from_numpy(ncc), "accepted": torch.from_numpy(accepted)}
    return got, {name: value[0] for name, value in ref.items()}


@pytest.mark.parametrize(("window", "iterations", "min_ncc"), [(13, 5, 0.8), (5, 1, 0.5), (9, 3, 0.0)])
def test_the_loop_computes_what_the_torch_step_computes(window: int, iterations: int, min_ncc: float) -> None:
    image = _scene(60, 80, seed=window)
    moved = torch.roll(image, (1, -2), dims=(-2, -1))  # moved by (x=-2, y=1)
    generator = torch.Generator().manual_seed(1)
    inner = torch.rand(150, 2, generator=generator) * torch.tensor([70.0, 50.0]) + 5.0
    edge = torch.tensor([[-3.0, 10.0], [82.0, 30.0], [40.0, -2.5], [0.0, 0.0], [79.5, 59.5]])  # windows past the edge
    points0 = torch.cat([inner, edge])
    template = sample_windows(image, points0[None], window)[0]
    start = points0 + torch.tensor([-2.0, 1.0]) + (torch.rand(155, 2, generator=generator) - 0.5) * 1.2
    got, ref = _both(moved, start, template, iterations, min_ncc, 1.0)
    assert bool(ref["accepted"].sum() > 50)  # the step is taken for many, so the comparison means something
    clear = (ref["ncc"] - min_ncc).abs() > 1e-4  # away from the NCC threshold, where rounding decides
    assert torch.equal(got["accepted"][clear], ref["accepted"][clear])
    torch.testing.assert_close(got["points"], ref["points"], atol=1e-4, rtol=0)
    torch.testing.assert_close(got["ncc"], ref["ncc"], atol=1e-4, rtol=0)
    taken = got["accepted"][:150]  # and it lands on the truth (inside: the roll wraps the edges round)
    truth = points0[:150][taken] + torch.tensor([-2.0, 1.0])
    error, before = ((p[:150][taken] - truth).norm(dim=-1).median() for p in (got["points"], start))
    assert float(error) < (0.01 if iterations > 1 else 0.6 * float(before))  # one step: a good part of the way


def test_the_loop_refuses_what_the_torch_step_refuses() -> None:
    image = _scene(40, 40, seed=3)
    flat = torch.full((1, 13, 13), 0.5)  # a template without texture
    points = torch.tensor([[20.0, 20.0], [float("nan"), 10.0], [10.0, float("inf")], [15.0, 15.0]])
    template = torch.cat([flat, sample_windows(image, points[None, 1:], 13)[0]])
    got, ref = _both(image, points, template, 5, -1.0, 10.0)  # any NCC and shift: the flat one fails on texture
    assert torch.equal(got["accepted"], ref["accepted"])
    assert not bool(got["accepted"][:3].any()) and bool(got["accepted"][3])  # the last one is where it was cut
    torch.testing.assert_close(got["points"], ref["points"], equal_nan=True)  # refused: the given points, NaN kept
    assert bool(torch.isnan(got["ncc"][1:3]).all()) and bool(torch.isnan(ref["ncc"][1:3]).all())


def test_the_first_call_is_logged(monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    from kornia_selc import _photometric_kernel as kernel

    monkeypatch.setattr(kernel._loop, "ready", False)
    image = np.random.default_rng(0).random((30, 30), dtype=np.float32)
    with caplog.at_level(logging.INFO, logger="kornia_selc.backends"):
        kernel.refine_photometric(image, np.array([[15.0, 15.0]], np.float32), image[None, 9:22, 9:22], 5, 0.8, 1.0)
        kernel.refine_photometric(image, np.array([[15.0, 15.0]], np.float32), image[None, 9:22, 9:22], 5, 0.8, 1.0)
    said = [r.getMessage() for r in caplog.records if "photometric step's loop" in r.getMessage()]
    assert len(said) == 1 and ("compiled" in said[0] or "loaded" in said[0])


def test_kornia_selc_numba_0_runs_the_step_as_the_exported_graph(monkeypatch: pytest.MonkeyPatch) -> None:
    from kornia_selc import backends

    assert backends.use_numba()
    monkeypatch.setenv(backends.NUMBA_ENV, "0")
    assert not backends.use_numba()
    monkeypatch.setenv(backends.NUMBA_ENV, "1")
    assert backends.use_numba()
