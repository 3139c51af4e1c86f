import inspect
import math
from typing import Callable

import cv2
import kornia.filters
import numpy as np
import pytest
import skimage.data
import torch
import torch.nn.functional as F
from _handmade import FilterBankDescriptor

from kornia_selc import DeviceError, DTypeError, SELCDescriptor, ShapeError, ValueRangeError, image_to_patch
from kornia_selc.losses import (
    DenseDescriptorLoss,
    HeatmapLoss,
    LocalPeakyLoss,
    MultiConsistencyLoss,
    MultiHeatmapConsistencyLoss,
    ReprojectionLoss,
    SELCLoss,
    SelfSupervisedLoss,
    SingleConsistencyLoss,
    SupervisedLoss,
    dense_descriptor_loss,
    heatmap_loss,
    local_peaky_loss,
    multi_consistency_loss,
    multi_heatmap_consistency_loss,
    reprojection_loss,
    self_supervised_loss,
    single_consistency_loss,
    supervised_loss,
)
from kornia_selc.supervision import bidirectional_lk, detect_fast, make_pair_samples, make_sequence_samples

P = 16
HALF = P // 2


def _field(d: int = 128, size: int = 80, seed: int = 0, smooth: float = 1.0, dtype=torch.float32) -> torch.Tensor:
    """A random descriptor field ``(D,H,W)``, Gaussian-smoothed so similarity maps are smooth bumps."""
    f = torch.randn(1, d, size, size, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)
    if smooth > 0:
        f = kornia.filters.gaussian_blur2d(f, (7, 7), (smooth, smooth))
    return F.normalize(f, dim=1)[0].to(dtype)


def _crop(field: torch.Tensor, centers: torch.Tensor) -> torch.Tensor:
    """Integer crops ``(N,D,P,P)``: patch pixel u reads field pixel ``center + u - P//2``."""
    out = []
    for cx, cy in centers.long().tolist():
        out.append(field[:, cy - HALF : cy - HALF + P, cx - HALF : cx - HALF + P])
    return torch.stack(out)


