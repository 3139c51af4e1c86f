"""Nested configs: PhotometricConfig in MatchConfig, AcceptanceConfig in TrackerConfig; merge, presets, CLI."""

from __future__ import annotations

import argparse
import json

import pytest
import torch
from _handmade import FilterBankDescriptor

from kornia_selc import SELCTracker
from kornia_selc.cli import main
from kornia_selc.config import (
    MatchConfig,
    PhotometricConfig,
    add_config_arguments,
    config_from_args,
    get_setting,
    merge_config,
    nest_overrides,
)
from kornia_selc.data import SyntheticSequence
from kornia_selc.errors import DTypeError, ValueRangeError
from kornia_selc.pyramid import SearchLevel
from kornia_selc.tracker import AcceptanceConfig, FrameMatches, TrackerConfig, default_acceptance
from kornia_selc.tracker.acceptance import JumpCheck, LocalMotionCheck

_SIZE = (240, 320)


def test_a_dict_merges_into_the_presets_nested_config() -> None:
    cfg = merge_config(TrackerConfig, "fast", acceptance={"jump_factor": 2.0})
    assert cfg.acceptance == AcceptanceConfig(jump_factor=2.0)
    assert cfg.patch_size == (16, 32) and cfg.photometric.max_shift == 3.0  # the rest of the preset stays
    # merging again keeps the earlier nested change; the preset's nested dict is merged into the defaults
    again = cfg.replace(acceptance={"min_agree": 3}, photometric={"min_ncc": 0.5})
    assert (again.acceptance.jump_factor, again.acceptance.min_agree) == (2.0, 3)
    assert again.photometric == PhotometricConfig(min_ncc=0.5, max_shift=3.0)
    paper = merge_config(TrackerConfig, "paper")
    assert (paper.acceptance.anchor, paper.acceptance.geometric_check, paper.coarse) == ("off", None, "always")
    assert merge_config(MatchConfig, "fast").photometric == PhotometricConfig(max_shift=3.0)


def test_an_instance_replaces_the_nested_config() -> None:
    cfg = merge_config(TrackerConfig, "paper", acceptance=AcceptanceConfig(jump_margin=5.0))
    assert cfg.acceptance == AcceptanceConfig(jump_margin=5.0)  # anchor back to "correct": nothing merged
    assert cfg.replace(photometric=PhotometricConfig(window=None)).photometric.max_shift == 1.0
    assert SELCTracker(FilterBankDescriptor(), cfg, max_points=7).config.acceptance.jump_margin == 5.0


def test_nested_config_of_another_type_is_refused() -> None:
    with pytest.raises(DTypeError, match="acceptance must be a AcceptanceConfig or a dict"):
        merge_config(TrackerConfig, None, acceptance=3)
    with pytest.raises(DTypeError, match="photometric must be a PhotometricConfig"):
        merge_config(MatchConfig, None, photometric=AcceptanceConfig())
    with pytest.raises(DTypeError, match="acceptance must be a AcceptanceConfig, got dict"):
        TrackerConfig(acceptance={"jump_factor": 2.0})  # type: ignore[arg-type]
    with pytest.raises(DTypeError, match="photometric must be a PhotometricConfig, got dict"):
        MatchConfig(photometric={"window": 5})  # type: ignore[arg-type]


def test_unknown_nested_setting_is_named_with_its_path() -> None:
    with pytest.raises(ValueRangeError) as err:
        merge_config(TrackerConfig, "fast", acceptance={"jump_factr": 2.0})
    message = str(err.value)
    assert "'acceptance.jump_factr'" in message and "known acceptance settings" in message
    assert "jump_factor" in message and "min_agree" in message
    with pytest.raises(ValueRangeError, match="'photometric.windw'"):
        MatchConfig().replace(photometric={"windw": 5})


@pytest.mark.parametrize("old", sorted(TrackerConfig.moved))
def test_old_flat_name_points_to_the_new_place(old: str) -> None:
    new = TrackerConfig.moved[old]
    value = TrackerConfig().to_dict()[new.split(".")[0]][new.split(".")[1]]
    for make in (
        lambda: merge_config(TrackerConfig, None, **{old: value}),
        lambda: TrackerConfig().replace(**{old: value}),
        lambda: SELCTracker(FilterBankDescriptor(), **{old: value}),
    ):
        with pytest.raises(ValueRangeError, match=f"'{old}' is now '{new}'"):
            make()
    with pytest.raises(AttributeError, match=f"TrackerConfig.{old} is now TrackerConfig.{new}"):
        getattr(TrackerConfig(), old)
    assert get_setting(TrackerConfig(), new) == value


