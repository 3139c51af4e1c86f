import kornia.feature as KF
import pytest
import skimage.data
import torch

from kornia_selc import DeviceError, DTypeError, ShapeError, ValueRangeError
from kornia_selc.detection import detect_fast
from kornia_selc.losses import (
    AssignmentNLLLoss,
    ChainConsistencyLoss,
    MatchReprojectionLoss,
    TrackConsistencyLoss,
    assignment_nll_loss,
    chain_consistency_loss,
    match_reprojection_loss,
    track_consistency_loss,
)
from kornia_selc.supervision import chain_matches, lk_match_targets


# ----------------------------------------------------------------------------------- match reprojection
def _match_dict(m: int = 5, seed: int = 0, dtype: torch.dtype = torch.float32) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        "keypoints0": torch.rand(m, 2, generator=g, dtype=dtype) * 100,
        "keypoints1": (torch.rand(m, 2, generator=g, dtype=dtype) * 100).requires_grad_(),
        "confidence": torch.rand(m, generator=g, dtype=dtype),
        "batch_indexes": torch.zeros(m, dtype=torch.long),
    }


def test_match_reprojection_values_masks_and_gradient() -> None:
    matches = _match_dict()
    kps1 = matches["keypoints1"]
    offsets = torch.tensor([[1.0, 0.0], [0.0, -2.0], [3.0, 4.0], [0.5, 0.0], [30.0, 0.0]])
    target = kps1.detach() - offsets
    valid = torch.tensor([True, True, True, False, True])
    per = match_reprojection_loss(matches, target, valid, reduction="none")
    torch.testing.assert_close(per, torch.tensor([1.0, 2.0, 5.0, 0.0, 30.0]))
    loss, kept = match_reprojection_loss(matches, target, valid, dist_th=6.0, return_mask=True)
    assert kept.tolist() == [True, True, True, False, False]
    torch.testing.assert_close(loss, torch.tensor(8.0 / 3))  # mean over the kept matches
    loss.backward()
    # d|p - t| / dp is the unit vector of the error, divided by the number of kept matches
    unit = offsets / offsets.norm(dim=1, keepdim=True)
    torch.testing.assert_close(kps1.grad[:3], unit[:3] / 3)
    assert float(kps1.grad[3:].abs().sum()) == 0.0
    total = match_reprojection_loss(matches, target, reduction="sum", confidence_weighted=True)
    torch.testing.assert_close(total, (offsets.norm(dim=1) * matches["confidence"]).sum())
    module = MatchReprojectionLoss(dist_th=6.0)
    torch.testing.assert_close(module(matches, target, valid), loss)
    assert "dist_th=6.0" in repr(module)
    # an unknown target may be NaN where it is not valid
    target_nan = target.clone()
    target_nan[3] = float("nan")
    torch.testing.assert_close(match_reprojection_loss(matches, target_nan, valid, dist_th=6.0), loss)
    # no matches at all: 0, and backward still works
    empty = {"keypoints1": torch.zeros(0, 2, requires_grad=True)}
    zero = match_reprojection_loss(empty, torch.zeros(0, 2))
    zero.backward()
    assert float(zero.detach()) == 0.0


def test_match_reprojection_gradcheck() -> None:
    matches = _match_dict(4, seed=1, dtype=torch.float64)
    target = matches["keypoints1"].detach() + torch.tensor([[1.0, 2.0], [-3.0, 0.5], [2.0, 2.0], [0.0, -1.0]]).double()

    def fn(kps1: torch.Tensor) -> torch.Tensor:
        return match_reprojection_loss({**matches, "keypoints1": kps1}, target, confidence_weighted=True)

    assert torch.autograd.gradcheck(fn, (matches["keypoints1"].detach().clone().requires_grad_(),), fast_mode=True)


def test_match_reprojection_errors() -> None:
    matches = _match_dict()
    target = torch.zeros(5, 2)
    with pytest.raises(ShapeError):
        match_reprojection_loss({"keypoints0": target}, target)
    with pytest.raises(DTypeError):
        match_reprojection_loss([target], target)  # type: ignore[arg-type]
    with pytest.raises(ShapeError):
        match_reprojection_loss(matches, torch.zeros(4, 2))
    with pytest.raises(ShapeError):
        match_reprojection_loss({**matches, "batch_indexes": torch.zeros(3)}, target)
    with pytest.raises(ShapeError):
        match_reprojection_loss(matches, target, valid=torch.ones(4, dtype=torch.bool))
    with pytest.raises(DTypeError):
        match_reprojection_loss(matches, target, valid=torch.ones(5))
    with pytest.raises(DTypeError):
        match_reprojection_loss(matches, target.long())
    with pytest.raises(ValueRangeError, match="keypoints1"):
        match_reprojection_loss({**matches, "keypoints1": torch.full((5, 2), float("nan"))}, target)
    with pytest.raises(ValueRangeError, match="target_keypoints1"):
        match_reprojection_loss(matches, torch.full((5, 2), float("nan")))
    with pytest.raises(ShapeError, match="confidence"):
        match_reprojection_loss({"keypoints1": target}, target, confidence_weighted=True)
    with pytest.raises(ValueRangeError):
        match_reprojection_loss(matches, target, dist_th=-1.0)
    with pytest.raises(ValueRangeError):
        MatchReprojectionLoss(reduction="avg")
    with pytest.raises(DeviceError):
        match_reprojection_loss(matches, target.to("meta"))


