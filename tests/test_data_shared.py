"""The synthetic videos share one base: the same ``degrade`` argument, the same camera, the same clip layout."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import kornia_selc.data as data
from kornia_selc import DTypeError, ValueRangeError
from kornia_selc.data import (
    REALISTIC_PRESETS,
    SEQUENCE_DEGRADATIONS,
    ForegroundObjects,
    RealisticSequence,
    RealisticSequences,
    SequenceDegradation,
    SyntheticSequence,
    SyntheticSequences,
    effects,
)
from kornia_selc.data.camera import SequenceCamera
from kornia_selc.data.common import item_rngs, sequence_seed
from kornia_selc.data.rendered import RenderedSequence, RenderedSequences

SIZE = (40, 56)
NO_OBJECTS = ForegroundObjects(count=(0, 0))
#: A camera whose every range is one value: any generator draws the same camera from it.
FIXED = SequenceDegradation(
    vignetting=(0.3, 0.3), noise_sigma=(0.02, 0.02), photons=(400.0, 400.0), jpeg_quality=(50.0, 50.0)
)


def _synthetic(**kwargs) -> SyntheticSequence:
    return SyntheticSequence("coins", num_frames=4, image_size=SIZE, **kwargs)


def _realistic(**kwargs) -> RealisticSequence:
    return RealisticSequence("coins", num_frames=4, image_size=SIZE, objects=NO_OBJECTS, **kwargs)


KINDS = [pytest.param(_synthetic, id="synthetic"), pytest.param(_realistic, id="realistic")]


def test_both_kinds_share_the_bases() -> None:
    assert issubclass(SyntheticSequence, RenderedSequence) and issubclass(RealisticSequence, RenderedSequence)
    assert issubclass(SyntheticSequences, RenderedSequences) and issubclass(RealisticSequences, RenderedSequences)
    assert SyntheticSequence.kind != RealisticSequence.kind  # one seed, independent scenes


@pytest.mark.parametrize("make", KINDS)
def test_degrade_takes_the_same_values_in_both_kinds(make) -> None:
    presets = make(seed=0).presets
    assert make(degrade=True).degradation == presets["low_quality"]
    assert make(degrade=False).degradation == SEQUENCE_DEGRADATIONS["none"]
    assert make(degrade="low_quality").degradation == presets["low_quality"]
    assert make(degrade=FIXED).degradation is FIXED
    with pytest.raises(ValueRangeError, match="degrade must be one of"):
        make(degrade="bogus")
    with pytest.raises(DTypeError, match="degrade"):
        make(degrade=3.5)
    with pytest.raises(TypeError):
        make(preset="clean")  # one name for the camera: ``degrade``


def test_each_kind_names_its_own_presets() -> None:
    assert _synthetic().presets is SEQUENCE_DEGRADATIONS
    assert _realistic().presets is REALISTIC_PRESETS
    assert _realistic(degrade="clean").degradation == REALISTIC_PRESETS["clean"]
    with pytest.raises(ValueRangeError):
        _synthetic(degrade="clean")  # a name of the realistic camera only


@pytest.mark.parametrize("make", KINDS)
def test_camera_is_drawn_from_the_sequence_seed_and_kind(make) -> None:
    seq = make(seed=5, degrade="low_quality")
    kind = type(seq).kind
    expected = SequenceCamera(seq.degradation, item_rngs(5, kind)[1], 4, SIZE, (5, kind, 2))
    clean = np.random.default_rng(0).random(SIZE, dtype=np.float32)
    for t, visit in ((0, 0), (3, 0), (3, 1)):
        np.testing.assert_array_equal(seq.camera.apply(clean, t, visit), expected.apply(clean, t, visit))
    assert seq.camera.shutter == expected.shutter and seq.camera.jpeg_quality == expected.jpeg_quality


def test_same_degradation_and_seed_give_the_same_camera_in_both_kinds() -> None:
    synthetic, realistic = _synthetic(seed=3, degrade=FIXED), _realistic(seed=3, degrade=FIXED)
    for name in ("shutter", "vignetting", "defocus", "noise_sigma", "photons", "jpeg_quality", "brightness"):
        assert getattr(synthetic.camera, name) == getattr(realistic.camera, name), name
    assert synthetic.camera.vignetting == pytest.approx(0.3) and synthetic.camera.jpeg_quality == pytest.approx(50.0)
    np.testing.assert_array_equal(synthetic.camera.gains, realistic.camera.gains)
    # the noise is each kind's own: one seed, two independent streams
    clean = np.full(SIZE, 0.5, np.float32)
    assert not np.array_equal(synthetic.camera.apply(clean, 1), realistic.camera.apply(clean, 1))


@pytest.mark.parametrize("make", KINDS)
def test_a_preset_name_and_its_degradation_render_the_same_frames(make) -> None:
    presets = make().presets
    by_name = make(seed=2, degrade="low_quality").frames
    by_value = make(seed=2, degrade=presets["low_quality"]).frames
    torch.testing.assert_close(by_name, by_value, rtol=0, atol=0)
    assert float((by_name - make(seed=2, degrade=False).frames).abs().mean()) > 0.01  # the camera does something


@pytest.mark.parametrize("kind", [SyntheticSequences, RealisticSequences], ids=["synthetic", "realistic"])
def test_datasets_cut_their_sequences_the_same_way(kind) -> None:
    photos = ["coins", "gravel"]
    clips = kind(
        num_sequences=3,
        num_frames=6,
        clip_length=2,
        clip_stride=2,
        photos=photos,
        image_size=SIZE,
        seed=9,
        degrade="low_quality",
    )
    assert len(clips) == 9 and clips.clips_per_sequence == 3
    item = clips[7]  # sequence 2, frames 2 .. 3
    assert (item["sequence"], item["start"], item["name"]) == (2, 2, "coins_00002")
    seq = clips.sequence(2)
    assert seq.seed == sequence_seed(9, 2) and seq.degradation == clips.degradation
    torch.testing.assert_close(item["frames"], seq.render(2, 4), rtol=0, atol=0)
    with pytest.raises(ValueRangeError, match="degrade"):
        kind(num_sequences=1, num_frames=2, degrade="bogus")
    with pytest.raises(DTypeError, match="seed"):
        kind(num_sequences=1, num_frames=2, seed="0")


def test_dataset_degradation_is_the_named_preset() -> None:
    assert SyntheticSequences(1, 2, image_size=SIZE, degrade=True).degradation == SEQUENCE_DEGRADATIONS["low_quality"]
    assert RealisticSequences(1, 2, image_size=SIZE, degrade=True).degradation == REALISTIC_PRESETS["low_quality"]
    assert RealisticSequences(1, 2, image_size=SIZE).degradation == REALISTIC_PRESETS["clean"]


def test_the_effects_are_one_submodule() -> None:
    assert data.effects is effects and "effects" in data.__all__
    for name in (
        "motion_blur",
        "defocus_blur",
        "gaussian_noise",
        "jpeg_compress",
        "adjust_brightness",
        "RandomStep",
        "Compose",
        "OneOf",
        "degradation_preset",
    ):
        assert name in effects.__all__ and name not in data.__all__, name
    assert all(callable(getattr(effects, n)) for n in effects.__all__ if n != "DEGRADATION_PRESETS")
    dot = np.zeros((9, 9), np.float32)
    dot[4, 4] = 1.0
    blurred = effects.motion_blur(dot, 5.0, 0.0)  # a horizontal streak: the kernel, centred on the dot
    np.testing.assert_allclose(blurred, effects.motion_blur_kernel(5.0, 0.0), atol=1e-6)
    assert float(blurred[4].sum()) == pytest.approx(1.0) and float(blurred[4, 4]) == pytest.approx(0.190476, abs=1e-5)
