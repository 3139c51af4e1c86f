"""calc_optical_flow: OpenCV's calcOpticalFlowPyrLK call and results, SELC underneath."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import skimage.data
import torch
from _handmade import FilterBankDescriptor, RedOnly

from kornia_selc import (
    DeviceError,
    DTypeError,
    MatchConfig,
    SELCDescriptor,
    ShapeError,
    ValueRangeError,
    default_weights_path,
    optical_flow,
)
from kornia_selc.optical_flow import calc_optical_flow, clear_matcher_cache
from kornia_selc.supervision import bidirectional_lk

_CAMERA = skimage.data.camera()


def view(dx: float = 0, dy: float = 0) -> np.ndarray:
    """A 240x320 window of the camera photo with its content moved by (dx, dy) pixels (sub-pixel allowed)."""
    m = np.float32([[1, 0, dx - 100], [0, 1, dy - 100]])
    return cv2.warpAffine(_CAMERA, m, (320, 240), flags=cv2.INTER_LINEAR)


@pytest.fixture(scope="module")
def points() -> np.ndarray:
    fast = cv2.FastFeatureDetector.create(30, True)
    kps = sorted(fast.detect(view(), None), key=lambda k: -k.response)
    pts = np.array([k.pt for k in kps if 30 < k.pt[0] < 290 and 30 < k.pt[1] < 210][:40], np.float32)
    return pts.reshape(-1, 1, 2)


@pytest.fixture(scope="module")
def net() -> FilterBankDescriptor:
    return FilterBankDescriptor()


@pytest.mark.parametrize("bgr", [False, True])
@pytest.mark.parametrize("layout", [(-1, 1, 2), (-1, 2)])
def test_same_types_shapes_dtypes_as_opencv(points: np.ndarray, net, bgr: bool, layout: tuple) -> None:
    prev, nxt = view(), view(1.5, -0.5)
    if bgr:
        prev, nxt = cv2.cvtColor(prev, cv2.COLOR_GRAY2BGR), cv2.cvtColor(nxt, cv2.COLOR_GRAY2BGR)
    pts = points.reshape(layout)
    ours = calc_optical_flow(prev, nxt, pts, None, winSize=(21, 21), maxLevel=3, descriptor=net)
    ref = cv2.calcOpticalFlowPyrLK(prev, nxt, pts, None, winSize=(21, 21), maxLevel=3)
    assert isinstance(ours, tuple) and len(ours) == len(ref) == 3
    for a, b in zip(ours, ref):
        assert type(a) is type(b) and a.shape == b.shape and a.dtype == b.dtype


def test_accuracy_and_status(points: np.ndarray, net) -> None:
    shift = np.array([1.5, -0.5], np.float32)
    p1, st, err = calc_optical_flow(view(), view(*shift), points, None, descriptor=net)
    good = st[:, 0] == 1
    assert good.mean() >= 0.9
    e = np.linalg.norm(p1[good, 0] - points[good, 0] - shift, axis=1)
    assert np.median(e) < 0.2 and e.max() < 1.0
    assert ((err >= 0) & (err <= 2)).all() and float(np.median(err[good])) < 0.1  # err = 1 - similarity


def test_runs_with_its_torch_threads_and_restores_the_count(points: np.ndarray) -> None:
    seen: list[int] = []

    class Recording(FilterBankDescriptor):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            seen.append(torch.get_num_threads())
            return super().forward(x)

    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        net = Recording()
        calc_optical_flow(view(), view(1.0), points, None, descriptor=net)  # default: one thread
        assert set(seen) == {1} and torch.get_num_threads() == 2
        seen.clear()
        calc_optical_flow(view(), view(1.0), points, None, descriptor=net, torch_threads=None)
        assert set(seen) == {2}
        with pytest.raises(ValueRangeError, match="torch_threads"):
            calc_optical_flow(view(), view(1.0), points, None, descriptor=net, torch_threads=0)
    finally:
        torch.set_num_threads(before)


def test_use_initial_flow(points: np.ndarray, net) -> None:
    shift = np.array([30.0, 0.0], np.float32)  # beyond the fine level's reach
    prev, nxt = view(), view(*shift)
    p1, st, _ = calc_optical_flow(prev, nxt, points, None, maxLevel=0, descriptor=net)
    right = np.linalg.norm(p1[:, 0] - points[:, 0] - shift, axis=1) < 1.0
    assert (right & (st[:, 0] == 1)).sum() <= 4
    guess = points + shift + np.float32([1.0, -1.5])  # e.g. from an IMU
    p1, st, _ = calc_optical_flow(
        prev, nxt, points, guess, maxLevel=0, flags=cv2.OPTFLOW_USE_INITIAL_FLOW, descriptor=net
    )
    good = st[:, 0] == 1
    assert good.mean() >= 0.85
    assert np.linalg.norm(p1[good, 0] - points[good, 0] - shift, axis=1).max() < 1.0
    # without the flag next_pts is ignored, as in OpenCV
    p2, _, _ = calc_optical_flow(prev, prev, points, guess, descriptor=net)
    assert np.abs(p2 - points).max() < 0.5


def test_pyramid_level_follows_large_motion(points: np.ndarray, net) -> None:
    shift = np.array([22.0, 9.0], np.float32)
    p1, st, _ = calc_optical_flow(view(), view(*shift), points, None, maxLevel=3, descriptor=net)
    good = st[:, 0] == 1
    assert good.mean() >= 0.8
    assert np.median(np.linalg.norm(p1[good, 0] - points[good, 0] - shift, axis=1)) < 0.3


def test_outputs_written_in_place_and_empty(points: np.ndarray, net) -> None:
    status = np.zeros((len(points), 1), np.uint8)
    err = np.zeros((len(points), 1), np.float32)
    _, st, e = calc_optical_flow(view(), view(1), points, None, status, err, descriptor=net)
    assert st is status and e is err and status.sum() > 0
    p1, st, e = calc_optical_flow(view(), view(1), np.zeros((0, 1, 2), np.float32), None, descriptor=net)
    assert p1.shape == (0, 1, 2) and st.shape == (0, 1) and e.shape == (0, 1)
    assert p1.dtype == np.float32 and st.dtype == np.uint8 and e.dtype == np.float32


def test_backend_is_cached_between_calls(points: np.ndarray, net) -> None:
    clear_matcher_cache()
    calc_optical_flow(view(), view(1), points, None, descriptor=net)
    assert len(optical_flow._BACKENDS) == 1
    ((owner, first),) = optical_flow._BACKENDS.values()
    calc_optical_flow(view(), view(2), points, None, maxLevel=0, descriptor=net)  # other search, same backend
    assert len(optical_flow._BACKENDS) == 1 and next(iter(optical_flow._BACKENDS.values()))[1] is first
    assert first.module is net and owner() is net
    clear_matcher_cache()
    assert len(optical_flow._BACKENDS) == 0


def test_a_new_descriptor_with_a_freed_ones_id_gets_its_own_backend(points: np.ndarray, net) -> None:
    # the cache is keyed by id(descriptor); a descriptor made after another was freed can get its id, and must
    # not run the freed one's weights
    clear_matcher_cache()
    calc_optical_flow(view(), view(1), points, None, descriptor=net)
    ((key, entry),) = optical_flow._BACKENDS.items()
    other = FilterBankDescriptor()
    optical_flow._BACKENDS[(id(other), *key[1:])] = entry  # what the new descriptor finds when it reuses the id
    calc_optical_flow(view(), view(1), points, None, descriptor=other)
    assert optical_flow._BACKENDS[(id(other), *key[1:])][1].module is other
    linear = torch.nn.Linear(2, 2)
    optical_flow._BACKENDS[(id(linear), *key[1:])] = entry
    with pytest.raises(DTypeError, match="does not map"):  # probed, not run as ``net``
        calc_optical_flow(view(), view(1), points, None, descriptor=linear)
    clear_matcher_cache()


@pytest.mark.parametrize("max_level", [1, 2, 3])
def test_search_reaches_as_far_as_lk(max_level: int) -> None:
    reach = optical_flow.lk_reach((21, 21), max_level)
    for patch in (32, (16, 32)):
        pyramid = optical_flow.lk_search_pyramid((480, 640), MatchConfig(patch_size=patch), (21, 21), max_level)
        assert pyramid.reach >= reach
        scales = [lv.scale for lv in pyramid.levels]
        assert all(a / b <= 4.0 + 1e-6 for a, b in zip(scales, scales[1:]))
    assert len(optical_flow.lk_search_pyramid((480, 640), MatchConfig(), (21, 21), 0)) == 1


def test_search_levels_are_built_once_per_arguments() -> None:
    """A video calls with the same arguments every frame: the levels are kept, and equal arguments (a list
    window) find them; other arguments get their own."""
    cfg = MatchConfig()
    first = optical_flow.lk_search_pyramid((480, 640), cfg, (21, 21), 2)
    assert optical_flow.lk_search_pyramid((480, 640), MatchConfig(), [21, 21], 2) is first
    other = optical_flow.lk_search_pyramid((480, 640), cfg, (21, 21), 3)
    assert other is not first and other.reach > first.reach


def test_a_shift_lk_reaches_is_found(net) -> None:
    # 60 px: beyond maxLevel=1 (21 px) and within maxLevel=3 (84 px), for LK and for the drop-in alike
    shift = 60.0
    big = np.ascontiguousarray(_CAMERA[40:440, 20:500])
    moved = np.ascontiguousarray(np.roll(big, int(shift), axis=1))
    fast = cv2.FastFeatureDetector.create(30, True)
    pts = np.array([k.pt for k in fast.detect(big, None) if 120 < k.pt[0] < 360 and 80 < k.pt[1] < 320], np.float32)
    pts = pts[:40].reshape(-1, 1, 2)
    truth = pts[:, 0] + [shift, 0]
    for level, expect in ((1, False), (3, True)):
        lk, st_lk, _ = cv2.calcOpticalFlowPyrLK(big, moved, pts, None, winSize=(21, 21), maxLevel=level)
        ours, st, _ = calc_optical_flow(big, moved, pts, None, winSize=(21, 21), maxLevel=level, descriptor=net)
        found = (st[:, 0] == 1) & (np.linalg.norm(ours[:, 0] - truth, axis=1) < 1.0)
        found_lk = (st_lk[:, 0] == 1) & (np.linalg.norm(lk[:, 0] - truth, axis=1) < 1.0)
        assert (found.mean() > 0.8) == expect and (found_lk.mean() > 0.8) == expect


def test_bgr_colour_order() -> None:
    # an RGB descriptor that sees only the red channel; the texture is only in red
    rgb0 = np.zeros((240, 320, 3), np.uint8)
    rgb1 = rgb0.copy()
    rgb0[..., 0], rgb1[..., 0] = view(), view(2, 1)
    rgb0[..., 2] = rgb1[..., 2] = 90  # blue is flat
    fast = cv2.FastFeatureDetector.create(30, True)
    pts = np.array([k.pt for k in fast.detect(view(), None) if 30 < k.pt[0] < 290 and 30 < k.pt[1] < 210], np.float32)
    pts = pts[:20].reshape(-1, 1, 2)
    p1, st, _ = calc_optical_flow(rgb0[..., ::-1].copy(), rgb1[..., ::-1].copy(), pts, None, descriptor=RedOnly())
    err = np.linalg.norm(p1[:, 0] - pts[:, 0] - [2.0, 1.0], axis=1)
    assert np.median(err) < 0.2 and st.mean() > 0.8


def test_device_errors(points: np.ndarray, net) -> None:
    with pytest.raises(DeviceError, match="meta"):
        calc_optical_flow(view(), view(1), points, None, descriptor=net, device="meta")
    with pytest.raises(DeviceError, match="bogus"):
        calc_optical_flow(view(), view(1), points, None, descriptor=net, device="bogus")


def test_random_descriptor_and_rgb(points: np.ndarray) -> None:
    rgb_net = SELCDescriptor(in_channels=3).eval()
    bgr = cv2.cvtColor(view(), cv2.COLOR_GRAY2BGR)
    p1, st, err = calc_optical_flow(bgr, bgr, points, None, descriptor=rgb_net)
    assert p1.shape == points.shape and st.shape == (len(points), 1) and np.isfinite(err).all()


def test_errors(points: np.ndarray, net) -> None:
    with pytest.raises(DTypeError, match="prev_img"):
        calc_optical_flow(torch.zeros(1, 1, 8, 8), view(), points, None, descriptor=net)  # type: ignore[arg-type]
    with pytest.raises(DTypeError, match="prev_img"):
        calc_optical_flow(view().astype(np.int32), view(), points, None, descriptor=net)
    with pytest.raises(ShapeError, match="size"):
        calc_optical_flow(view(), view()[:100], points, None, descriptor=net)
    with pytest.raises(ShapeError, match="prev_pts"):
        calc_optical_flow(view(), view(), np.zeros((3, 3), np.float32), None, descriptor=net)
    with pytest.raises(DTypeError, match="prev_pts"):
        calc_optical_flow(view(), view(), points.astype(np.int32), None, descriptor=net)
    with pytest.raises(ValueRangeError, match="OPTFLOW_USE_INITIAL_FLOW"):
        calc_optical_flow(view(), view(), points, None, flags=cv2.OPTFLOW_USE_INITIAL_FLOW, descriptor=net)
    with pytest.raises(ShapeError, match="next_pts"):
        calc_optical_flow(view(), view(), points, points[:3], flags=cv2.OPTFLOW_USE_INITIAL_FLOW, descriptor=net)


@pytest.mark.skipif(not default_weights_path().is_file(), reason="no shipped weights")
def test_shipped_weights_on_a_low_quality_pair() -> None:
    from kornia_selc.data import SyntheticSequence

    seq = SyntheticSequence("gravel", num_frames=2, seed=3, degrade="low_quality")  # a held-out photo
    prev, nxt = (np.rint(f[0].numpy() * 255).astype(np.uint8) for f in seq.frames)
    pts = cv2.goodFeaturesToTrack(prev, 100, 0.01, 10).astype(np.float32)
    truth, _ = seq.ground_truth(torch.from_numpy(pts[:, 0]))
    p1, st, _ = calc_optical_flow(prev, nxt, pts, None, winSize=(21, 21), maxLevel=3)  # shipped descriptor
    ok = st[:, 0] == 1
    assert ok.mean() >= 0.9
    err = np.linalg.norm(p1[ok, 0] - truth[1, ok].numpy(), axis=1)
    assert (err <= 1.0).mean() >= 0.95


def test_absent_gpu_is_a_device_error(points: np.ndarray, net) -> None:
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    with pytest.raises(DeviceError, match="cuda"):
        calc_optical_flow(view(), view(1), points, None, descriptor=net, device="cuda")


def test_module_that_is_no_descriptor_is_refused(points: np.ndarray) -> None:
    with pytest.raises(DTypeError, match="does not map"):
        calc_optical_flow(view(), view(1), points, None, descriptor=torch.nn.Linear(2, 2))


def test_huge_max_level_and_tiny_patches(points: np.ndarray, net) -> None:
    p1, st, _ = calc_optical_flow(view(), view(2), points, None, maxLevel=2000, descriptor=net)
    assert np.isfinite(p1).all() and st.mean() > 0.8
    # 8 px coarse patches: the untrusted border is clamped as in build_pyramid, no division by zero
    pyramid = optical_flow.lk_search_pyramid((240, 320), MatchConfig(patch_size=(8, 8)), (21, 21), 3)
    assert pyramid.reach >= 84
    _, st, _ = calc_optical_flow(view(), view(1), points, None, descriptor=net, patch_size=(8, 8))
    assert st.shape == (len(points), 1)


def test_read_only_outputs_are_refused(points: np.ndarray, net) -> None:
    status = np.zeros((len(points), 1), np.uint8)
    status.setflags(write=False)
    with pytest.raises(ValueRangeError, match="status is a read-only"):
        calc_optical_flow(view(), view(1), points, None, status, descriptor=net)


def test_non_finite_point_has_status_0_and_infinite_error(points: np.ndarray, net) -> None:
    pts = points.copy()
    pts[0, 0, 0] = np.nan
    pts[1, 0, 1] = np.inf
    _, st, err = calc_optical_flow(view(), view(1), pts, None, descriptor=net)
    assert st[:2, 0].tolist() == [0, 0] and np.isinf(err[:2, 0]).all()
    assert np.isfinite(err[2:]).all()


def _fast_points(image: np.ndarray, count: int = 60) -> np.ndarray:
    kps = sorted(cv2.FastFeatureDetector.create(20).detect(image, None), key=lambda k: -k.response)[:count]
    return np.array([[k.pt] for k in kps], np.float32)


@pytest.mark.skipif(not default_weights_path().is_file(), reason="no shipped weights")
def test_unrelated_frames_give_status_0() -> None:
    def gray(photo: np.ndarray) -> np.ndarray:
        return cv2.resize(cv2.cvtColor(photo, cv2.COLOR_RGB2GRAY), (320, 240))

    prev = gray(skimage.data.astronaut())
    pts = _fast_points(prev)
    noise = (np.random.default_rng(0).random(prev.shape) * 255).astype(np.uint8)
    # before the mutual check on every level: 8 / 16 / 6 of these 60 points had status 1
    for nxt in (gray(skimage.data.coffee()), prev[:, ::-1].copy(), noise):
        _, st, _ = calc_optical_flow(prev, nxt, pts)
        assert st.sum() <= 4
    p1, st, _ = calc_optical_flow(prev, np.roll(prev, (2, 3), (0, 1)), pts)
    ok = st[:, 0] == 1
    err = np.linalg.norm(p1[ok, 0] - pts[ok, 0] - [3, 2], axis=1)
    assert ok.mean() >= 0.9 and (err < 1.0).mean() >= 0.95


def test_lk_pass_keeps_lk_where_it_is_sure_and_matches_the_rest(points: np.ndarray, net) -> None:
    prev = view()
    easy = view(1.5, -0.5)
    p1, st, err = calc_optical_flow(prev, easy, points, None, descriptor=net, lk_pass=True)
    ref, ref_st, _ = cv2.calcOpticalFlowPyrLK(prev, easy, points, None, winSize=(21, 21), maxLevel=3)
    kept = (st[:, 0] == 1) & (err[:, 0] <= 0.25)
    assert kept.mean() > 0.9  # an easy shift: LK's own result for nearly every point
    assert np.abs(p1[kept] - ref[kept]).max() < 1e-4
    assert np.median(np.abs(p1[kept] - points[kept] - np.float32([1.5, -0.5]))) < 0.05
    # blurred, with half the contrast: LK is unsure of many points; those are the descriptor's matches
    hard = (cv2.GaussianBlur(view(1.5, -0.5), (0, 0), 2.0) * 0.5 + 60).astype(np.uint8)
    p1, st, err = calc_optical_flow(prev, hard, points, None, descriptor=net, lk_pass=True, lk_pass_fb=0.1)
    full, full_st, full_err = calc_optical_flow(prev, hard, points, None, descriptor=net)
    _, lk_ok, fb = bidirectional_lk(prev, hard, torch.from_numpy(points[:, 0]), fb_threshold=0.1)
    matched = ~lk_ok.numpy()
    assert matched.sum() > 5
    assert np.allclose(p1[matched], full[matched], atol=1e-4)
    assert np.array_equal(st[matched], full_st[matched]) and np.allclose(err[matched], full_err[matched])
    assert np.allclose(err[~matched, 0], fb.numpy()[~matched], atol=1e-5)


def test_lk_pass_arguments_are_checked(points: np.ndarray, net) -> None:
    with pytest.raises(DTypeError, match="lk_pass"):
        calc_optical_flow(view(), view(1), points, None, descriptor=net, lk_pass="yes")
    with pytest.raises(ValueRangeError, match="lk_pass_fb"):
        calc_optical_flow(view(), view(1), points, None, descriptor=net, lk_pass=True, lk_pass_fb=-1.0)
    p1, st, _ = calc_optical_flow(view(), view(2), points, None, maxLevel=2000, descriptor=net, lk_pass=True)
    assert np.isfinite(p1).all() and st.mean() > 0.8


def test_lk_pass_makes_float_images_only_for_the_descriptor(points: np.ndarray, net, monkeypatch) -> None:
    made = []
    convert = optical_flow.as_image
    monkeypatch.setattr(optical_flow, "as_image", lambda *a, **k: made.append(a[1]) or convert(*a, **k))
    prev = view()
    p1, st, _ = calc_optical_flow(prev, view(1.5, -0.5), points, None, descriptor=net, lk_pass=True, lk_pass_fb=5.0)
    assert st.all() and made == []  # LK kept every point: no float copy of either image
    ref, _, _ = calc_optical_flow(prev, view(1.5, -0.5), points, None, descriptor=net, lk_pass=True, lk_pass_fb=5.0)
    assert np.array_equal(p1, ref)
    hard = (cv2.GaussianBlur(view(1.5, -0.5), (0, 0), 2.0) * 0.5 + 60).astype(np.uint8)
    calc_optical_flow(prev, hard, points, None, descriptor=net, lk_pass=True, lk_pass_fb=0.1)
    assert made == ["prev_img", "next_img"]  # the unsure points: both images, once
    # the images are still checked where LK alone runs
    with pytest.raises(ShapeError, match="prev_img .* and next_img .* must have one size"):
        calc_optical_flow(prev, prev[:100], points, None, descriptor=net, lk_pass=True)
    with pytest.raises(ValueRangeError, match="next_img"):
        calc_optical_flow(prev, prev.astype(np.float32), points, None, descriptor=net, lk_pass=True)
    with pytest.raises(DTypeError, match="prev_img"):
        calc_optical_flow(prev.astype(np.int32), prev, points, None, descriptor=net, lk_pass=True)


def _lk_calls(monkeypatch) -> list:
    """Count OpenCV's LK runs: the points of each call."""
    import kornia_selc.supervision.lk as lk_module

    runs: list = []
    real = lk_module.cv2.calcOpticalFlowPyrLK

    class _Cv2:
        def __getattr__(self, name: str):
            return getattr(cv2, name)

        @staticmethod
        def calcOpticalFlowPyrLK(*args, **kwargs):
            runs.append(len(args[2]))
            return real(*args, **kwargs)

    monkeypatch.setattr(lk_module, "cv2", _Cv2())
    return runs