# ----------------------------------------------------------------------------------- assignment NLL
def _reference_nll(log_assignment: torch.Tensor, m0: torch.Tensor, m1: torch.Tensor, lam: float) -> torch.Tensor:
    """glue-factory's NLLLoss written with dense weights, per pair."""
    b, m, n = log_assignment.shape[0], log_assignment.shape[1] - 1, log_assignment.shape[2] - 1
    w = torch.zeros_like(log_assignment)
    for k in range(b):
        for i in range(m):
            if m0[k, i] >= 0:
                w[k, i, m0[k, i]] = 1.0
    w[:, :m, -1] = (m0 == -1).to(w)
    w[:, -1, :n] = (m1 == -1).to(w)
    s = log_assignment * w
    num_pos = w[:, :m, :n].sum((1, 2)).clamp(min=1.0)
    nll_pos = -s[:, :m, :n].sum((1, 2)) / num_pos
    nll_neg = -(s[:, :m, -1].sum(1) + s[:, -1, :n].sum(1)) / (
        w[:, :m, -1].sum(1).clamp(min=1.0) + w[:, -1, :n].sum(1).clamp(min=1.0)
    )
    return lam * nll_pos + (1 - lam) * nll_neg


def _targets() -> tuple[torch.Tensor, torch.Tensor]:
    m0 = torch.tensor([[2, 0, -1, -2, 1], [-2, -1, 3, 0, -1]])
    m1 = torch.tensor([[1, 4, 0, -1], [3, -2, -1, 2]])
    return m0, m1


def test_assignment_nll_matches_glue_factory_and_prefers_the_truth() -> None:
    m0, m1 = _targets()
    g = torch.Generator().manual_seed(0)
    log_assignment = torch.log_softmax(torch.randn(2, 6, 5, generator=g, dtype=torch.float64), dim=1)
    for lam in (0.5, 0.8):
        per = assignment_nll_loss(log_assignment, m0, m1, nll_balancing=lam, reduction="none")
        torch.testing.assert_close(per, _reference_nll(log_assignment, m0, m1, lam))
    loss, terms = assignment_nll_loss(log_assignment, m0, m1, return_terms=True)
    torch.testing.assert_close(loss, 0.5 * terms["nll_pos"] + 0.5 * terms["nll_neg"])
    assert float(terms["num_matchable"]) == 2.5 and float(terms["num_unmatchable"]) == 1.25
    torch.testing.assert_close(AssignmentNLLLoss(reduction="sum")(log_assignment, m0, m1), 2 * loss)
    # scores that put the mass on the true assignment give a lower loss than scores on a wrong one
    truth = torch.full((2, 6, 5), -8.0, dtype=torch.float64)
    wrong = truth.clone()
    for k in range(2):
        for i, j in enumerate(m0[k].tolist()):
            if j >= 0:
                truth[k, i, j] = 0.0
                wrong[k, i, (j + 1) % 4] = 0.0
            elif j == -1:
                truth[k, i, 4] = wrong[k, i, 4] = 0.0
    assert float(assignment_nll_loss(truth, m0, m1)) + 3.0 < float(assignment_nll_loss(wrong, m0, m1))


def test_assignment_nll_gradient_and_gradcheck() -> None:
    m0, m1 = _targets()
    scores = torch.randn(2, 6, 5, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda s: assignment_nll_loss(s, m0, m1), (scores,), fast_mode=True)
    log_assignment = torch.log_softmax(scores, dim=1)
    log_assignment.retain_grad()
    assignment_nll_loss(log_assignment, m0, m1).backward()
    grad = log_assignment.grad
    assert float(grad[0, 3].abs().sum()) == 0.0  # keypoint 3 of pair 0 is unknown (-2)
    assert float(grad[0, 0, 2]) < 0 and float(grad[0, 0, :2].abs().sum()) == 0.0  # only its positive
    assert float(grad[0, 2, 4]) < 0  # unmatched: its dustbin score