def test_moved_names_cover_every_former_flat_field() -> None:
    assert set(MatchConfig.moved) == {f"photometric_{n}" for n in ("window", "iterations", "min_ncc", "max_shift")}
    acceptance = {"anchor", "anchor_threshold", "anchor_min_similarity", "jump_factor", "jump_margin"}
    acceptance |= {"geometric_check", "geometric_threshold"}
    assert set(TrackerConfig.moved) == set(MatchConfig.moved) | acceptance
    for new in TrackerConfig.moved.values():
        get_setting(TrackerConfig(), new)  # raises when the pointer names no setting


def test_to_dict_nests_and_round_trips() -> None:
    cfg = merge_config(TrackerConfig, "fast", acceptance={"min_agree": 3, "radius": 40.0}, max_points=9)
    d = cfg.to_dict()
    assert d["acceptance"]["min_agree"] == 3 and d["photometric"] == {
        "window": 13,
        "iterations": 5,
        "min_ncc": 0.8,
        "max_shift": 3.0,
    }
    assert merge_config(TrackerConfig, None, **d) == cfg
    assert merge_config(TrackerConfig, None, **json.loads(json.dumps(d))) == cfg.replace(patch_size=[16, 32])
    assert "acceptance" not in MatchConfig().to_dict()


def test_dotted_names_address_nested_settings() -> None:
    overrides = nest_overrides({"acceptance.anchor_min_similarity": 0.95, "min_confidence": 0.7})
    assert overrides == {"acceptance": {"anchor_min_similarity": 0.95}, "min_confidence": 0.7}
    cfg = merge_config(TrackerConfig, None, **overrides)
    assert get_setting(cfg, "acceptance.anchor_min_similarity") == 0.95 and get_setting(cfg, "min_confidence") == 0.7
    with pytest.raises(ValueRangeError, match="no setting 'acceptance.nope'; known acceptance settings"):
        get_setting(cfg, "acceptance.nope")
    with pytest.raises(ValueRangeError, match="no setting 'min_confidence.x'"):
        get_setting(cfg, "min_confidence.x")
    with pytest.raises(ValueRangeError, match="also given a value"):
        nest_overrides({"acceptance": AcceptanceConfig(), "acceptance.jump_factor": 2.0})


# ------------------------------------------------------------------------------------------------ checks


@pytest.mark.parametrize(
    ("name", "value", "error"),
    [
        ("window", 4, ValueRangeError),
        ("window", 0, ValueRangeError),
        ("window", 5.0, DTypeError),
        ("iterations", 0, ValueRangeError),
        ("min_ncc", 1.5, ValueRangeError),
        ("max_shift", 0.0, ValueRangeError),
        ("max_shift", float("nan"), ValueRangeError),
    ],
)
def test_photometric_checks_refuse_bad_values(name: str, value: object, error: type) -> None:
    with pytest.raises(error, match=f"photometric.{name}"):
        PhotometricConfig(**{name: value})
    with pytest.raises(error, match=f"photometric.{name}"):
        merge_config(MatchConfig, "fast", photometric={name: value})


@pytest.mark.parametrize(
    ("name", "value", "error"),
    [
        ("jump_factor", -1.0, ValueRangeError),
        ("jump_margin", 0.0, ValueRangeError),
        ("anchor", "maybe", ValueRangeError),
        ("anchor_threshold", 0.0, ValueRangeError),
        ("anchor_min_similarity", 1.5, ValueRangeError),
        ("anchor_margin", -0.1, ValueRangeError),
        ("anchor_margin", 2.5, ValueRangeError),
        ("geometric_check", "affine", ValueRangeError),
        ("geometric_threshold", 0.0, ValueRangeError),
        ("neighbours", 0, ValueRangeError),
        ("neighbours", 2.5, DTypeError),
        ("min_neighbours", 0, ValueRangeError),
        ("min_neighbours", 9, ValueRangeError),  # more than the 8 neighbours compared: never judged
        ("min_agree", 0, ValueRangeError),
        ("min_agree", 4, ValueRangeError),  # more than the 3 neighbours that make a track judged
        ("min_agree", True, DTypeError),
        ("radius", 0.0, ValueRangeError),
        ("radius", float("inf"), ValueRangeError),
        ("relative", -0.1, ValueRangeError),
        ("adaptive", -1.0, ValueRangeError),
        ("max_growth", 0.5, ValueRangeError),  # the adaptive threshold may only widen
    ],
)
def test_acceptance_checks_refuse_bad_values(name: str, value: object, error: type) -> None:
    with pytest.raises(error, match=f"acceptance.{name}"):
        AcceptanceConfig(**{name: value})
    with pytest.raises(error, match=f"acceptance.{name}"):
        SELCTracker(FilterBankDescriptor(), acceptance={name: value})


