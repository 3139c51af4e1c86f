"""The HPatches evaluation on tiny folders written here, with known answers."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import skimage.data
import torch
from _handmade import FilterBankDescriptor
from torch import nn

import kornia_selc.eval.methods as methods_module
from kornia_selc import SELCDescriptor, ValueRangeError, WeightsError
from kornia_selc.config import MatchConfig
from kornia_selc.eval import (
    FastConfig,
    KorniaDescriptorMethod,
    LKMethod,
    OpenCVDescriptorMethod,
    SELCMethod,
    build_methods,
    evaluate_hpatches,
    find_kornia_weights,
    hpatches_table,
    load_kornia_feature,
    plot_hpatches,
    save_json,
)

SHIFTS = [(2, 1), (3, -2), (-4, 3), (5, 2), (-3, -4)]  # integer (dx, dy) of images 2..6


def _photo(name: str, size: tuple[int, int] = (120, 160)) -> np.ndarray:
    image = getattr(skimage.data, name)()
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    return cv2.resize(image, (size[1], size[0]), interpolation=cv2.INTER_AREA)


def _write_sequence(root: Path, name: str, photo: str, gains: bool = False) -> None:
    """Image 1 and five integer-shifted copies (optionally darker), with translation homographies."""
    folder = root / name
    folder.mkdir(parents=True)
    base = _photo(photo)
    cv2.imwrite(str(folder / "1.ppm"), cv2.cvtColor(base, cv2.COLOR_GRAY2BGR))
    for k, (dx, dy) in enumerate(SHIFTS, start=2):
        m = np.float32([[1, 0, dx], [0, 1, dy]])
        moved = cv2.warpAffine(
            base, m, base.shape[::-1], flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REFLECT
        )
        if gains:
            moved = np.clip(moved.astype(np.float32) * (1.0 - 0.1 * k) + 10, 0, 255).astype(np.uint8)
        cv2.imwrite(str(folder / f"{k}.ppm"), cv2.cvtColor(moved, cv2.COLOR_GRAY2BGR))
        np.savetxt(folder / f"H_1_{k}", np.array([[1, 0, dx], [0, 1, dy], [0, 0, 1]], dtype=np.float64))


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("hpatches")
    _write_sequence(root, "i_camera", "camera", gains=True)
    _write_sequence(root, "v_astronaut", "astronaut")
    _write_sequence(root, "i_dc", "coffee")  # one of the eight over-size names of the D2-Net protocol
    return root


class _Oracle(nn.Module):
    """Returns the true position (known shift) plus 2 px in x for even keypoints, nothing for odd ones."""

    label = "oracle"

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def forward(self, image0: torch.Tensor, image1: torch.Tensor, keypoints0: torch.Tensor) -> dict:
        dx, dy = SHIFTS[self.calls % 5]
        self.calls += 1
        out = keypoints0 + torch.tensor([dx + 2.0, float(dy)])
        valid = torch.zeros(keypoints0.shape[:2], dtype=torch.bool)
        valid[:, ::2] = True
        return {"keypoints1": out, "valid": valid}


def test_protocol_on_known_answer(root: Path) -> None:
    oracle = _Oracle()
    res = evaluate_hpatches(root, methods={"oracle": oracle}, max_keypoints=40, exclude_oversize=True)
    assert res["num_sequences"] == {"i": 1, "v": 1, "all": 2}  # i_dc excluded
    assert res["protocol"]["num_pairs"] == 10
    assert oracle.calls == 10
    summary = res["methods"]["oracle"]["splits"]["all"]
    assert summary["num_pairs"] == 10
    mma = dict(zip(summary["thresholds"], summary["mma"]))
    assert mma[1.0] == 0.0 and mma[2.0] == 1.0 and mma[10.0] == 1.0
    # recall@2: the even half of the keypoints whose shifted truth stays in the image
    recall2 = dict(zip(summary["thresholds"], summary["recall"]))[2.0]
    assert 0.45 <= recall2 <= 0.55
    assert 35.0 <= summary["mean_keypoints"] <= 40.0
    assert abs(summary["mean_returned"] - summary["mean_keypoints"] / 2) <= 0.5  # every even keypoint


def test_all_sequences_and_split_filter(root: Path) -> None:
    res = evaluate_hpatches(root, methods={"oracle": _Oracle()}, max_keypoints=10)
    assert res["num_sequences"] == {"i": 2, "v": 1, "all": 3}
    assert res["splits"] == ["i", "v", "all"]
    res = evaluate_hpatches(
        root, methods={"oracle": _Oracle()}, max_keypoints=10, splits=["i"], max_sequences=1
    )
    assert res["num_sequences"] == {"i": 1, "all": 1}
    with pytest.raises(ValueRangeError):
        evaluate_hpatches(root, methods={"oracle": _Oracle()}, splits=["x"])
    with pytest.raises(ValueRangeError):
        evaluate_hpatches(root, methods={"oracle": _Oracle()}, splits=["l"])  # no l_ sequence here


def test_real_methods_on_shifted_sequences(root: Path, tmp_path: Path) -> None:
    res = evaluate_hpatches(
        root,
        methods=["selc", "selc-pyramid", "lk", "orb", "sift"],
        descriptor=FilterBankDescriptor(),
        max_keypoints=25,
        exclude_oversize=True,
        config=MatchConfig(window_size=64),
        descriptor_source="hand-made filter bank",
    )
    assert res["skipped"] == {}
    assert "FilterBankDescriptor (hand-made filter bank)" in res["descriptor"]
    viewpoint = {name: m["splits"]["v"] for name, m in res["methods"].items()}
    # an exact integer shift of a clean photo: LK and SELC place nearly every returned point within 1 px
    assert viewpoint["lk"]["mma"][0] > 0.9
    assert viewpoint["selc"]["mma"][0] > 0.9
    assert viewpoint["selc-pyramid"]["mma"][0] > 0.9
    # descriptor matching returns FAST corners of image k: exact for the correct matches
    assert viewpoint["orb"]["mma"][0] > 0.7
    assert viewpoint["sift"]["mma"][0] > 0.7
    for m in res["methods"].values():
        for s in m["splits"].values():
            assert all(0.0 <= v <= 1.0 for v in s["mma"] + s["recall"])
            assert s["mma"] == sorted(s["mma"])  # non-decreasing in the threshold
    table = hpatches_table(res)
    assert table.splitlines()[0].startswith(
        "| Method | Illumination MMA@1 | MMA@3 | MMA@5 | R@3 | Viewpoint MMA@1"
    )
    assert len(table.splitlines()) == 2 + 5
    png = plot_hpatches(res, tmp_path / "mma.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert save_json(res, tmp_path / "r.json").stat().st_size > 0


def test_synthetic_stand_in_runs(tmp_path: Path) -> None:
    from kornia_selc.data import write_hpatches

    write_hpatches(tmp_path, photos=["chelsea"], image_size=(96, 128), seed=0)
    res = evaluate_hpatches(tmp_path, methods=["lk", "orb"], max_keypoints=30)
    assert res["splits"] == ["i", "v", "l", "all"]
    assert res["protocol"]["num_pairs"] == 15


def test_selc_method_chunks_give_same_result() -> None:
    image = torch.from_numpy(_photo("camera")).float()[None, None] / 255
    moved = torch.roll(image, shifts=(1, 2), dims=(2, 3))
    kps = FastConfig(max_points=30).detect(image[0])[None]
    net = FilterBankDescriptor()
    whole = SELCMethod(net, patch_size=16)(image, moved, kps)
    chunked = SELCMethod(net, patch_size=16, chunk_size=7)(image, moved, kps)
    assert torch.equal(whole["valid"], chunked["valid"])
    ok = whole["valid"]
    assert torch.allclose(whole["keypoints1"][ok], chunked["keypoints1"][ok], atol=1e-5)
    assert torch.isnan(whole["keypoints1"][~ok]).all()
    empty = SELCMethod(net)(image, moved, kps[:, :0])
    assert empty["keypoints1"].shape == (1, 0, 2)


def test_opencv_and_lk_methods_on_identical_images() -> None:
    # ORB drops keypoints within 31 px of the border: a larger image keeps most of them
    image = torch.from_numpy(_photo("astronaut", (240, 320))).float()[None, None] / 255
    kps = FastConfig(max_points=50).detect(image[0])[None]
    for method in (OpenCVDescriptorMethod("orb"), OpenCVDescriptorMethod("sift"), LKMethod()):
        out = method(image, image, kps)
        ok = out["valid"][0]
        assert ok.float().mean() > 0.5, method.label
        assert torch.allclose(out["keypoints1"][0, ok], kps[0, ok], atol=0.05), method.label
    with pytest.raises(ValueRangeError):
        OpenCVDescriptorMethod("brisk")


def test_kornia_features_skipped_when_weights_absent(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))
    assert find_kornia_weights("xfeat", tmp_path) is None
    with pytest.raises(WeightsError, match="xfeat.pt"):
        load_kornia_feature("xfeat", tmp_path)
    methods, skipped = build_methods(["lk", "xfeat", "hardnet"], kornia_weights=tmp_path)
    assert list(methods) == ["lk"]
    assert set(skipped) == {"xfeat", "hardnet"}
    assert "never downloaded" in skipped["xfeat"]


@pytest.mark.parametrize("name", ["xfeat", "hardnet"])
def test_kornia_feature_loads_local_weights(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import kornia.feature

    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))
    torch.manual_seed(0)
    model = kornia.feature.XFeat().net if name == "xfeat" else kornia.feature.HardNet(pretrained=False)
    folder = tmp_path / "weights"
    folder.mkdir()
    torch.save(model.state_dict(), folder / methods_module.KORNIA_FEATURES[name])
    feature = load_kornia_feature(name, folder)
    method = KorniaDescriptorMethod(name, feature, FastConfig(max_points=40))
    image = torch.from_numpy(_photo("astronaut")).float()[None, None] / 255
    kps = FastConfig(max_points=40).detect(image[0])[None]
    out = method(image, image, kps)
    ok = out["valid"][0]
    assert ok.float().mean() > 0.8
    assert torch.allclose(out["keypoints1"][0, ok], kps[0, ok])
    (folder / methods_module.KORNIA_FEATURES[name]).write_bytes(b"not a torch file")
    with pytest.raises(WeightsError, match="does not fit"):
        load_kornia_feature(name, folder)


def test_build_methods_errors_and_default_descriptor(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    with pytest.raises(ValueRangeError):
        build_methods(["nope"])
    with pytest.raises(ValueRangeError):
        build_methods([])
    import kornia_selc.descriptor as descriptor_module

    monkeypatch.setattr(descriptor_module, "default_weights_path", lambda name="selc.pt": tmp_path / name)
    with pytest.raises(WeightsError, match="selc.pt"):
        build_methods(["selc"])
    methods, _ = build_methods(["selc"], descriptor_factory=SELCDescriptor)
    assert isinstance(methods["selc"].descriptor, SELCDescriptor)


def test_selc_methods_take_one_config(root: Path) -> None:
    methods, _ = build_methods(["selc", "selc-pyramid"], descriptor=FilterBankDescriptor(), config="fast")
    assert methods["selc"].config.levels == 1
    assert methods["selc-pyramid"].config.patch_size == (16, 32)
    default, _ = build_methods(["selc-pyramid"], descriptor=FilterBankDescriptor())
    assert default["selc-pyramid"].config.window_size == 256  # the "wide" preset
    res = evaluate_hpatches(root, methods=["selc"], descriptor=FilterBankDescriptor(), max_keypoints=5, config="single")
    assert res["methods"]["selc"]["config"]["levels"] == 1