def test_assignment_nll_reaches_lightglue_parameters() -> None:
    torch.manual_seed(0)
    lightglue = KF.LightGlue(
        features=None, input_dim=16, descriptor_dim=16, n_layers=2, num_heads=2,
        depth_confidence=-1, width_confidence=-1, flash=False,
    )  # fmt: skip
    size = torch.tensor([[64.0, 48.0]])
    feats = [{"keypoints": torch.rand(1, k, 2) * 40, "descriptors": torch.randn(1, k, 16), "image_size": size}
             for k in (5, 4)]  # fmt: skip
    m0, m1 = _targets()
    out = lightglue({"image0": feats[0], "image1": feats[1]})
    assignment_nll_loss(out["log_assignment"], m0[:1], m1[:1]).backward()
    grads = {n: p.grad for n, p in lightglue.named_parameters() if p.requires_grad}
    reached = [n for n, g in grads.items() if g is not None and float(g.abs().sum()) > 0]
    assert any(n.startswith("transformers.0") for n in reached) and any(
        n.startswith("log_assignment.1") for n in reached
    )
    assert len(reached) >= 0.6 * len(grads)  # token confidence heads get no gradient from this loss


def test_assignment_nll_errors() -> None:
    m0, m1 = _targets()
    la = torch.zeros(2, 6, 5)
    with pytest.raises(DTypeError, match="width_confidence"):
        assignment_nll_loss(None, m0, m1)  # type: ignore[arg-type]
    with pytest.raises(ShapeError):
        assignment_nll_loss(la[0], m0, m1)
    with pytest.raises(ShapeError):
        assignment_nll_loss(la, m0[:, :4], m1)
    with pytest.raises(DTypeError):
        assignment_nll_loss(la, m0.float(), m1)
    with pytest.raises(DTypeError):
        assignment_nll_loss(la.long(), m0, m1)
    with pytest.raises(ValueRangeError, match="indices"):
        assignment_nll_loss(la, m0.clamp(max=3) + 2, m1)
    with pytest.raises(ValueRangeError, match="disagree"):
        assignment_nll_loss(la, m0, torch.tensor([[1, 4, 0, -1], [3, -2, -1, -1]]))
    with pytest.raises(ValueRangeError):
        assignment_nll_loss(la, m0, m1, nll_balancing=1.5)
    with pytest.raises(TypeError):
        AssignmentNLLLoss(balancing=0.5)
    # one pair without keypoints in image 1 (N = 0): every keypoint of image 0 is unmatched
    empty = assignment_nll_loss(torch.zeros(1, 3, 1), torch.tensor([[-1, -1]]), torch.zeros(1, 0, dtype=torch.long))
    assert float(empty) == 0.0


# ------------------------------------------------------------------------------------------ chains
def test_chain_matches_composes_and_drops_disagreements() -> None:
    # three frames with 4 keypoints each; frame t -> t+1 permutes them
    perm01, perm12 = torch.tensor([2, 0, 3, 1]), torch.tensor([1, 3, 0, 2])
    inv = lambda p: torch.argsort(p)  # noqa: E731
    m0, m1 = chain_matches([perm01[None], perm12[None]], [inv(perm01)[None], inv(perm12)[None]])
    torch.testing.assert_close(m0[0], perm12[perm01])
    torch.testing.assert_close(m1[0], inv(perm12[perm01]))
    # a break at the first link is unknown, at the last link unmatched; a backward chain that disagrees: -2
    a01 = torch.tensor([[2, -1, 3, 1]])
    a10 = torch.tensor([[-2, 3, 0, 2]])
    a12 = torch.tensor([[1, 3, -1, 2]])
    a21 = torch.tensor([[-2, 0, 3, 1]])
    c0, c1 = chain_matches([a01, a12], [a10, a21])
    # 0 -> 2 -> -1 (last link: unmatched); 1 -> -1 (first link: unknown); 2 -> 3 -> 2; 3 -> 1 -> 3
    assert c0.tolist() == [[-1, -2, 2, 3]]
    assert c1.tolist() == [[-2, -2, 2, 3]]
    bad0, bad1 = chain_matches([torch.tensor([[1, 0]])], [torch.tensor([[1, 1]])])  # 1 -> 0 but 0 -> 1
    assert bad0.tolist() == [[-2, 0]] and bad1.tolist() == [[1, -2]]
    with pytest.raises(ShapeError):
        chain_matches([a01, a12], [a10])
    with pytest.raises(ShapeError):
        chain_matches([a01, torch.tensor([[0, 1]])], [a10, a21])
    with pytest.raises(DTypeError):
        chain_matches([a01.float()], [a10])
    with pytest.raises(DTypeError):
        chain_matches([], [])
    with pytest.raises(ValueRangeError):
        chain_matches([a01 + 5], [a10])