def _pair(seed: int = 0, smooth: float = 1.0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Dense maps of patch pairs cut from one field at different centres, and the true positions inside."""
    field = _field(seed=seed, smooth=smooth)
    q = torch.tensor([[30.0, 30.0], [40.0, 35.0], [50.0, 45.0], [35.0, 50.0], [45.0, 28.0], [28.0, 42.0]])
    ca = q + torch.tensor([[2.0, -1.0], [-3.0, 2.0], [0.0, 0.0], [1.0, 3.0], [-2.0, -2.0], [3.0, 1.0]])
    cb = q + torch.tensor([[-1.0, 2.0], [2.0, -3.0], [3.0, 1.0], [-2.0, 0.0], [0.0, 2.0], [-3.0, -1.0]])
    return _crop(field, ca), _crop(field, cb), image_to_patch(q, ca, P), image_to_patch(q, cb, P)


SUPERVISED: dict[str, Callable[..., torch.Tensor]] = {
    "reprojection": reprojection_loss,
    "local_peaky": local_peaky_loss,
    "heatmap": heatmap_loss,
    "dense_descriptor": dense_descriptor_loss,
    "supervised": supervised_loss,  # type: ignore[dict-item]
}
MODULES = {
    "reprojection": ReprojectionLoss,
    "local_peaky": LocalPeakyLoss,
    "heatmap": HeatmapLoss,
    "dense_descriptor": DenseDescriptorLoss,
    "supervised": SupervisedLoss,
}


# --------------------------------------------------------------------------------------------- supervised
@pytest.mark.parametrize("name", list(SUPERVISED))
def test_correct_match_beats_wrong_match(name: str) -> None:
    fn = SUPERVISED[name]
    da, db, pa, pb = _pair()
    good = fn(da, db, pa, pb)
    bad = fn(da, db, pa, pb + torch.tensor([3.0, 0.0]))
    margin = {
        "reprojection": 5.0,
        "local_peaky": 0.05,
        "heatmap": 0.01,
        "dense_descriptor": 10.0,
        "supervised": 5.0,
    }
    assert float(good) + margin[name] < float(bad)
    assert float(bad) > 2.0 * float(good)
    if name == "reprojection":  # 3 px off in each direction
        assert float(good) < 0.01 and abs(float(bad) - 6.0) < 0.1


@pytest.mark.parametrize("name", list(SUPERVISED))
def test_minimum_is_at_the_true_position(name: str) -> None:
    fn = SUPERVISED[name]
    da, db, pa, pb = _pair(seed=1)
    shifts = [
        (dx, dy) for dy in (-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0) for dx in (-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0)
    ]
    losses = torch.stack([fn(da, db, pa, pb + torch.tensor(s)) for s in shifts])
    assert shifts[int(losses.argmin())] == (0.0, 0.0)


@pytest.mark.parametrize("name", list(SUPERVISED))
def test_gradient_reaches_the_descriptors(name: str) -> None:
    da, db, pa, pb = _pair()
    da.requires_grad_()
    db.requires_grad_()
    SUPERVISED[name](da, db, pa, pb + torch.tensor([1.5, -1.0])).backward()
    for g in (da.grad, db.grad):
        assert g is not None and bool(torch.isfinite(g).all()) and float(g.abs().sum()) > 0


@pytest.mark.parametrize("name", list(SUPERVISED))
def test_gradcheck_supervised(name: str) -> None:
    g = torch.Generator().manual_seed(0)
    da = F.normalize(torch.randn(2, 4, 7, 7, generator=g, dtype=torch.float64), dim=1).requires_grad_()
    db = F.normalize(torch.randn(2, 4, 7, 7, generator=g, dtype=torch.float64), dim=1).requires_grad_()
    pa = torch.tensor([[2.3, 3.6], [4.2, 2.7]], dtype=torch.float64)
    pb = torch.tensor([[3.4, 2.2], [2.6, 4.1]], dtype=torch.float64)
    fn = SUPERVISED[name]
    assert torch.autograd.gradcheck(lambda a, b: fn(a, b, pa, pb), (da, db), fast_mode=True)


@pytest.mark.parametrize("name", list(SUPERVISED))
def test_function_and_module_agree_and_reductions(name: str) -> None:
    da, db, pa, pb = _pair(seed=2)
    pb = pb + torch.tensor([0.7, -0.4])
    fn, mod = SUPERVISED[name], MODULES[name]
    torch.testing.assert_close(mod()(da, db, pa, pb), fn(da, db, pa, pb))
    per_point = mod(reduction="none")(da, db, pa, pb)
    assert per_point.shape == (6,)
    torch.testing.assert_close(per_point.mean(), fn(da, db, pa, pb))
    torch.testing.assert_close(fn(da, db, pa, pb, reduction="sum"), per_point.sum())


def test_closed_forms_on_a_constant_map() -> None:
    # every descriptor equal: every similarity is 1, so each loss has a known value
    n = 2
    dense = F.normalize(torch.ones(n, 4, P, P, dtype=torch.float64), dim=1)
    pts = torch.tensor([[7.0, 8.0], [5.0, 9.0]], dtype=torch.float64)
    xs = torch.arange(P, dtype=torch.float64)
    for normalized in (False, True):
        for sigma in (1.0, 2.0):
            g = torch.exp(
                -((xs.view(1, 1, P) - pts[:, 0, None, None]) ** 2 + (xs.view(1, P, 1) - pts[:, 1, None, None]) ** 2)
                / (2 * sigma**2)
            )
            if normalized:
                g = g / (2 * math.pi * sigma**2)
            expected = 2 * ((1 - g) ** 2).mean(dim=(1, 2))
            got = heatmap_loss(dense, dense, pts, pts, sigma=sigma, normalized=normalized, reduction="none")
            torch.testing.assert_close(got, expected)
    # uniform probability 1 / P^2 everywhere: -ln p = ln P^2
    torch.testing.assert_close(
        dense_descriptor_loss(dense, dense, pts, pts), torch.tensor(math.log(P * P), dtype=torch.float64)
    )
    # uniform softmax over the 5x5 window: the mean distance of the window cells to its centre / 25
    d = torch.arange(-2.0, 3.0, dtype=torch.float64)
    mean_dist = torch.sqrt(d.view(1, 5) ** 2 + d.view(5, 1) ** 2).mean()
    torch.testing.assert_close(local_peaky_loss(dense, dense, pts, pts), 2 * mean_dist / 25)


def _gaussian_maps(pts: torch.Tensor, sigma: float) -> torch.Tensor:
    """2-D descriptors ``[g, sqrt(1 - g^2)]`` with g a unit-peak Gaussian at ``pts``: their similarity map
    with the descriptor at the point, ``[1, 0]``, is exactly the Gaussian."""
    xs = torch.arange(P, dtype=torch.float64)
    g = torch.exp(
        -((xs.view(1, 1, P) - pts[:, 0, None, None]) ** 2 + (xs.view(1, P, 1) - pts[:, 1, None, None]) ** 2)
        / (2 * sigma**2)
    )
    return torch.stack([g, torch.sqrt((1 - g**2).clamp(min=0))], dim=1)


def test_heatmap_minimum_is_the_gaussian_map() -> None:
    pa = torch.tensor([[7.0, 8.0], [4.0, 10.0]], dtype=torch.float64)
    pb = torch.tensor([[9.0, 6.0], [11.0, 3.0]], dtype=torch.float64)
    da, db = _gaussian_maps(pa, 1.5), _gaussian_maps(pb, 1.5)
    assert float(heatmap_loss(da, db, pa, pb, sigma=1.5)) < 1e-20
    # other sigmas, shifted points and the paper's normalised target all cost more
    assert float(heatmap_loss(da, db, pa, pb, sigma=1.0)) > 1e-4
    assert float(heatmap_loss(da, db, pa, pb + 1.0, sigma=1.5)) > 1e-3
    paper = heatmap_loss(da, db, pa, pb, sigma=1.5, normalized=True, reduction="none")
    k = 1 - 1 / (2 * math.pi * 1.5**2)
    torch.testing.assert_close(paper, ((k * da[:, 0]) ** 2 + (k * db[:, 0]) ** 2).mean(dim=(1, 2)))


def test_supervised_weights_and_terms() -> None:
    da, db, pa, pb = _pair(seed=4)
    pb = pb + torch.tensor([1.0, 0.5])
    total, terms = supervised_loss(da, db, pa, pb, return_terms=True)  # type: ignore[misc]
    expected = terms["rp"] + 0.5 * terms["lpk"] + terms["hm"] + 0.5 * terms["desc"]
    torch.testing.assert_close(total, expected)
    torch.testing.assert_close(terms["rp"], reprojection_loss(da, db, pa, pb))
    torch.testing.assert_close(terms["lpk"], local_peaky_loss(da, db, pa, pb))
    torch.testing.assert_close(terms["hm"], heatmap_loss(da, db, pa, pb))
    torch.testing.assert_close(terms["desc"], dense_descriptor_loss(da, db, pa, pb))
    only_rp = supervised_loss(da, db, pa, pb, beta=0.0, gamma=0.0, delta=0.0)
    torch.testing.assert_close(only_rp, terms["rp"])


def test_supervised_errors() -> None:
    da, db, pa, pb = _pair()
    with pytest.raises(ShapeError):
        reprojection_loss(da[0], db, pa, pb)
    with pytest.raises(ShapeError):
        heatmap_loss(da, db[:3], pa, pb)
    with pytest.raises(ShapeError):
        local_peaky_loss(da, db[:, :5], pa, pb)
    with pytest.raises(ShapeError):
        dense_descriptor_loss(da, db, pa[:3], pb)
    with pytest.raises(ShapeError):
        supervised_loss(da, db, pa, pb[:, :1])
    with pytest.raises(DTypeError):
        reprojection_loss(da.long(), db, pa, pb)
    with pytest.raises(DTypeError):
        reprojection_loss(da, db, pa.long(), pb)
    with pytest.raises(DTypeError):
        heatmap_loss(da.numpy(), db, pa, pb)  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError):
        reprojection_loss(da, db, pa, pb, reduction="avg")
    with pytest.raises(ValueRangeError):
        local_peaky_loss(da, db, pa, pb, window=4)
    with pytest.raises(ValueRangeError):
        dense_descriptor_loss(da, db, pa, pb, temperature=0.0)
    with pytest.raises(ValueRangeError):
        heatmap_loss(da, db, pa, pb, sigma=-1.0)
    with pytest.raises(ValueRangeError):
        supervised_loss(da, db, pa, pb, alpha=-1.0)
    with pytest.raises(ValueRangeError):
        ReprojectionLoss(window=2)
    with pytest.raises(DeviceError):
        reprojection_loss(da.to("meta"), db.to("meta"), pa, pb)


def test_empty_batch_gives_zero_and_backpropagates() -> None:
    dense = torch.zeros(0, 8, P, P, requires_grad=True)
    pts = torch.zeros(0, 2)
    for fn in SUPERVISED.values():
        loss = fn(dense, dense, pts, pts)
        assert loss.shape == () and float(loss.detach()) == 0.0
        loss.backward()
        assert fn(dense, dense, pts, pts, reduction="none").shape == (0,)
    stack = torch.zeros(0, 3, 8, P, P, requires_grad=True)
    p2 = torch.zeros(0, 3, 2)
    single = single_consistency_loss(stack, stack, p2, p2, p2, p2, reduction="none")
    assert isinstance(single, torch.Tensor) and single.shape == (0, 12)
    losses: tuple = (
        single_consistency_loss(stack, stack, p2, p2, p2, p2),
        multi_consistency_loss(stack, pts),
        multi_heatmap_consistency_loss(stack, pts),
        self_supervised_loss(stack, stack, p2, p2, p2, p2, stack, pts),
    )
    for loss in losses:
        assert isinstance(loss, torch.Tensor) and float(loss.detach()) == 0.0
        loss.backward()


# -------------------------------------------------------------------------------------------- consistency
def _shifted_copies(corrupt: bool = False):
    """Two shifted patches per point in A and B, all cut from one field (identity motion)."""
    field = _field(seed=5)
    q = torch.tensor([[30.0, 30.0], [40.0, 36.0], [48.0, 44.0], [36.0, 48.0]])
    off_a = torch.tensor(
        [
            [[2.0, -1.0], [-3.0, 2.0]],
            [[0.0, 0.0], [1.0, 3.0]],
            [[-2.0, -2.0], [3.0, 1.0]],
            [[1.0, -3.0], [-1.0, 2.0]],
        ]
    )
    off_b = torch.tensor(
        [
            [[-1.0, 2.0], [2.0, -3.0]],
            [[3.0, 1.0], [-2.0, 0.0]],
            [[0.0, 2.0], [-3.0, -1.0]],
            [[2.0, 2.0], [-2.0, -1.0]],
        ]
    )
    ca, cb = q[:, None] + off_a, q[:, None] + off_b
    crops_a = ca.clone()
    if corrupt:  # point 0, copy 1 of A is cut 6 px to the right of where its centre says
        crops_a[0, 1] += torch.tensor([6.0, 0.0])
    da = torch.stack([_crop(field, crops_a[:, i]) for i in range(2)], dim=1)
    db = torch.stack([_crop(field, cb[:, i]) for i in range(2)], dim=1)
    pa = image_to_patch(q[:, None], ca, P)
    pb = image_to_patch(q[:, None], cb, P)
    return da, db, pa, pb, ca, cb


def test_single_consistency_zero_when_consistent_and_drops_mis_tracks() -> None:
    da, db, pa, pb, ca, cb = _shifted_copies()
    loss, mask = single_consistency_loss(da, db, pa, pb, ca, cb, return_mask=True)  # type: ignore[misc]
    assert float(loss) < 1e-3 and bool(mask.all()) and mask.shape == (4, 4)
    da, db, pa, pb, ca, cb = _shifted_copies(corrupt=True)
    loss, mask = single_consistency_loss(da, db, pa, pb, ca, cb, dist_th=4.0, return_mask=True)  # type: ignore[misc]
    # point 0: the two A copies disagree by 6 px in both B copies (dropped); the B copies found in the
    # mis-cut A copy agree with each other (kept)
    assert mask[0].tolist() == [False, False, True, True] and bool(mask[1:].all())
    assert float(loss) < 1e-3
    per_pair = single_consistency_loss(da, db, pa, pb, ca, cb, dist_th=None, reduction="none")
    assert isinstance(per_pair, torch.Tensor)
    torch.testing.assert_close(per_pair[0, :2], torch.tensor([6.0, 6.0]), atol=0.02, rtol=0)
    kept_none = single_consistency_loss(da, db, pa, pb, ca, cb, dist_th=None)
    torch.testing.assert_close(kept_none, per_pair.sum() / 16)
    zeros = single_consistency_loss(da, db, pa, pb, ca, cb, reduction="none")
    assert isinstance(zeros, torch.Tensor) and float(zeros[0, :2].abs().max()) == 0.0


def test_single_consistency_gradient_and_module() -> None:
    da, db, pa, pb, ca, cb = _shifted_copies()
    db = db.clone()
    db[:, 1] = torch.roll(db[:, 1], 1, dims=-1)  # the second B copy now disagrees by 1 px
    da.requires_grad_()
    db.requires_grad_()
    loss = single_consistency_loss(da, db, pa, pb, ca, cb)
    assert 0.3 < float(loss.detach()) < 1.0
    loss.backward()
    for g in (da.grad, db.grad):
        assert g is not None and bool(torch.isfinite(g).all()) and float(g.abs().sum()) > 0
    torch.testing.assert_close(SingleConsistencyLoss()(da, db, pa, pb, ca, cb), loss)
    # the scale maps patch pixels to image pixels
    torch.testing.assert_close(
        single_consistency_loss(da, db, pa, pb, ca, cb, dist_th=None, scale=2.0),
        2 * single_consistency_loss(da, db, pa, pb, ca, cb, dist_th=None),
    )


def _chain_maps(drift: bool, n: int = 3, d: int = 64):
    """Frames 1..3 with an anchor descriptor planted at known places on a random background."""
    g = torch.Generator().manual_seed(7)
    dense = F.normalize(torch.randn(n, 3, d, P, P, generator=g), dim=2)
    anchor = F.normalize(torch.randn(n, d, generator=g), dim=1)
    other = torch.randn(n, d, generator=g)
    other = F.normalize(other - (other * anchor).sum(1, keepdim=True) * anchor, dim=1)
    near = 0.9 * anchor + math.sqrt(1 - 0.81) * other  # cos(near, anchor) = 0.9
    spots = [(5, 6), (7, 6), (8, 8)]  # (x, y) of the point in frames 1, 2, 3
    for k, (x, y) in enumerate(spots):
        dense[:, k, :, y, x] = anchor
    if drift:  # point 0: frame 2 shows `near` instead of the anchor, and frame 3 shows `near` 3 px right
        x, y = spots[1]
        dense[0, 1, :, y, x] = near[0]
        x, y = spots[2]
        dense[0, 2, :, y, x + 3] = near[0]
    return dense, torch.tensor([spots[0]], dtype=torch.float32).expand(n, 2)


def test_multi_consistency_known_drift_and_threshold() -> None:
    dense, pts = _chain_maps(drift=False)
    assert float(multi_consistency_loss(dense, pts)) < 1e-4
    assert float(multi_heatmap_consistency_loss(dense, pts)) < 1e-10
    dense, pts = _chain_maps(drift=True)
    per = multi_consistency_loss(dense, pts, reduction="none", dist_th=None)
    assert isinstance(per, torch.Tensor) and per.shape == (3, 1)
    torch.testing.assert_close(per[:, 0], torch.tensor([3.0, 0.0, 0.0]), atol=1e-3, rtol=0)
    loss, mask = multi_consistency_loss(dense, pts, dist_th=4.0, return_mask=True)  # type: ignore[misc]
    assert bool(mask.all()) and abs(float(loss) - 1.0) < 1e-3  # mean of 3, 0, 0
    loss, mask = multi_consistency_loss(dense, pts, dist_th=2.0, return_mask=True)  # type: ignore[misc]
    assert mask[:, 0].tolist() == [False, True, True] and float(loss) < 1e-4
    # Eq. 17: the drifted point's maps differ; dropped when its peaks are 3 px apart and dist_th=2
    mhm = multi_heatmap_consistency_loss(dense, pts, reduction="none")
    assert isinstance(mhm, torch.Tensor) and float(mhm[0, 0]) > 0.001 and float(mhm[1:].abs().max()) < 1e-10
    loss, mask = multi_heatmap_consistency_loss(dense, pts, dist_th=2.0, return_mask=True)  # type: ignore[misc]
    assert mask[:, 0].tolist() == [False, True, True] and float(loss) < 1e-10
    _, mask = multi_heatmap_consistency_loss(dense, pts, dist_th=None, mse_th=1e-6, return_mask=True)  # type: ignore[misc]
    assert mask[:, 0].tolist() == [False, True, True]


def test_multi_consistency_gradient_modules_and_errors() -> None:
    dense, pts = _chain_maps(drift=True)
    dense.requires_grad_()
    multi_consistency_loss(dense, pts).backward()
    assert dense.grad is not None and float(dense.grad[0].abs().sum()) > 0 and bool(torch.isfinite(dense.grad).all())
    dense.grad = None
    multi_heatmap_consistency_loss(dense, pts).backward()
    assert dense.grad is not None and float(dense.grad[0].abs().sum()) > 0
    torch.testing.assert_close(MultiConsistencyLoss(dist_th=2.0)(dense, pts), multi_consistency_loss(dense, pts, 2.0))
    torch.testing.assert_close(MultiHeatmapConsistencyLoss()(dense, pts), multi_heatmap_consistency_loss(dense, pts))
    with pytest.raises(ShapeError):
        multi_consistency_loss(dense[:, :2], pts)  # two frames: nothing to compare
    with pytest.raises(ShapeError):
        multi_consistency_loss(dense[0], pts)
    with pytest.raises(ShapeError):
        multi_heatmap_consistency_loss(dense, pts[:2])
    with pytest.raises(ShapeError):
        multi_consistency_loss(dense[..., :5], pts)  # not square
    with pytest.raises(ValueRangeError):
        multi_consistency_loss(dense, pts, dist_th=0.0)
    with pytest.raises(ValueRangeError):
        multi_heatmap_consistency_loss(dense, pts, mse_th=-1.0)
    with pytest.raises(ShapeError):
        single_consistency_loss(dense[:, :1], dense[:, :1], pts[:, None], pts[:, None], pts[:, None], pts[:, None])
    with pytest.raises(ShapeError):
        single_consistency_loss(dense, dense, pts, pts, pts, pts)


@pytest.mark.parametrize("which", ["single", "multi", "multi_heatmap"])
def test_gradcheck_consistency(which: str) -> None:
    g = torch.Generator().manual_seed(1)
    if which == "single":
        da = F.normalize(torch.randn(1, 2, 4, 7, 7, generator=g, dtype=torch.float64), dim=2).requires_grad_()
        db = F.normalize(torch.randn(1, 2, 4, 7, 7, generator=g, dtype=torch.float64), dim=2).requires_grad_()
        pa = torch.tensor([[[2.3, 3.6], [4.2, 2.7]]], dtype=torch.float64)
        pb = torch.tensor([[[3.4, 2.2], [2.6, 4.1]]], dtype=torch.float64)
        ca = torch.tensor([[[20.0, 21.0], [22.0, 19.0]]], dtype=torch.float64)
        assert torch.autograd.gradcheck(
            lambda a, b: single_consistency_loss(a, b, pa, pb, ca, ca + 1, dist_th=None),
            (da, db),
            fast_mode=True,
        )
        return
    dense = F.normalize(torch.randn(2, 3, 4, 7, 7, generator=g, dtype=torch.float64), dim=2).requires_grad_()
    pts = torch.tensor([[2.4, 3.3], [4.1, 2.8]], dtype=torch.float64)
    fn = multi_consistency_loss if which == "multi" else multi_heatmap_consistency_loss
    assert torch.autograd.gradcheck(lambda x: fn(x, pts, dist_th=None), (dense,), fast_mode=True)


def test_self_supervised_combines_the_terms() -> None:
    da, db, pa, pb, ca, cb = _shifted_copies(corrupt=True)
    dense, pts = _chain_maps(drift=True)
    total, terms = self_supervised_loss(da, db, pa, pb, ca, cb, dense, pts, return_terms=True)  # type: ignore[misc]
    torch.testing.assert_close(terms["srp"], single_consistency_loss(da, db, pa, pb, ca, cb))
    torch.testing.assert_close(terms["mrp"], multi_consistency_loss(dense, pts))
    torch.testing.assert_close(terms["mhm"], multi_heatmap_consistency_loss(dense, pts))
    torch.testing.assert_close(total, terms["srp"] + 5 * terms["mrp"] + 5 * terms["mhm"])
    assert abs(float(terms["srp_kept"]) - 14 / 16) < 1e-6 and float(terms["mrp_kept"]) == 1.0
    module = SelfSupervisedLoss(epsilon=2.0, zeta=0.0, eta=1.0)
    torch.testing.assert_close(module(da, db, pa, pb, ca, cb, dense, pts), 2 * terms["srp"] + terms["mhm"])
    with pytest.raises(ValueRangeError):
        self_supervised_loss(da, db, pa, pb, ca, cb, dense, pts, reduction="none")
    with pytest.raises(ValueRangeError):
        SelfSupervisedLoss(zeta=-1.0)


# ------------------------------------------------------------------------------------------------ SELCLoss
@pytest.fixture(scope="module")
def samples() -> tuple[dict, dict]:
    img = skimage.data.camera().astype(np.float32) / 255.0
    frames = [cv2.warpAffine(img, np.float32([[1, 0, 1.5 * t], [0, 1, -t]]), img.shape[::-1]) for t in range(3)]
    kps, _ = detect_fast(img, 24, 20.0)
    p1, valid, _ = bidirectional_lk(frames[0], frames[1], kps)
    t = [torch.from_numpy(f)[None] for f in frames]
    gen = torch.Generator().manual_seed(0)
    pairs = make_pair_samples(
        t[0], t[1], kps[valid], p1[valid], patch_size=P, max_offset=3.0, margin=4.0, generator=gen
    )
    positions = kps[valid][None] + torch.tensor([[0.0, 0.0], [1.5, -1.0], [3.0, -2.0]])[:, None]
    clips = make_sequence_samples(
        torch.stack(t),
        positions,
        torch.ones(positions.shape[:2], dtype=torch.bool),
        num_frames=3,
        patch_size=P,
        max_offset=3.0,
        margin=4.0,
        generator=gen,
    )
    return pairs, clips


def test_selc_loss_matches_the_functions(samples: tuple[dict, dict]) -> None:
    pairs, clips = samples
    net = FilterBankDescriptor()
    out1 = SELCLoss(stage=1)(net, pairs)
    da, db = net(pairs["patches_a"].flatten(0, 1)), net(pairs["patches_b"].flatten(0, 1))
    pa = image_to_patch(pairs["points_a"][:, None], pairs["centers_a"], P)
    pb = image_to_patch(pairs["points_b"][:, None], pairs["centers_b"], P)
    sup = supervised_loss(da, db, pa.flatten(0, 1), pb.flatten(0, 1))
    torch.testing.assert_close(out1["loss"], sup)
    assert set(out1) == {"loss", "sup", "rp", "lpk", "hm", "desc"}
    out2 = SELCLoss(stage=2, dist_th=3.0)(net, pairs, clips)
    n, m = pairs["patches_a"].shape[:2]
    dense_seq = net(clips["patches"].flatten(0, 1)).reshape(*clips["patches"].shape[:2], -1, P, P)
    first = image_to_patch(clips["points"][:, 0], clips["centers"][:, 0], P)
    self_loss = self_supervised_loss(
        da.reshape(n, m, -1, P, P),
        db.reshape(n, m, -1, P, P),
        pa,
        pb,
        pairs["centers_a"],
        pairs["centers_b"],
        dense_seq,
        first,
        dist_th=3.0,
    )
    torch.testing.assert_close(out2["loss"], sup + self_loss)
    assert {"self", "srp", "mrp", "mhm", "srp_kept", "mrp_kept", "mhm_kept"} <= set(out2)
    assert 0.0 <= float(out2["srp_kept"]) <= 1.0
    # an RGB batch reaches a one-channel descriptor as gray
    rgb = {
        **pairs,
        "patches_a": pairs["patches_a"].expand(-1, -1, 3, -1, -1),
        "patches_b": pairs["patches_b"].expand(-1, -1, 3, -1, -1),
    }
    torch.testing.assert_close(SELCLoss()(net, rgb)["loss"], out1["loss"], atol=1e-4, rtol=1e-4)


def test_selc_loss_trains_a_descriptor(samples: tuple[dict, dict]) -> None:
    pairs, clips = samples
    torch.manual_seed(0)
    net = SELCDescriptor()
    criterion = SELCLoss(stage=2)
    out = criterion(net, pairs, clips)
    out["loss"].backward()
    grads = [p.grad for p in net.parameters() if p.requires_grad]
    assert all(g is not None and bool(torch.isfinite(g).all()) for g in grads)
    assert sum(float(g.abs().sum()) > 0 for g in grads if g is not None) >= len(grads) - 1
    opt = torch.optim.Adam(net.parameters(), lr=5e-3)
    stage1 = SELCLoss(stage=1)
    first = stage1(net, pairs)["sup"]
    for _ in range(12):
        opt.zero_grad()
        stage1(net, pairs)["loss"].backward()
        opt.step()
    last = stage1(net, pairs)["sup"]
    assert float(last) < 0.5 * float(first)  # about 4.3 -> 1.1 on this batch


def test_selc_loss_errors(samples: tuple[dict, dict]) -> None:
    pairs, clips = samples
    net = FilterBankDescriptor()
    with pytest.raises(ValueRangeError):
        SELCLoss(stage=3)
    with pytest.raises(ValueRangeError):
        SELCLoss(stage=2)(net, pairs)
    with pytest.raises(ShapeError):
        SELCLoss()(net, {k: v for k, v in pairs.items() if k != "centers_b"})
    with pytest.raises(ShapeError):
        SELCLoss(stage=2)(net, pairs, {"patches": clips["patches"]})
    with pytest.raises(ShapeError):
        SELCLoss()(net, {**pairs, "patches_a": pairs["patches_a"][:, 0]})
    with pytest.raises(ShapeError):
        SELCLoss()(net, [pairs])  # type: ignore[arg-type]
    with pytest.raises(ValueRangeError):
        SELCLoss(peaky_window=4)
    with pytest.raises(TypeError, match="peaky_widow"):
        SELCLoss(peaky_widow=5)  # a misspelt setting is not silently ignored


def test_non_finite_points_are_refused_by_name(samples: tuple[dict, dict]) -> None:
    # was "index -9223372036854775760 is out of bounds" from the integer pixel of a NaN position
    da, db, pa, pb = _pair()
    nan_a = pa.clone()
    nan_a[1, 0] = float("nan")
    for fn in (dense_descriptor_loss, supervised_loss, reprojection_loss, local_peaky_loss, heatmap_loss):
        with pytest.raises(ValueRangeError, match="points_a must be finite"):
            fn(da, db, nan_a, pb)
    with pytest.raises(ValueRangeError, match="points_b must be finite"):
        SupervisedLoss()(da, db, pa, torch.full_like(pb, float("inf")))
    pairs, clips = samples
    net = FilterBankDescriptor()
    for key in ("points_a", "centers_b"):
        broken = {**pairs, key: pairs[key].clone()}
        broken[key][0, 0] = float("nan")
        with pytest.raises(ValueRangeError, match=rf"pairs\['{key}'\] must be finite"):
            SELCLoss()(net, broken)
    bad_clips = {**clips, "points": clips["points"].clone()}
    bad_clips["points"][0, 0, 1] = float("nan")
    with pytest.raises(ValueRangeError, match=r"sequences\['points'\] must be finite"):
        SELCLoss(stage=2)(net, pairs, bad_clips)
    stack = F.normalize(torch.randn(2, 3, 4, P, P), dim=2)
    with pytest.raises(ValueRangeError, match="points must be finite"):
        multi_consistency_loss(stack, torch.tensor([[4.0, 4.0], [float("nan"), 2.0]]))
    p2 = torch.full((2, 3, 2), 4.0)
    with pytest.raises(ValueRangeError, match="centers_b must be finite"):
        single_consistency_loss(stack, stack, p2, p2, p2, torch.full_like(p2, float("nan")))


def test_modules_keep_their_settings() -> None:
    module = SupervisedLoss(gamma=2.0, reduction="sum")
    assert module.settings["gamma"] == 2.0 and module.settings["alpha"] == 1.0
    assert "gamma=2.0" in repr(module) and "reduction='sum'" in repr(module)
    assert SELCLoss(stage=2, zeta=1.0).self_supervised["zeta"] == 1.0
    assert "zeta=1.0" in repr(SELCLoss(stage=2, zeta=1.0))
    with pytest.raises(TypeError, match="no setting"):
        ReprojectionLoss(windw=3)
    with pytest.raises(ValueRangeError):
        MultiHeatmapConsistencyLoss(mse_th=-1.0)
    with pytest.raises(ValueRangeError):
        SelfSupervisedLoss(reduction="none")


def test_every_supervised_loss_refuses_meta_tensors() -> None:
    dense = torch.zeros(2, 8, P, P, device="meta")
    pts = torch.zeros(2, 2, device="meta")
    for fn in SUPERVISED.values():
        with pytest.raises(DeviceError, match="meta"):
            fn(dense, dense, pts, pts)


def test_each_loss_module_names_its_function_and_settings_check_once() -> None:
    from kornia_selc.losses import matchers
    from kornia_selc.losses._common import LossModule

    pairs = {
        ReprojectionLoss: reprojection_loss,
        LocalPeakyLoss: local_peaky_loss,
        HeatmapLoss: heatmap_loss,
        DenseDescriptorLoss: dense_descriptor_loss,
        SupervisedLoss: supervised_loss,
        SingleConsistencyLoss: single_consistency_loss,
        MultiConsistencyLoss: multi_consistency_loss,
        MultiHeatmapConsistencyLoss: multi_heatmap_consistency_loss,
        SelfSupervisedLoss: self_supervised_loss,
        matchers.MatchReprojectionLoss: matchers.match_reprojection_loss,
        matchers.AssignmentNLLLoss: matchers.assignment_nll_loss,
        matchers.TrackConsistencyLoss: matchers.track_consistency_loss,
        matchers.ChainConsistencyLoss: matchers.chain_consistency_loss,
    }
    for module, function in pairs.items():
        assert module.function is function and callable(module.check)
        assert module().settings["reduction"] == inspect.signature(function).parameters["reduction"].default
    with pytest.raises(ValueRangeError, match="window"):
        LocalPeakyLoss(window=4)  # the check named by the class keyword runs at construction
    with pytest.raises(ValueRangeError, match="mse_th"):
        MultiHeatmapConsistencyLoss(mse_th=-1.0)

    class Doubled(LossModule, function=lambda x, scale=2.0: scale * x, check=lambda scale: None):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return type(self).function(x, **self.settings)

    class Tripled(Doubled):  # inherits both
        pass

    assert float(Doubled()(torch.tensor(1.5))) == 3.0 and float(Tripled(scale=3.0)(torch.tensor(1.5))) == 4.5
