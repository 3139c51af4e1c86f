"""The per-scale maps of SELCDescriptor give the values of the dense map they stand for."""

import contextlib

import pytest
import torch
import torch.nn.functional as F

from kornia_selc import DenseMaps, MultiScaleMaps, SELCDescriptor, ShapeError, sample_descriptors, similarity_map


@pytest.fixture(scope="module")
def maps() -> MultiScaleMaps:
    torch.manual_seed(0)
    net = SELCDescriptor().eval()
    with torch.no_grad():
        net.scale_logits.copy_(torch.tensor([0.3, -0.2, 0.1, 0.5]))
        return net.describe(torch.rand(6, 1, 16, 16))


def test_similarity_equals_the_dense_map(maps: MultiScaleMaps) -> None:
    dense = maps.dense()
    q = torch.nn.functional.normalize(torch.randn(6, 32), dim=1)
    torch.testing.assert_close(maps.similarity(q), similarity_map(dense, q), atol=1e-5, rtol=0)


@pytest.mark.parametrize("xy", [(7.3, 8.9), (0.0, 0.0), (15.0, 15.0), (-2.0, 3.4), (15.7, 0.2), (3.5, 12.25)])
def test_sample_equals_bilinear_sampling_of_the_dense_map(maps: MultiScaleMaps, xy: tuple) -> None:
    points = torch.tensor([xy] * 6)
    torch.testing.assert_close(maps.sample(points), sample_descriptors(maps.dense(), points), atol=1e-5, rtol=0)


