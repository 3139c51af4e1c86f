import pytest
import torch

from kornia_selc import (
    DTypeError,
    ShapeError,
    SoftArgmaxRefine,
    ValueRangeError,
    quadratic_refine,
    soft_argmax_refine,
)


def _gaussian_peak(h: int, w: int, x0: float, y0: float, sigma: float = 1.2) -> torch.Tensor:
    ys, xs = torch.meshgrid(
        torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing="ij"
    )
    return torch.exp(-((xs - x0) ** 2 + (ys - y0) ** 2) / (2 * sigma**2))


@pytest.mark.parametrize("x0,y0", [(7.0, 9.0), (7.3, 8.6), (10.5, 4.25)])
def test_subpixel_peak_recovered(x0: float, y0: float) -> None:
    # log of a Gaussian is quadratic: with t = 2 sigma^2 / 2 the softmax weights are a Gaussian of std 1
    sim = torch.log(_gaussian_peak(16, 20, x0, y0))[None] * 0.02
    pos = soft_argmax_refine(sim, window=7, temperature=0.02)
    assert isinstance(pos, torch.Tensor)
    torch.testing.assert_close(pos, torch.tensor([[x0, y0]], dtype=torch.float64), atol=0.02, rtol=0)
    torch.testing.assert_close(
        quadratic_refine(sim), torch.tensor([[x0, y0]], dtype=torch.float64), atol=1e-6, rtol=0
    )


def test_low_temperature_is_hard_argmax_and_window_limits() -> None:
    sim = torch.zeros(2, 10, 10)
    sim[0, 3, 4] = 1.0
    sim[1, 9, 0] = 1.0  # corner: the window is cut, no crash
    pos = soft_argmax_refine(sim, window=5, temperature=1e-4)
    torch.testing.assert_close(pos, torch.tensor([[4.0, 3.0], [0.0, 9.0]]))
    # a second, lower peak outside the window does not pull the estimate
    sim[0, 8, 8] = 0.9
    pos = soft_argmax_refine(sim, window=3, temperature=1.0)
    assert abs(float(pos[0, 0]) - 4.0) < 1e-5 and abs(float(pos[0, 1]) - 3.0) < 1e-5


def test_spread_grows_with_temperature() -> None:
    sim = torch.log(_gaussian_peak(15, 15, 7, 7))[None].float() * 0.02
    _, s_low = soft_argmax_refine(sim, temperature=0.005, return_spread=True)  # type: ignore[misc]
    _, s_high = soft_argmax_refine(sim, temperature=0.05, return_spread=True)  # type: ignore[misc]
    assert float(s_low) < float(s_high)


def test_global_window() -> None:
    sim = torch.zeros(1, 5, 5)
    sim[0, 1, 1] = 1.0
    sim[0, 3, 3] = 1.0
    torch.testing.assert_close(
        soft_argmax_refine(sim, window=None, temperature=1e-3), torch.tensor([[2.0, 2.0]])
    )


def test_gradcheck() -> None:
    sim = torch.rand(3, 6, 7, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda s: soft_argmax_refine(s, 3, 0.2), (sim,), fast_mode=True)
    assert torch.autograd.gradcheck(lambda s: soft_argmax_refine(s, 3, 0.2, True)[1], (sim,), fast_mode=True)
    assert torch.autograd.gradcheck(quadratic_refine, (sim,), fast_mode=True)


def test_module_matches_function_and_empty() -> None:
    sim = torch.rand(4, 8, 8)
    torch.testing.assert_close(SoftArgmaxRefine(3, 0.1)(sim), soft_argmax_refine(sim, 3, 0.1))
    assert soft_argmax_refine(torch.zeros(0, 8, 8)).shape == (0, 2)
    assert quadratic_refine(torch.zeros(0, 8, 8)).shape == (0, 2)


def test_bad_inputs() -> None:
    with pytest.raises(ShapeError, match="similarity"):
        soft_argmax_refine(torch.rand(8, 8))
    with pytest.raises(DTypeError, match="similarity"):
        soft_argmax_refine(torch.zeros(1, 8, 8, dtype=torch.long))
    with pytest.raises(ValueRangeError, match="window"):
        soft_argmax_refine(torch.rand(1, 8, 8), window=4)
    with pytest.raises(ValueRangeError, match="temperature"):
        SoftArgmaxRefine(temperature=0.0)