def test_chain_consistency_loss_is_the_nll_of_the_chained_matches() -> None:
    a01, a10 = torch.tensor([[2, -1, 3, 1]]), torch.tensor([[-2, 3, 0, 2]])
    a12, a21 = torch.tensor([[1, 3, -1, 2]]), torch.tensor([[-2, 0, 3, 1]])
    log_assignment = torch.log_softmax(torch.randn(1, 5, 5, dtype=torch.float64), dim=1).requires_grad_()
    loss = chain_consistency_loss(log_assignment, [a01, a12], [a10, a21])
    c0, c1 = chain_matches([a01, a12], [a10, a21])
    torch.testing.assert_close(loss, assignment_nll_loss(log_assignment, c0, c1))
    torch.testing.assert_close(ChainConsistencyLoss()(log_assignment, [a01, a12], [a10, a21]), loss)
    loss.backward()
    assert log_assignment.grad is not None and float(log_assignment.grad[0, 1].abs().sum()) == 0.0


def test_track_consistency_loss() -> None:
    chained = torch.tensor([[[10.0, 10.0], [30.0, 30.0], [60.0, 60.0], [float("nan"), 1.0]]], requires_grad=True)
    direct = torch.tensor([[[13.0, 14.0], [30.0, 31.0], [90.0, 60.0], [5.0, 5.0]]])
    loss, kept = track_consistency_loss(chained, direct, return_mask=True)
    assert kept.tolist() == [[False, True, False, False]]  # 5 px and 30 px: mis-tracks; NaN: lost
    torch.testing.assert_close(loss, torch.tensor(1.0))
    loss.backward()
    assert torch.isfinite(chained.grad).all() and float(chained.grad[0, 1, 1]) == -1.0
    wide = track_consistency_loss(chained, direct, dist_th=None, valid=torch.tensor([[True, True, False, True]]))
    torch.testing.assert_close(wide, torch.tensor(3.0))  # (5 + 1) / 2
    torch.testing.assert_close(TrackConsistencyLoss(dist_th=None, reduction="sum")(chained, direct), torch.tensor(36.0))
    d = torch.rand(3, 2, dtype=torch.float64) * 3
    c = (d + torch.tensor([1.0, 2.0], dtype=torch.float64)).requires_grad_()
    assert torch.autograd.gradcheck(lambda x: track_consistency_loss(x, d, dist_th=None), (c,), fast_mode=True)
    with pytest.raises(ShapeError):
        track_consistency_loss(chained, direct[:, :3])
    with pytest.raises(ShapeError):
        track_consistency_loss(torch.zeros(3), torch.zeros(3))
    with pytest.raises(DTypeError):
        track_consistency_loss(chained, direct, valid=torch.ones(1, 4))
    with pytest.raises(ValueRangeError):
        track_consistency_loss(chained, direct, dist_th=0.0)


# ------------------------------------------------------------------------------------ fine-tuning
def test_a_tiny_label_free_finetuning_loop_lowers_the_loss() -> None:
    """FAST + SIFT descriptors, LK targets on a shifted photo pair, a two-layer LightGlue from scratch."""
    torch.manual_seed(0)
    cam = torch.from_numpy(skimage.data.camera()).float()[None, None] / 255.0
    image0, image1 = cam[..., 40:200, 60:300], cam[..., 37:197, 55:295]  # content moves by (+5, +3)
    sift = KF.SIFTDescriptor(32)

    def features(image: torch.Tensor) -> dict[str, torch.Tensor]:
        kps = detect_fast(image, max_points=48, min_distance=8.0)[0][:1]
        lafs = KF.laf_from_center_scale_ori(kps, torch.full((1, kps.shape[1], 1, 1), 8.0))
        desc = KF.get_laf_descriptors(image, lafs, sift, patch_size=32)
        return {"keypoints": kps, "descriptors": desc, "image_size": torch.tensor([[240.0, 160.0]])}

    f0, f1 = features(image0), features(image1)
    targets = lk_match_targets(image0, image1, f0["keypoints"], f1["keypoints"])
    assert int((targets["matches0"] >= 0).sum()) >= 20
    lightglue = KF.LightGlue(
        features=None, input_dim=128, descriptor_dim=32, n_layers=2, num_heads=2,
        depth_confidence=-1, width_confidence=-1, flash=False,
    )  # fmt: skip
    optimizer = torch.optim.Adam(lightglue.parameters(), lr=5e-3)
    losses = []
    for _ in range(25):
        out = lightglue({"image0": f0, "image1": f1})
        loss = assignment_nll_loss(out["log_assignment"], targets["matches0"], targets["matches1"])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0]  # about 4.9 -> 1.1
    lightglue.eval()
    with torch.no_grad():
        pred = lightglue({"image0": f0, "image1": f1})["matches0"][0]
    correct = (pred >= 0) & (pred == targets["matches0"][0])
    assert int(correct.sum()) >= 15 and int(correct.sum()) > 3 * int(((pred >= 0) & ~correct).sum())
