"""``kornia-selc eval hpatches``, ``eval drift`` and ``bench`` end to end on tiny inputs."""

import json
from pathlib import Path

import pytest

from kornia_selc.cli import main


@pytest.fixture(scope="module")
def hpatches_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from kornia_selc.data import write_hpatches

    root = tmp_path_factory.mktemp("hp")
    write_hpatches(root, photos=["coins"], splits=["illumination", "viewpoint"], image_size=(96, 128))
    return root


def test_eval_hpatches_command(hpatches_root: Path, weights: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    rc = main(
        [
            "eval",
            "hpatches",
            str(hpatches_root),
            "--methods",
            "selc,lk,orb,xfeat",
            "--weights",
            str(weights),
            "--max-keypoints",
            "15",
            "--kornia-weights",
            str(tmp_path),
            "--patch-size",
            "16,32",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert rc == 0
    printed = capsys.readouterr().out
    assert "| Method | Illumination MMA@1" in printed
    assert f"weights {weights}" in printed
    results = json.loads((out / "hpatches.json").read_text())
    assert list(results["methods"]) == ["selc", "lk", "orb"]
    assert results["methods"]["selc"]["config"]["patch_size"] == [16, 32]  # --patch-size over the "wide" preset
    assert results["methods"]["selc"]["config"]["window_size"] == 256
    assert len(results["methods"]["lk"]["splits"]["v"]["mma"]) == 10
    assert len(results["methods"]["lk"]["splits"]["v"]["recall"]) == 10
    if "xfeat" in results["skipped"]:  # no local weights: reported, not downloaded
        assert "skipped xfeat" in printed
    assert (out / "hpatches.md").read_text().count("\n| FAST + ") == 3
    assert (out / "hpatches_mma.png").read_bytes()[:4] == b"\x89PNG"


def test_eval_reports_missing_weights(hpatches_root: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    import kornia_selc.descriptor as descriptor_module

    monkeypatch.setattr(descriptor_module, "default_weights_path", lambda name="selc.pt": tmp_path / name)
    rc = main(
        ["eval", "hpatches", str(hpatches_root), "--methods", "selc", "--out", str(tmp_path), "--quiet"]
    )
    err = capsys.readouterr().err
    assert rc == 1
    assert "selc.pt" in err and "--weights PATH" in err
    rc = main(["eval", "hpatches", str(hpatches_root), "--weights", str(tmp_path / "nope.pt"), "--quiet"])
    assert rc == 1
    assert "nope.pt" in capsys.readouterr().err
    rc = main(["eval", "hpatches", str(tmp_path / "missing"), "--methods", "lk", "--quiet"])
    assert rc == 1
    assert "missing" in capsys.readouterr().err


def test_eval_drift_command(weights: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "drift"
    rc = main(
        [
            "eval",
            "drift",
            "--methods",
            "selc,selc-noanchor,lk",
            "--photos",
            "camera",
            "--frames",
            "12",
            "--max-points",
            "20",
            "--image-size",
            "96",
            "128",
            "--summary-frames",
            "10",
            "--weights",
            str(weights),
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert rc == 0
    assert "err@10 (px)" in capsys.readouterr().out
    results = json.loads((out / "drift.json").read_text())
    assert set(results["methods"]) == {"selc", "selc-noanchor", "lk"}
    assert len(results["methods"]["lk"]["per_frame"]["mean_error"]) == 12
    assert (out / "drift.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "drift.md").is_file()


def test_bench_quick_command(tmp_path: Path, capsys) -> None:
    out = tmp_path / "bench"
    rc = main(["bench", "--quick", "--random-init", "--out", str(out), "--quiet"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "torch threads" in printed and "OpenCV threads" in printed
    assert "XFeat (random init, cost only)" in printed
    results = json.loads((out / "bench.json").read_text())
    assert results["resolutions"] == ["480p"]
    assert results["settings"]["num_keypoints"] == 32
    assert results["descriptor"].startswith("SELCDescriptor (random init, untrained)")
    assert set(results["methods"]) == {"selc-single", "selc-pyramid", "lk", "lk-bidirectional", "xfeat"}
    # what detectAndCompute uses (the paper's 0.658M); kornia's module also holds XFeat*'s fine matcher
    assert results["methods"]["xfeat"]["params"] == 657910
    assert (out / "bench.md").is_file()
