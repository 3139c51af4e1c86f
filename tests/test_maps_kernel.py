"""The compiled loops of per-scale maps (numba: the match, the peak search, the norm map) against their
definitions in torch (:func:`match_maps`, :func:`match_descriptors`, :attr:`MultiScaleMaps.inverse_norm`)."""

from __future__ import annotations

import importlib.util
import logging

import pytest
import torch

from kornia_selc import SELCDescriptor
from kornia_selc.backends import make_backend
from kornia_selc.config import MatchConfig
from kornia_selc.maps import MultiScaleMaps
from kornia_selc.matching import match_descriptors, match_maps

pytestmark = pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba is not installed")


def _pairs(count: int, seed: int) -> tuple[MultiScaleMaps, MultiScaleMaps, torch.Tensor, torch.Tensor]:
    """The shipped network's maps of ``count`` 32x32 patches of a smooth scene and of the same patches moved by
    a known whole-pixel shift (up to 3 px), the source points and the shifts."""
    generator = torch.Generator().manual_seed(seed)
    scene = torch.nn.functional.avg_pool2d(torch.rand(1, 1, 120, 120, generator=generator), 5, 1, 2)
    corner = torch.randint(8, 80, (count, 2), generator=generator)
    shift = torch.randint(-3, 4, (count, 2), generator=generator)
    p0 = torch.stack([scene[0, :, y : y + 32, x : x + 32] for x, y in corner.tolist()])
    p1 = torch.stack(
        [
            scene[0, :, y + dy : y + dy + 32, x + dx : x + dx + 32]
            for (x, y), (dx, dy) in zip(corner.tolist(), shift.tolist())
        ]
    )
    backend = make_backend(SELCDescriptor.from_pretrained(), "eager")
    with torch.inference_mode():
        maps0, maps1 = backend.describe(p0), backend.describe(p1)
    assert isinstance(maps0, MultiScaleMaps) and isinstance(maps1, MultiScaleMaps)
    points0 = torch.full((count, 2), 15.5) + torch.rand(count, 2, generator=generator) * 4.0 - 2.0
    return maps0, maps1, points0, shift.float()


def _untied(similarity: torch.Tensor) -> torch.Tensor:
    """The maps whose two best cells differ by more than rounding (where float32 and float64 pick one peak)."""
    top = similarity.flatten(1).topk(2, dim=1).values
    return (top[:, 0] - top[:, 1]) > 1e-5


CONFIGS = [
    MatchConfig(),
    MatchConfig(subpixel="quadratic"),
    MatchConfig(refine_window=None, temperature=0.05),
    MatchConfig(refine_window=3, nms_radius=0),
]


@pytest.mark.parametrize("config", CONFIGS, ids=["soft5", "quadratic", "soft-whole", "soft3-nms0"])
def test_the_match_loop_computes_what_match_maps_computes(config: MatchConfig) -> None:
    from kornia_selc._maps_kernel import match_maps as loop

    maps0, maps1, points0, shift = _pairs(120, seed=1)
    with torch.inference_mode():
        ref = match_maps(maps0, points0, maps1, config, mutual=True)
        points1, confidence, margin, back = loop(
            maps0.levels, maps0.inverse_norm, maps1.levels, maps1.inverse_norm, points0, config
        )
        backward = maps0.similarity(maps1.sample(ref["points1"]))
    clear = _untied(ref["similarity"]) & _untied(backward)
    assert int(clear.sum()) > 100  # the comparison covers nearly every row
    torch.testing.assert_close(points1[clear], ref["points1"][clear], atol=1e-4, rtol=0)
    torch.testing.assert_close(back[clear], ref["points0_back"][clear], atol=1e-4, rtol=0)
    torch.testing.assert_close(confidence, ref["confidence"], atol=1e-5, rtol=0)
    torch.testing.assert_close(margin[clear], ref["margin"][clear], atol=1e-5, rtol=0)
    # and it finds the shift: the content at points0 is at points0 - shift in the moved patch
    error = (points1 - (points0 - shift)).norm(dim=-1)
    assert float(error.median()) < 0.5 and float((back - points0).norm(dim=-1).median()) < 0.5