def test_acceptance_bounds_follow_each_other() -> None:
    cfg = AcceptanceConfig(neighbours=4, min_neighbours=4, min_agree=4, max_growth=1.0, adaptive=0.0)
    assert (cfg.neighbours, cfg.min_neighbours, cfg.min_agree) == (4, 4, 4)
    with pytest.raises(ValueRangeError, match=r"acceptance.min_neighbours must be in \[1, 2\]"):
        AcceptanceConfig(neighbours=2)


# ------------------------------------------------------------------------------------- command line


def _parse(argv: list[str]) -> TrackerConfig:
    parser = argparse.ArgumentParser()
    add_config_arguments(parser, TrackerConfig)
    return config_from_args(TrackerConfig, parser.parse_args(argv))


def test_command_line_reaches_the_local_motion_check() -> None:
    cfg = _parse(["--preset", "fast", "--acceptance.min-agree", "3", "--photometric.window", "none"])
    assert cfg.photometric == PhotometricConfig(window=None, max_shift=3.0)  # merged into the preset's
    local = default_acceptance(cfg, _SIZE)[-1]
    assert isinstance(local, LocalMotionCheck) and local.min_agree == 3
    cfg = _parse(["--acceptance.geometric-check", "none", "--acceptance.jump-margin", "4.5"])
    parts = default_acceptance(cfg, _SIZE)
    assert [type(p).__name__ for p in parts] == ["JumpCheck", "AnchorCheck"]
    assert isinstance(parts[0], JumpCheck) and parts[0].margin == 4.5
    assert _parse([]) == TrackerConfig()


