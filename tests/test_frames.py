"""The one image adapter and the one atomic-write helper."""

import errno
from pathlib import Path

import cv2
import numpy as np
import pytest
import skimage.data
import torch

from kornia_selc import DTypeError, ShapeError, ValueRangeError
from kornia_selc._io import atomic_write, atomic_write_text, remove_stale_temps
from kornia_selc.frames import Frame, as_image, gray_u8, to_channels

_RGB = np.ascontiguousarray(skimage.data.astronaut()[:64, :80])


def test_one_gray_formula_for_every_kind_of_frame() -> None:
    reference = gray_u8(torch.from_numpy(_RGB).permute(2, 0, 1).float() / 255)[0]
    expected = cv2.cvtColor(_RGB, cv2.COLOR_RGB2GRAY)  # the same BT.601 weights, integer rounding
    assert np.abs(reference.astype(int) - expected.astype(int)).max() <= 1
    np.testing.assert_array_equal(gray_u8(_RGB)[0], reference)
    np.testing.assert_array_equal(gray_u8(_RGB[..., ::-1].copy(), color_order="bgr")[0], reference)
    np.testing.assert_array_equal(gray_u8(_RGB.astype(np.float32) / 255)[0], reference)
    plain = expected.copy()
    assert gray_u8(plain)[0] is not None and np.shares_memory(gray_u8(plain), plain)  # uint8 gray: no copy


def test_numpy_colour_frames_take_the_formula_of_the_float_image_exactly() -> None:
    """The planes are split before converting, which is faster; the values are those of the formula itself:
    kornia's BT.601 gray of the float image, and 8-bit gray as torch rounds it."""
    import kornia.color

    rgb = np.random.default_rng(0).integers(0, 256, (37, 53, 3), dtype=np.uint8)
    rgba = np.concatenate([rgb, np.full((37, 53, 1), 7, np.uint8)], axis=-1)
    float_rgb = torch.from_numpy(rgb).permute(2, 0, 1)[None].float() * np.float32(1 / 255)
    gray = kornia.color.rgb_to_grayscale(float_rgb)
    for frame, order in ((rgb, "rgb"), (np.ascontiguousarray(rgb[..., ::-1]), "bgr"), (rgba, "rgb")):
        image = as_image(frame, color_order=order, channels=1)
        assert torch.equal(image, gray) and image.is_contiguous()
        colour = as_image(frame, color_order=order, channels=3)
        assert torch.equal(colour, float_rgb) and colour.is_contiguous()
        u8 = gray_u8(frame, color_order=order)[0]
        np.testing.assert_array_equal(u8, (gray[0, 0] * 255.0).round().clamp(0, 255).to(torch.uint8).numpy())
    halves = torch.tensor([[[0.5, 1.5, 2.5, 254.5, 255.0, 0.0]]]) / 255.0  # ties round to even, as torch does
    np.testing.assert_array_equal(gray_u8(halves)[0], (halves[0] * 255.0).round().to(torch.uint8).numpy())


def test_colour_order_and_channels() -> None:
    rgb = as_image(_RGB, channels=3)
    bgr = as_image(_RGB[..., ::-1].copy(), color_order="bgr", channels=3)
    torch.testing.assert_close(rgb, bgr)
    assert rgb.shape == (1, 3, 64, 80) and float(rgb.max()) <= 1.0
    swapped = as_image(_RGB[..., ::-1].copy(), color_order="rgb", channels=3)
    assert not torch.allclose(swapped, rgb)  # the order matters
    assert as_image(_RGB, channels=1).shape == (1, 1, 64, 80)
    gray = as_image(cv2.cvtColor(_RGB, cv2.COLOR_RGB2GRAY))
    assert to_channels(gray, 3).shape == (1, 3, 64, 80)
    rgba = np.concatenate([_RGB, np.full((64, 80, 1), 255, np.uint8)], axis=2)
    torch.testing.assert_close(as_image(rgba), rgb)


def test_bad_frames_get_typed_errors() -> None:
    with pytest.raises(ValueRangeError, match=r"frame must hold values in \[0, 1\].*255"):
        as_image(_RGB.astype(np.float32))  # OpenCV's 0..255 float convention
    with pytest.raises(ValueRangeError, match="frame"):
        as_image(torch.full((1, 64, 80), float("nan")))
    with pytest.raises(DTypeError, match="frame"):
        as_image(_RGB.astype(np.int16))
    with pytest.raises(DTypeError, match="frame"):
        as_image([[0.0]])
    with pytest.raises(ShapeError, match="frame"):
        as_image(np.zeros((4, 5, 2), np.uint8))
    with pytest.raises(ShapeError, match="frame"):
        as_image(torch.rand(2, 1, 8, 8))  # one frame, not a batch
    with pytest.raises(ValueRangeError, match="color_order"):
        as_image(_RGB, color_order="rgba")
    frame = Frame.from_input(cv2.cvtColor(_RGB, cv2.COLOR_RGB2GRAY), 1, None, torch.float32)
    assert frame.size == (64, 80) and frame.gray_u8().dtype == np.uint8


def test_atomic_write_keeps_the_old_file_when_the_write_fails(tmp_path: Path) -> None:
    target = tmp_path / "out" / "result.json"
    atomic_write_text(target, "old")

    def full_disk(tmp: Path) -> None:
        tmp.write_text("partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError, match="No space"):
        atomic_write(target, full_disk)
    assert target.read_text() == "old" and sorted(p.name for p in target.parent.iterdir()) == ["result.json"]
    (target.parent / ".result.json.abc.tmp.json").write_text("left by a killed run")
    assert [p.name for p in remove_stale_temps(target)] == [".result.json.abc.tmp.json"]


def test_atomic_write_gives_the_mode_of_a_plain_write(tmp_path: Path) -> None:
    plain, atomic = tmp_path / "plain.txt", tmp_path / "atomic.txt"
    plain.write_text("x")
    atomic_write_text(atomic, "x")
    assert atomic.stat().st_mode == plain.stat().st_mode
    atomic.chmod(0o640)
    atomic_write_text(atomic, "y")  # replacing keeps the file's mode
    assert atomic.stat().st_mode & 0o777 == 0o640
