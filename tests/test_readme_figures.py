"""The README's figures are those of the benchmark results in the repository (``benchmarks/results``)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"


def _readme_line(start: str) -> str:
    text = (ROOT / "README.md").read_text()
    i = text.index(start)
    return " ".join(text[i:].split("\n\n")[0].split("\n- ")[0].split())  # the bullet, on one line


def _numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"\d+\.\d+", text)]


def _load(name: str) -> dict:
    path = RESULTS / name
    if not path.is_file():
        pytest.skip(f"{path} is not in this checkout")
    return json.loads(path.read_text())


def test_pair_figures_match_pretrained_vs_lk() -> None:
    rows = {r["target"].split(":")[0]: r for r in _load("pretrained_vs_lk.json")["targets"] if "recall" in r["target"]}
    want = []
    for split in ("illumination", "viewpoint", "low_quality"):
        want += [round(rows[split]["selc"], 1), round(rows[split]["lk"], 1)]
    assert _numbers(_readme_line("Pairs (held-out")) == want


def test_tracking_figures_match_the_tracking_benchmark() -> None:
    conditions = _load("tracking.json")["conditions"]
    want = []
    for condition in ("clean", "low_quality"):
        ends = [conditions[condition]["truth"]["methods"][m]["metrics"]["end"] for m in ("selc", "lk")]
        want += [round(100 * e["alive"], 1) for e in ends]
    errors = []
    for condition in ("clean", "low_quality"):
        ends = [conditions[condition]["truth"]["methods"][m]["metrics"]["end"] for m in ("selc", "lk")]
        errors += [round(e["median_error"], 2) for e in ends]
    assert _numbers(_readme_line("Tracking (realistic")) == want + errors


def test_drop_in_figures_match_the_optical_flow_benchmark() -> None:
    res = _load("optical_flow.json")
    view, shifts = res["recall@3"]["v"], res["pure_shifts"]
    want = [round(view["calc_optical_flow"], 1), round(view["lk"], 1), round(view["lk-oneway"], 1)]
    want += [round(shifts["selc"]["median_error"], 3), round(shifts["lk"]["median_error"], 3)]
    assert _numbers(_readme_line("`calc_optical_flow` with OpenCV's default")) == want


def test_speed_figures_match_the_tracker_speed_benchmark() -> None:
    res = _load("tracker_speed.json")
    eager = {p: [r for r in res["rows"] if r["preset"] == p and r["backend"] == "eager"] for p in ("default", "fast")}
    want = [round(r["selc_ms"], 1) for r in eager["default"]] + [round(r["lk_ms"], 1) for r in eager["default"]]
    for preset in ("default", "fast"):
        ratios = [r["ratio_selc_over_lk"] for r in eager[preset]]
        want += [round(min(ratios), 1), round(max(ratios), 1)]
    drop_in = list(res["drop_in"].values())
    want += [round(r["drop_in_ms"], 1) for r in drop_in] + [round(r["lk_ms"], 1) for r in drop_in]
    assert _numbers(_readme_line("Speed (500 points")) == want
    assert "SPEED_LINE" not in (ROOT / "README.md").read_text()


def test_real_footage_figures_match_the_real_tracking_benchmark() -> None:
    res = _load("real_tracking.json")["results"]
    want = []
    for key in (
        "carphone_pristine, round trip, clean",
        "bikes_4, round trip, low_quality",
        "bikes_5, round trip, clean",
    ):
        want += [
            round(100 * res[key]["methods"][m]["metrics"][k], 1) for m in ("selc", "lk") for k in ("alive", "recall@3")
        ]
    want += [
        round(100 * res["carphone_distorted vs LK on pristine"]["methods"][m]["metrics"]["recall@3"], 1)
        for m in ("selc", "lk")
    ]
    assert _numbers(_readme_line("Real footage (held-out")) == want
    ahead = sum(
        r["methods"]["selc"]["metrics"]["recall@1"] > r["methods"]["lk"]["metrics"]["recall@1"]
        for k, r in res.items()
        if "round trip" in k
    )
    assert f"recall@1 ahead of LK on {ahead} of {sum('round trip' in k for k in res)} round trips" in _readme_line(
        "Real footage (held-out"
    )


def test_real_speed_figures_match_the_stage_benchmark() -> None:
    rows = _load("tracker_stages_batched_default_onnxruntime_normmap.json")["rows"]
    want = [round(r["ratio_selc_over_lk"], 1) for r in rows] + [round(r["selc_ms"], 1) for r in rows]
    ratios = [r["ratio_selc_over_lk"] for r in rows]
    for rep in ("_rep2", "_rep3"):
        again = _load(f"tracker_stages_batched_default_onnxruntime_normmap{rep}.json")["rows"]
        want += [round(r["ratio_selc_over_lk"], 1) for r in again]
        ratios += [r["ratio_selc_over_lk"] for r in again]
    intro = " ".join((ROOT / "README.md").read_text().split("```")[0].split())
    span = f"takes {round(min(ratios), 1)} to {round(max(ratios), 1)} times the time of an LK front end"
    assert span in intro  # the opening paragraph's range is these runs'
    for preset in ("network", "anchor_refresh"):
        other = _load(f"tracker_stages_batched_{preset}_onnxruntime.json")["rows"]
        want += [round(r["ratio_selc_over_lk"], 1) for r in other]
    assert _numbers(_readme_line("Speed on real footage")) == want


def _r3(results: dict, key: str, method: str) -> float:
    return round(100 * results[key]["methods"][method]["metrics"]["recall@3"], 1)


def test_lk_pass_figures_match_the_presets_and_drift_benchmarks() -> None:
    res = _load("real_tracking_presets.json")["results"]
    keys = [
        "carphone_pristine, round trip, clean",
        "carphone_pristine, round trip, low_quality",
        "bikes_4, round trip, clean",
        "bikes_4, round trip, low_quality",
        "bikes_5, round trip, clean",
        "carphone_distorted vs LK on pristine",
    ]
    methods = ("selc", "selc-network", "selc-lk-first", "lk")
    want = [_r3(res, k, m) for k in keys for m in methods]
    drift = {m: v["summary"]["100"]["mean_error"] for m, v in _load("drift.json")["methods"].items()}
    want += [round(drift[m], 2) for m in methods]
    assert _numbers(_readme_line("The presets on real footage")) == want


def test_preset_speed_figures_match_the_stage_and_loop_benchmarks() -> None:
    rows = _load("tracker_stages_batched_lk_first_onnxruntime.json")["rows"]
    want = [round(r["ratio_selc_over_lk"], 1) for r in rows] + [round(rows[0]["selc_ms"], 1)]
    for rep in ("_rep2", "_rep3"):
        again = _load(f"tracker_stages_batched_lk_first_onnxruntime{rep}.json")["rows"]
        want += [round(r["ratio_selc_over_lk"], 1) for r in again]
    loop = _load("lk_track_loop.json")["rows"]
    plain, hybrid = [r["selc_ratio"] for r in loop], [r["lk_pass_ratio"] for r in loop]
    want += [round(min(plain), 1), round(max(plain), 1), round(min(hybrid), 1), round(max(hybrid), 1)]
    assert _numbers(_readme_line("Speed of the presets on real footage")) == want


def test_busy_machine_figures_match_the_stage_benchmark() -> None:
    want = []
    for preset in ("default", "lk_first"):
        name = f"tracker_stages_batched_{preset}_onnxruntime_busy_threads2"
        for suffix in ("", "_torch2"):
            runs = [_load(name + suffix + rep + ".json")["rows"] for rep in ("", "_rep2", "_rep3")]
            for i in range(len(runs[0])):
                times = [run[i]["selc_ms"] for run in runs]
                want += [round(min(times), 1), round(max(times), 1)]
    assert _numbers(_readme_line("Speed beside other work")) == want


def test_peer_tracking_figures_match_the_peers_benchmark() -> None:
    res = _load("real_tracking_peers.json")["results"]
    carphone, bikes = "carphone_pristine, round trip, clean", "bikes_4, round trip, clean"
    want = [_r3(res, carphone, m) for m in ("selc", "lk", "disk-lightglue", "xfeat-mnn", "xfeat-lighterglue")]
    want += [_r3(res, bikes, m) for m in ("selc", "lk", "xfeat-mnn", "xfeat-lighterglue")]
    assert _numbers(_readme_line("Pretrained peers as trackers")) == want