def test_self_similarity_peaks_at_the_point(maps: MultiScaleMaps) -> None:
    sim = maps.similarity(maps.sample(torch.full((6, 2), 8.0)))
    peak = sim.flatten(1).argmax(dim=1)
    assert bool(((peak // 16 - 8).abs() <= 1).all() and ((peak % 16 - 8).abs() <= 1).all())
    assert float(sim.amax()) <= 1.0 + 1e-5


def test_rows_select_assign_and_cat(maps: MultiScaleMaps) -> None:
    a, b = maps.select(slice(0, 2)), maps.select(torch.tensor([4, 5]))
    both = MultiScaleMaps.cat([a, b])
    torch.testing.assert_close(both.dense(), maps.dense()[[0, 1, 4, 5]])
    target = maps.empty_like(4)
    target.assign(torch.tensor([3, 0]), a)
    torch.testing.assert_close(target.dense()[3], maps.dense()[0])
    torch.testing.assert_close(target.dense()[1], torch.zeros_like(target.dense()[1]))
    with pytest.raises(ShapeError, match="combine"):
        target.assign(torch.tensor([0]), DenseMaps(maps.dense()[:1]))


@pytest.mark.parametrize(
    "rows",
    [
        torch.tensor([4, 1, 1]),
        torch.tensor([-1, 0], dtype=torch.int32),
        torch.tensor([True, False, True, False, False, True]),
        slice(1, 4),
        torch.tensor([], dtype=torch.long),
    ],
    ids=["indices", "negative", "mask", "slice", "none"],
)
def test_select_reads_the_rows_indexing_reads(maps: MultiScaleMaps, rows: object) -> None:
    """``select`` copies index rows by ``index_select``: the rows of indexing, repeats, negative indices, masks
    and slices included; an index out of range still raises."""
    got = maps.select(rows)  # type: ignore[arg-type]
    for level, ref in zip(got.levels, maps.levels):
        assert torch.equal(level, ref[rows])  # type: ignore[index]
    assert torch.equal(got.inverse_norm, maps.inverse_norm[rows])  # type: ignore[index]
    dense = DenseMaps(maps.dense())
    assert torch.equal(dense.select(rows).tensor, maps.dense()[rows])  # type: ignore[arg-type, index]
    with pytest.raises(IndexError):
        maps.select(torch.tensor([6]))
    with pytest.raises(IndexError):  # a mask of another length
        maps.select(torch.tensor([True, False, True]))


def test_maps_follow_the_device_and_dtype(device: torch.device) -> None:
    net = SELCDescriptor().double().to(device)
    maps = net.describe(torch.rand(3, 1, 16, 16, dtype=torch.float64, device=device))
    q = maps.sample(torch.full((3, 2), 7.5, dtype=torch.float64, device=device))
    sim = maps.similarity(q)
    assert q.device == sim.device == maps.dense().device and sim.dtype == torch.float64


def test_dense_maps_and_checks() -> None:
    dense = torch.nn.functional.normalize(torch.randn(3, 8, 9, 9), dim=1)
    maps = DenseMaps(dense)
    torch.testing.assert_close(maps.sample(torch.tensor([[4.0, 4.0]] * 3)), dense[:, :, 4, 4])
    with pytest.raises(ShapeError, match="descriptors"):
        maps.similarity(torch.rand(3, 7))
    with pytest.raises(ShapeError, match="points"):
        maps.sample(torch.rand(2, 2))
    with pytest.raises(ShapeError, match="levels"):
        MultiScaleMaps([torch.rand(2, 4, 8, 8), torch.rand(3, 4, 4, 4)])
    empty = maps.empty_like(0)
    assert empty.sample(torch.zeros(0, 2)).shape == (0, 8)


def test_gradients_flow_through_the_per_scale_maps() -> None:
    levels = [
        torch.randn(2, 4, 8, 8, dtype=torch.float64, requires_grad=True),
        torch.randn(2, 4, 4, 4, dtype=torch.float64, requires_grad=True),
    ]
    points = torch.tensor([[3.3, 4.6], [1.2, 6.9]], dtype=torch.float64)

    def f(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        m = MultiScaleMaps([a, b])
        return m.similarity(m.sample(points))

    assert torch.autograd.gradcheck(f, tuple(levels), fast_mode=True)


@pytest.mark.parametrize("size", [16, 32])
def test_known_level_norms_give_the_computed_norm_map(size: int) -> None:
    torch.manual_seed(1)
    net = SELCDescriptor().eval()
    with torch.no_grad():
        net.scale_logits.copy_(torch.tensor([0.3, -0.2, 0.1, 0.5]))
        levels = net.scale_maps(torch.rand(5, 1, size, size))
        known = MultiScaleMaps(levels, squared_norms=[float(w) for w in net.scale_weights])
        computed = MultiScaleMaps(levels)
        torch.testing.assert_close(known.inverse_norm, computed.inverse_norm, atol=1e-5, rtol=1e-5)
        # the backends pass the shipped descriptor's norms on
        from kornia_selc.backends import make_backend

        fast = make_backend(net, "eager").describe(torch.rand(3, 1, size, size))
        assert isinstance(fast, MultiScaleMaps) and fast._known[0] is not None
    with pytest.raises(ShapeError, match="squared_norms"):
        MultiScaleMaps(levels, squared_norms=[1.0])


def test_known_level_norms_keep_the_scale_weights_gradient() -> None:
    torch.manual_seed(2)
    net = SELCDescriptor().train()
    patches = torch.rand(4, 1, 16, 16)
    maps = net.describe(patches)
    q = torch.nn.functional.normalize(torch.randn(4, 32), dim=1)
    maps.similarity(q).square().sum().backward()
    via_known = net.scale_logits.grad.clone()
    net.zero_grad()
    MultiScaleMaps(net.scale_maps(patches)).similarity(q).square().sum().backward()
    torch.testing.assert_close(via_known, net.scale_logits.grad, atol=1e-5, rtol=1e-4)
    assert float(via_known.abs().sum()) > 0


def _interpolated_dense(levels: tuple) -> torch.Tensor:
    """The dense map the levels stand for, made the plain way: torch's bilinear upsampling, concatenation,
    per-pixel normalisation."""
    size = levels[0].shape[-2:]
    up = [torch.nn.functional.interpolate(t, size=size, mode="bilinear", align_corners=False) for t in levels]
    return torch.nn.functional.normalize(torch.cat(up, dim=1), dim=1, eps=1e-8)


@pytest.mark.parametrize("size", [16, 24, 32])
def test_sample_and_similarity_equal_the_interpolated_dense_map(size: int) -> None:
    torch.manual_seed(size)
    net = SELCDescriptor().eval()
    with torch.no_grad():
        net.scale_logits.copy_(torch.tensor([0.3, -0.2, 0.1, 0.5]))
        levels = net.scale_maps(torch.rand(9, 1, size, size))
    maps = MultiScaleMaps(levels, squared_norms=net.level_squared_norms)
    reference = _interpolated_dense(levels)
    corners = [[0.0, 0.0], [size - 1.0, size - 1.0], [-3.0, 2.5], [size + 2.0, 0.4], [size - 1.3, 0.7]]
    points = torch.cat([torch.tensor(corners), torch.rand(4, 2) * (size - 1)])
    torch.testing.assert_close(maps.sample(points), sample_descriptors(reference, points), atol=1e-5, rtol=0)
    q = torch.nn.functional.normalize(torch.randn(9, 32), dim=1)
    expected = torch.einsum("mdhw,md->mhw", reference, q)
    torch.testing.assert_close(maps.similarity(q), expected, atol=1e-5, rtol=0)
    rows = maps.select(torch.tensor([8, 2]))  # rows of checked maps: the same values
    torch.testing.assert_close(rows.similarity(q[[8, 2]]), expected[[8, 2]], atol=1e-5, rtol=0)


def test_a_nan_point_samples_a_nan_descriptor() -> None:
    generator = torch.Generator().manual_seed(9)
    levels = [F.normalize(torch.randn(5, 8, s, s, generator=generator), dim=1) * 0.5 for s in (32, 16, 8, 4)]
    maps = MultiScaleMaps(levels, squared_norms=(0.25,) * 4)
    points = torch.tensor([[3.5, 4.0], [10.25, 20.0], [float("nan"), 3.0], [float("nan")] * 2, [4.0, 31.0]])
    reference = maps.sample(points.nan_to_num(0.0))
    points[4, 1] = float("inf")  # clamped to the last row, as any point outside
    for mode in (torch.inference_mode(), torch.no_grad(), contextlib.nullcontext()):
        with mode:
            out = maps.sample(points)
        assert bool(torch.isnan(out[2:4]).all())
        torch.testing.assert_close(out[[0, 1, 4]], reference[[0, 1, 4]], atol=0, rtol=0)
