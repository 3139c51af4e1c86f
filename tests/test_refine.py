import pytest
import torch

from kornia_selc import (
    DTypeError,
    ShapeError,
    SoftArgmaxRefine,
    ValueRangeError,
    find_peaks,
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


def _soft_argmax_by_loops(sim: torch.Tensor, window: int, temperature: float) -> torch.Tensor:
    """The soft-argmax written cell by cell: the window around the arg-max, inside the map."""
    out = []
    for s in sim:
        h, w = s.shape
        ay, ax = divmod(int(s.flatten().argmax()), w)
        r = window // 2
        cells = [
            (y, x) for y in range(ay - r, ay + r + 1) for x in range(ax - r, ax + r + 1) if 0 <= y < h and 0 <= x < w
        ]
        values = torch.stack([s[y, x] for y, x in cells])
        weights = torch.softmax((values - values.max()) / temperature, dim=0)
        out.append(torch.stack([(weights * torch.tensor([float(x) for _, x in cells])).sum(),
                                (weights * torch.tensor([float(y) for y, _ in cells])).sum()]))  # fmt: skip
    return torch.stack(out)


@pytest.mark.parametrize("window", [3, 5, 7])
def test_soft_argmax_equals_the_cell_by_cell_reference(window: int) -> None:
    torch.manual_seed(window)
    sim = torch.rand(6, 11, 13)
    sim[0, 0, 0] = sim[1, 10, 12] = sim[2, 0, 7] = sim[3, 5, 12] = 2.0  # peaks on the border and in corners
    got = soft_argmax_refine(sim, window, 0.05)
    torch.testing.assert_close(got, _soft_argmax_by_loops(sim, window, 0.05), atol=1e-5, rtol=0)


def _peaks_by_loops(sim: torch.Tensor, radius: int) -> tuple[torch.Tensor, torch.Tensor]:
    peaks, seconds = [], []
    for s in sim:
        w = s.shape[1]
        py, px = divmod(int(s.flatten().argmax()), w)
        rest = [float(s[y, x]) for y in range(s.shape[0]) for x in range(w) if max(abs(y - py), abs(x - px)) > radius]
        peaks.append([px, py])
        seconds.append(max(rest) if rest else float("-inf"))
    return torch.tensor(peaks), torch.tensor(seconds)


@pytest.mark.parametrize("shape,radius", [((9, 7), 0), ((9, 7), 2), ((16, 16), 3), ((3, 3), 2), ((60, 50), 2)])
def test_find_peaks_equals_the_cell_by_cell_reference(shape: tuple, radius: int) -> None:
    torch.manual_seed(radius)
    sim = torch.rand(5, *shape)
    sim[0, 0, 0] = sim[1, -1, -1] = 3.0
    xy, peak, second = find_peaks(sim, radius)
    ref_xy, ref_second = _peaks_by_loops(sim, radius)
    assert torch.equal(xy, ref_xy)
    torch.testing.assert_close(peak, sim.flatten(1).amax(dim=1))
    torch.testing.assert_close(second, ref_second)
