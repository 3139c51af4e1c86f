"""The compiled loops that cut patches in inference (numba: whole-pixel gathers and bilinear sampling) against
their definition in torch (:func:`extract_patches` outside inference mode)."""

from __future__ import annotations

import importlib.util

import pytest
import torch

from kornia_selc import extract_patches
from kornia_selc.pyramid import SearchLevel

pytestmark = pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba is not installed")


def _image(b: int, c: int, h: int, w: int, seed: int = 0) -> torch.Tensor:
    return torch.rand(b, c, h, w, generator=torch.Generator().manual_seed(seed))


def _centres(b: int, n: int, h: int, w: int, reach: float, seed: int = 1) -> torch.Tensor:
    """Centres over the image and up to ``reach`` pixels beyond its edges (patches that cross them)."""
    g = torch.Generator().manual_seed(seed)
    return torch.rand(b, n, 2, generator=g) * torch.tensor([w + 2 * reach, h + 2 * reach]) - reach


@pytest.mark.parametrize("padding_mode", ["border", "zeros"])
@pytest.mark.parametrize("shape", [(1, 1, 144, 176), (2, 3, 50, 70), (1, 1, 20, 20), (1, 2, 1, 9)])
def test_whole_pixel_patches_are_the_same_pixels_in_inference(shape: tuple, padding_mode: str) -> None:
    """At whole-pixel centres the loop reads the very pixels the tensor code indexes, on and beyond the edges
    (edge pixels repeated, or zeros) and for images smaller than a patch."""
    b, c, h, w = shape
    image = _image(*shape)
    centres = _centres(b, 60, h, w, 40.0).round()
    want = extract_patches(image, centres, 32, padding_mode=padding_mode)
    with torch.inference_mode():
        got = extract_patches(image, centres, 32, padding_mode=padding_mode)
    assert got.shape == want.shape == (b, 60, c, 32, 32)
    assert torch.equal(got, want)


@pytest.mark.parametrize("padding_mode", ["border", "zeros"])
@pytest.mark.parametrize("scale", [1.0, 1.5, 2.0, 3.0, 4.0])
def test_bilinear_patches_agree_with_grid_sample_in_inference(scale: float, padding_mode: str) -> None:
    """At sub-pixel centres and on the coarse levels (box-filtered, then sampled ``scale / k`` apart) the loop's
    samples are grid_sample's within 1e-4 (float32's normalised grid loses up to about 6e-5 on a 640 px wide
    image), on and beyond the edges."""
    image = _image(2, 1, 480, 640)
    centres = _centres(2, 40, 480, 640, 60.0)
    want = extract_patches(image, centres, 32, scale=scale, padding_mode=padding_mode)
    with torch.inference_mode():
        got = extract_patches(image, centres, 32, scale=scale, padding_mode=padding_mode)
    assert got.shape == want.shape
    torch.testing.assert_close(got, want, atol=1e-4, rtol=0)
    level = SearchLevel(32, scale, padding_mode=padding_mode)
    few = centres[:, :3]  # a few coarse patches: from their own filtered crops
    want = level.extract(image, few)
    with torch.inference_mode():
        got = level.extract(image, few)
    torch.testing.assert_close(got, want, atol=1e-4, rtol=0)


def test_the_loops_run_in_inference_only_and_not_when_switched_off(monkeypatch: pytest.MonkeyPatch) -> None:
    """The loops cut the patches only in inference mode, for float32 CPU images, and not with
    ``KORNIA_SELC_NUMBA=0``; a non-finite centre is sampled by the tensor code (its NaN rules)."""
    import kornia_selc._patches_kernel as kernel

    calls: list[str] = []
    for name in ("gather_patches", "resample_patches"):
        original = getattr(kernel, name)

        def spy(*args: object, _original: object = original, _name: str = name) -> torch.Tensor:
            calls.append(_name)
            return _original(*args)  # type: ignore[operator]

        monkeypatch.setattr(kernel, name, spy)
    image = _image(1, 1, 64, 64)
    whole, sub = torch.tensor([[[30.0, 30.0]]]), torch.tensor([[[30.5, 30.25]]])
    extract_patches(image, whole, 16)
    with torch.no_grad():
        extract_patches(image, sub, 16)
    assert calls == []
    with torch.inference_mode():
        extract_patches(image, whole, 16)
        extract_patches(image, sub, 16)
        extract_patches(image.double(), sub, 16)
        nan = extract_patches(image, torch.tensor([[[float("nan"), 30.0]]]), 16, padding_mode="zeros")
    assert calls == ["gather_patches", "resample_patches"]
    assert bool(torch.isnan(nan).all())
    monkeypatch.setenv("KORNIA_SELC_NUMBA", "0")
    with torch.inference_mode():
        extract_patches(image, whole, 16)
    assert calls == ["gather_patches", "resample_patches"]