def test_command_line_refuses_bad_and_moved_flags(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        _parse(["--acceptance.min-agree", "two"])
    assert "expected a whole number, got 'two'" in capsys.readouterr().err
    with pytest.raises(ValueRangeError, match="acceptance.min_agree"):
        _parse(["--acceptance.min-agree", "9"])
    with pytest.raises(SystemExit):
        _parse(["--jump-factor", "2"])
    assert "--jump-factor is now --acceptance.jump-factor" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _parse(["--photometric-window", "5"])
    assert "--photometric-window is now --photometric.window" in capsys.readouterr().err


def test_track_help_groups_the_nested_settings(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["track", "--help"])
    out = capsys.readouterr().out
    top = out.index("TrackerConfig settings")
    photometric = out.index("TrackerConfig.photometric settings (PhotometricConfig)")
    acceptance = out.index("TrackerConfig.acceptance settings (AcceptanceConfig)")
    assert top < out.index("--max-points", top) < photometric < out.index("--photometric.window", top) < acceptance
    assert acceptance < out.index("--acceptance.min-agree", top) and "--jump-factor" not in out


# ------------------------------------------------------------------------------ behaviour of the knobs


def _grid_matches(ok: torch.Tensor | None = None, noise: float = 0.0) -> FrameMatches:
    """A 10x14 grid of tracks: the scene moves by (3, 0), an object in the bottom right corner by (-6, 4),
    and track 40 is a wrong match; ``noise``: pixels of seeded noise on every motion."""
    ys, xs = torch.meshgrid(torch.arange(20.0, 220.0, 20.0), torch.arange(20.0, 300.0, 20.0), indexing="ij")
    prev = torch.stack([xs.flatten(), ys.flatten()], dim=1)
    motion = torch.tensor([3.0, 0.0]).expand_as(prev).clone()
    motion[(prev[:, 0] > 200) & (prev[:, 1] > 120)] = torch.tensor([-6.0, 4.0])
    motion[40] = torch.tensor([3.0, 9.0])
    motion += noise * torch.randn(prev.shape, generator=torch.Generator().manual_seed(0))
    k = prev.shape[0]
    return FrameMatches(
        previous=prev,
        predicted=prev.clone(),
        positions=prev + motion,
        confidence=torch.ones(k),
        ok=torch.ones(k, dtype=torch.bool) if ok is None else ok,
        maps=None,  # type: ignore[arg-type]
        centres=prev.round(),
        anchor=torch.zeros(k, 25),
        level=SearchLevel(32),
        image_size=_SIZE,
        velocity=torch.zeros(k, 2),
    )


def _local(config: TrackerConfig) -> LocalMotionCheck:
    check = default_acceptance(config, _SIZE)[-1]
    assert isinstance(check, LocalMotionCheck)
    return check


def test_local_motion_check_from_the_config_rejects_as_before() -> None:
    check = _local(TrackerConfig())
    knobs = ("neighbours", "min_neighbours", "min_agree", "radius", "relative", "adaptive", "max_growth")
    assert {k: getattr(check, k) for k in knobs} == {
        "neighbours": 8,
        "min_neighbours": 3,
        "min_agree": 2,
        "radius": None,
        "relative": 0.1,
        "adaptive": 3.0,
        "max_growth": 2.0,
    }
    assert check.threshold == 2.0
    assert check(_grid_matches()).nonzero().flatten().tolist() == [40]
    sparse = torch.zeros(140, dtype=torch.bool)
    sparse[[5, 77]] = True  # almost every match failed: no support for the two left
    assert check(_grid_matches(sparse))[[5, 77]].tolist() == [True, True]


def test_local_motion_knobs_reach_the_check() -> None:
    def rejected(**acceptance: object) -> list[int]:
        check = _local(merge_config(TrackerConfig, None, acceptance=acceptance))
        return check(_grid_matches()).nonzero().flatten().tolist()

    assert rejected(radius=10.0) == []  # no neighbour within 10 px: every track isolated, kept
    assert rejected(radius=30.0) == [40]
    assert rejected(relative=1.0) == []  # 9 px off the scene's motion is within 2 + 1.0 * 9.5 px
    assert rejected(geometric_threshold=7.0) == [40] and rejected(geometric_threshold=9.0) == []
    pair = torch.zeros(140, dtype=torch.bool)
    pair[[5, 6]] = True  # two adjacent tracks left, moving alike
    assert _local(TrackerConfig())(_grid_matches(pair))[[5, 6]].tolist() == [True, True]  # 1 of 3 needed
    check = _local(merge_config(TrackerConfig, None, acceptance={"min_neighbours": 1, "min_agree": 1}))
    assert check(_grid_matches(pair))[[5, 6]].tolist() == [False, False]  # judged by each other, and agree

    def threshold(**acceptance: object) -> float:
        matches = _grid_matches(noise=2.0)
        _local(merge_config(TrackerConfig, None, acceptance=acceptance))(matches)
        return float(matches.scores["motion_threshold"][0])

    # on noisy motion the threshold widens to adaptive x the median disagreement, at most max_growth x 2 px
    assert threshold() == 4.0 and threshold(adaptive=0.0) == 2.0 and threshold(max_growth=1.0) == 2.0
    assert 2.0 < threshold(adaptive=2.0) < 4.0 < threshold(max_growth=3.0) < 6.0  # 3 x 1.73 px: 5.19
    # more neighbours to agree with: the object's edge tracks find fewer of their own side
    strict = _local(merge_config(TrackerConfig, None, acceptance={"min_neighbours": 8, "min_agree": 6}))
    assert len(strict(_grid_matches()).nonzero()) > 1 and bool(strict(_grid_matches())[40])


def test_anchor_margin_gates_re_acquisition() -> None:
    seq = SyntheticSequence("astronaut", num_frames=8, seed=3, motion="moderate", degrade="mild")

    def reacquired(**acceptance: object) -> int:
        tracker = SELCTracker(FilterBankDescriptor(), "network", max_points=60, mutual_threshold=0.2, levels=1,
                              acceptance=acceptance)  # fmt: skip
        total = 0
        for frame in seq.frames:
            tracker.update(frame)
            total += tracker.stats["reacquired"]  # one level: every re-acquisition is the anchor's
        return total

    counts = [reacquired(anchor_margin=m) for m in (0.0, 0.3, 2.0)]
    assert counts[0] > reacquired() > counts[1] > counts[2] == 0
    assert reacquired(anchor="off") == 0


def test_a_preset_is_built_once_and_overrides_leave_it_alone() -> None:
    first = merge_config(TrackerConfig, "lk-first")
    assert merge_config(TrackerConfig, "lk-first") is first  # a per-frame call does not rebuild it
    assert first == merge_config(TrackerConfig, None, lk_pass={"refresh": 0})
    changed = merge_config(TrackerConfig, "lk-first", max_points=7, lk_pass={"fb": 0.5})
    assert (changed.max_points, changed.lk_pass.fb, changed.lk_pass.refresh) == (7, 0.5, 0)
    assert merge_config(TrackerConfig, "lk-first") == merge_config(TrackerConfig, None, lk_pass={"refresh": 0})
    assert merge_config(MatchConfig, None) is merge_config(MatchConfig, "default")
    assert merge_config(MatchConfig, None) != merge_config(TrackerConfig, None)  # one per config class
    with pytest.raises(ValueRangeError, match="preset"):
        merge_config(TrackerConfig, "lk_first")