def test_the_forward_backward_idiom_reuses_the_first_calls_backward_run(points: np.ndarray, net, monkeypatch) -> None:
    prev, nxt = view(), view(1.5, -0.5)
    args = {"winSize": (15, 15), "maxLevel": 2, "descriptor": net, "lk_pass": True}
    clear_matcher_cache()
    p1, st, _ = calc_optical_flow(prev, nxt, points, None, **args)
    clear_matcher_cache()
    fresh = calc_optical_flow(nxt, prev, p1, None, **args)  # without the first call's run
    clear_matcher_cache()
    runs = _lk_calls(monkeypatch)
    p1b, _, _ = calc_optical_flow(prev, nxt, points, None, **args)
    back = calc_optical_flow(nxt, prev, p1b, None, **args)  # OpenCV's lk_track.py: p0r = flow(img1, img0, p1)
    n = len(points)
    assert runs == [n, n, n]  # the second call's forward run is the first call's backward run
    for a, b in zip(back, fresh):
        np.testing.assert_array_equal(a, b)
    assert np.abs(back[0] - points).max() < 0.1 and bool(st.all())
    # points moved since (a row of p1 changed): LK runs again for those only, the same results as without
    moved = p1b.copy()
    moved[:3] += 0.25
    clear_matcher_cache()
    fresh = calc_optical_flow(nxt, prev, moved, None, **args)
    calc_optical_flow(prev, nxt, points, None, **args)
    runs.clear()
    for a, b in zip(calc_optical_flow(nxt, prev, moved, None, **args), fresh):
        np.testing.assert_array_equal(a, b)
    assert runs == [3, n]