@pytest.mark.parametrize("config", CONFIGS[:2], ids=["soft5", "quadratic"])
def test_the_peak_loop_computes_what_match_descriptors_computes(config: MatchConfig) -> None:
    from kornia_selc._maps_kernel import locate_maps

    maps0, maps1, points0, _ = _pairs(80, seed=2)
    with torch.inference_mode():
        anchors = maps0.sample(points0)
        ref = match_descriptors(anchors, maps1, config)
        points1, confidence, margin = locate_maps(anchors, maps1.levels, maps1.inverse_norm, config)
    clear = _untied(ref["similarity"])
    assert int(clear.sum()) > 70
    torch.testing.assert_close(points1[clear], ref["points1"][clear], atol=1e-4, rtol=0)
    torch.testing.assert_close(confidence, ref["confidence"], atol=1e-5, rtol=0)
    torch.testing.assert_close(margin[clear], ref["margin"][clear], atol=1e-5, rtol=0)


@pytest.mark.parametrize(
    "shapes",
    [
        ((32, 32), (16, 16), (8, 8), (4, 4)),  # the shipped network's levels
        ((20, 30), (10, 15), (5, 7), (3, 2)),  # odd resize ratios
        ((9, 9), (1, 1), (2, 5), (9, 1)),  # one source pixel along an axis
    ],
)
def test_the_norm_loop_computes_the_norm_map(shapes: tuple[tuple[int, int], ...]) -> None:
    from kornia_selc._maps_kernel import inverse_norm

    generator = torch.Generator().manual_seed(len(shapes[0]))
    norms = (0.3, 1.0, 0.5, 2.0)[: len(shapes)]
    levels = [
        torch.nn.functional.normalize(torch.randn(5, 8, h, w, generator=generator), dim=1) * k**0.5
        for (h, w), k in zip(shapes, norms)
    ]
    maps = MultiScaleMaps(levels, squared_norms=norms)
    torch.testing.assert_close(inverse_norm(maps.levels, norms), maps.inverse_norm, atol=0, rtol=2e-6)
    # not the norm of the unresized pixels (which the known norms give): the resize mixes neighbours
    assert float((maps.inverse_norm - sum(norms) ** -0.5).abs().max()) > 1e-3


def test_the_norm_loop_gives_the_network_maps_their_norm() -> None:
    from kornia_selc._maps_kernel import inverse_norm

    maps, _, _, _ = _pairs(16, seed=3)
    known = tuple(float(k) for k in maps._known)  # noqa: SLF001
    with torch.inference_mode():
        torch.testing.assert_close(inverse_norm(maps.levels, known), maps.inverse_norm, atol=0, rtol=2e-6)


def test_a_point_that_is_not_finite_gives_nan() -> None:
    from kornia_selc._maps_kernel import match_maps as loop

    maps0, maps1, points0, _ = _pairs(3, seed=4)
    points0[1] = torch.tensor([float("nan"), 4.0])
    with torch.inference_mode():
        points1, confidence, margin, back = loop(
            maps0.levels, maps0.inverse_norm, maps1.levels, maps1.inverse_norm, points0, MatchConfig()
        )
    assert bool(torch.isnan(points1[1]).all() and torch.isnan(confidence[1]) and torch.isnan(back[1]).all())
    assert bool(torch.isfinite(points1[[0, 2]]).all() and torch.isfinite(margin[[0, 2]]).all())


def test_each_loop_logs_its_first_call(monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    from kornia_selc import _maps_kernel as kernel

    for loop in (kernel._match_loop, kernel._locate_loop, kernel._norm_loop):  # noqa: SLF001
        monkeypatch.setattr(loop, "ready", False)
    maps0, maps1, points0, _ = _pairs(2, seed=5)
    known = tuple(float(k) for k in maps0._known)  # noqa: SLF001
    with caplog.at_level(logging.INFO, logger="kornia_selc.backends"), torch.inference_mode():
        for _ in range(2):
            kernel.match_maps(
                maps0.levels, maps0.inverse_norm, maps1.levels, maps1.inverse_norm, points0, MatchConfig()
            )
            kernel.locate_maps(maps0.sample(points0), maps1.levels, maps1.inverse_norm, MatchConfig())
            kernel.inverse_norm(maps0.levels, known)
    said = [r.getMessage() for r in caplog.records if "'s loop" in r.getMessage()]
    assert len(said) == 3 and all(("compiled" in m or "loaded" in m) for m in said)
    assert {m.split("'s loop")[0] for m in said} == {"the match", "the peak search", "the norm map"}