def test_the_reused_run_needs_the_same_pixels_and_settings(points: np.ndarray, net, monkeypatch) -> None:
    prev, nxt = view(), view(1.5, -0.5)
    args = {"winSize": (15, 15), "maxLevel": 2, "descriptor": net, "lk_pass": True}
    n = len(points)
    runs = _lk_calls(monkeypatch)
    for change in ("pixels", "settings", "thread"):
        clear_matcher_cache()
        p1, _, _ = calc_optical_flow(prev, nxt, points, None, **args)
        runs.clear()
        second = dict(args)
        image = nxt
        if change == "pixels":  # the caller wrote a new frame into the same array
            image = nxt.copy()
            calc_optical_flow(prev, image, points, None, **args)
            image[100:140, 100:140] = 255 - image[100:140, 100:140]
            runs.clear()
        if change == "settings":
            second["winSize"] = (21, 21)
        if change == "thread":  # each thread keeps its own last run
            import threading

            worker = threading.Thread(target=calc_optical_flow, args=(image, prev, p1, None), kwargs=second)
            worker.start()
            worker.join()
            assert runs[:2] == [n, n]
            continue
        calc_optical_flow(image, prev, p1, None, **second)
        assert runs[:2] == [n, n], change  # nothing reused


def test_the_idiom_takes_the_float_copies_of_gray_images_from_the_first_call(points: np.ndarray, net, monkeypatch):
    made: list = []
    convert = optical_flow.as_image
    monkeypatch.setattr(optical_flow, "as_image", lambda *a, **k: made.append(a[1]) or convert(*a, **k))
    prev = view()
    hard = (cv2.GaussianBlur(view(1.5, -0.5), (0, 0), 2.0) * 0.5 + 60).astype(np.uint8)  # LK unsure of many
    args = {"descriptor": net, "lk_pass": True, "lk_pass_fb": 0.1}
    for bgr in (False, True):
        img0, img1 = (prev, hard) if not bgr else (cv2.cvtColor(prev, 8), cv2.cvtColor(hard, 8))  # GRAY2BGR
        clear_matcher_cache()
        p1, _, _ = calc_optical_flow(img0, img1, points, None, **args)
        clear_matcher_cache()
        fresh = calc_optical_flow(img1, img0, p1, None, **args)
        clear_matcher_cache()
        calc_optical_flow(img0, img1, points, None, **args)
        made.clear()
        back = calc_optical_flow(img1, img0, p1, None, **args)
        for a, b in zip(back, fresh):
            np.testing.assert_array_equal(a, b)
        assert made == (["prev_img", "next_img"] if bgr else [])  # gray: the first call's copies, swapped
        # a later pair (the video's next frame) converts its own
        made.clear()
        calc_optical_flow(img1, img0[::-1].copy(), p1, None, **args)
        assert made == ["prev_img", "next_img"]
