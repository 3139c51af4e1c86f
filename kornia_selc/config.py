"""Matching configuration: one dataclass with presets, shared by every entry point that matches patches.

:class:`MatchConfig` holds the search levels (:class:`~kornia_selc.pyramid.PyramidConfig`'s fields), the
sub-pixel peak and the acceptance of a match. :func:`~kornia_selc.local_match`,
:class:`~kornia_selc.LocalMatcher`, :class:`~kornia_selc.SELCMatcher`, :func:`~kornia_selc.calc_optical_flow`
and the evaluation take one (or a preset name) plus keyword overrides, merged once by :func:`merge_config`
(LightGlue's ``default_conf`` pattern); :class:`~kornia_selc.tracker.TrackerConfig` extends it with the
tracker's own fields. Every value is checked when the config is made, so a bad one fails at construction
with an error naming it.

Example:
    >>> cfg = merge_config(MatchConfig, "fast", min_confidence=0.5)
    >>> cfg.patch_size, cfg.min_confidence
    ((16, 32), 0.5)
    >>> merge_config(MatchConfig, None, widow_size=3)
    Traceback (most recent call last):
    ...
    kornia_selc.errors.ValueRangeError: unknown MatchConfig setting(s) 'widow_size'; ...
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass, fields
from typing import Any, Callable, ClassVar, Optional, TypeVar, Union

from ._checks import check_choice, check_odd_positive, check_positive, check_range
from .errors import DTypeError, ValueRangeError
from .pyramid import PyramidConfig
from .refine import SUBPIXEL_METHODS

__all__ = ["COARSE_MODES", "MatchConfig", "add_config_arguments", "config_from_args", "merge_config"]

#: When the coarse search levels run (:attr:`MatchConfig.coarse`).
COARSE_MODES = ("auto", "always")

_Config = TypeVar("_Config", bound="MatchConfig")


@dataclass(frozen=True)
class MatchConfig(PyramidConfig):
    """Settings of local matching (see the module docstring). Field names are keyword arguments everywhere.

    The search-level fields are :class:`~kornia_selc.pyramid.PyramidConfig`'s (a ``MatchConfig`` is one):
    ``patch_size`` (fine side, or ``(fine, coarse)``, e.g. ``(16, 32)``), ``levels`` (``1`` matches at full
    resolution only), ``window_size`` (coarsest window in image pixels; ``None`` chooses it from the image
    size), ``margin`` (patch border where a peak is not trusted), ``antialias`` and ``padding_mode``.

    Args:
        coarse: ``"always"``: every point runs every level, coarse to fine (the paper's scheme, Sec. III-C);
            ``"auto"``: the fine level matches around the initial guesses first and the coarse levels run only
            for the points whose fine match fails the acceptance below. ``"auto"`` costs about one fine patch
            per point when the guesses are good (the tracker's motion prediction, whose default it is); when the
            true motion exceeds the fine level's reach, a wrong fine match can pass the checks
            (``benchmarks/pretrained_vs_lk.py``: viewpoint MMA@3 68 % with ``"always"``, 48 % with ``"auto"``).
        subpixel: sub-pixel peak, ``"soft"`` (windowed soft-argmax, differentiable) or ``"quadratic"``
            (parabola fit, :func:`~kornia_selc.quadratic_refine`).
        temperature: soft-argmax temperature.
        refine_window: soft-argmax window (odd), ``None`` for the whole map.
        nms_radius: neighbourhood excluded around the peak before the second peak is taken.
        iterations: fine-level passes; each later one re-centres the target patch on the last estimate.
        mutual_check: match back from the target into the source patch.
        mutual_threshold: largest back-match error in image pixels of an accepted match.
        min_confidence: smallest peak similarity of an accepted match (similarities lie in [-1, 1]). The
            defaults of these two maximise the F1 score of right against wrong matches on held-out pairs
            (``benchmarks/calibrate.py``, which prints the curves for other weights or footage).
        min_texture: smallest standard deviation of the intensities (images in [0, 1]) of the keypoint's fine
            patch and of the target patch of an accepted match (:func:`~kornia_selc.patches.patch_texture`):
            a flat patch (sky, a wall, a black or saturated frame) matches anywhere with a high similarity.
        photometric_window: odd window side of the final photometric step
            (:func:`~kornia_selc.photometric.photometric_refine`: Gauss-Newton on normalised intensities, which
            takes the descriptor's few-tenths-of-a-pixel match to Lucas-Kanade's precision); ``None`` keeps the
            descriptor's position (e.g. to train through :func:`~kornia_selc.local_match`: gradients reach the
            descriptor only through that position).
        photometric_iterations: Gauss-Newton iterations of the photometric step.
        photometric_min_ncc: smallest normalised cross-correlation at which the photometric step is kept.
        photometric_max_shift: farthest (pixels) the photometric step may move a match and be kept; it
            bounds the error of the descriptor's position it corrects (a few tenths of a pixel with 32 px fine
            patches; 16 px patches pull a match towards the patch centre by up to about a third of its offset,
            so the ``"fast"`` preset allows 3 px).
    """

    coarse: str = "always"
    subpixel: str = "soft"
    temperature: float = 0.02
    refine_window: Optional[int] = 5
    nms_radius: int = 2
    iterations: int = 1
    mutual_check: bool = True
    mutual_threshold: float = 3.0
    min_confidence: float = 0.85
    min_texture: float = 0.01
    photometric_window: Optional[int] = 13
    photometric_iterations: int = 5
    photometric_min_ncc: float = 0.8
    photometric_max_shift: float = 1.0

    #: Named presets: overrides of the defaults.
    presets: ClassVar[dict[str, dict[str, Any]]] = {
        "default": {},
        # 16 px fine patches under 32 px coarse ones: about a quarter of the descriptor work per point.
        "fast": {"patch_size": (16, 32), "photometric_max_shift": 3.0},
        # wide search for pairs with large motion (HPatches-style viewpoint changes at 480x640).
        "wide": {"window_size": 256},
        # full resolution only (motion within a few pixels of the initial guesses).
        "single": {"levels": 1},
    }

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("antialias", "mutual_check"):
            if not isinstance(getattr(self, name), bool):
                raise DTypeError(f"{name} must be True or False, got {getattr(self, name)!r}")
        check_choice(self.coarse, "coarse", COARSE_MODES)
        check_choice(self.subpixel, "subpixel", SUBPIXEL_METHODS)
        check_positive(self.temperature, "temperature")
        if self.refine_window is not None:
            check_odd_positive(self.refine_window, "refine_window")
        check_positive(self.nms_radius, "nms_radius", integer=True, allow_zero=True)
        check_positive(self.iterations, "iterations", integer=True)
        check_positive(self.mutual_threshold, "mutual_threshold")
        check_range(self.min_confidence, "min_confidence", -1.0, 1.0)
        check_positive(self.min_texture, "min_texture", allow_zero=True)
        if self.photometric_window is not None:
            check_odd_positive(self.photometric_window, "photometric_window")
        check_positive(self.photometric_iterations, "photometric_iterations", integer=True)
        check_range(self.photometric_min_ncc, "photometric_min_ncc", -1.0, 1.0)
        check_positive(self.photometric_max_shift, "photometric_max_shift")

    def replace(self: _Config, **overrides: Any) -> _Config:
        """A copy with ``overrides`` (checked like the constructor's arguments)."""
        _check_names(type(self), overrides)
        return dataclasses.replace(self, **overrides)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (e.g. to save with results)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.init}


def _check_names(kind: type, overrides: dict[str, Any]) -> None:
    known = {f.name for f in fields(kind) if f.init}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueRangeError(
            f"unknown {kind.__name__} setting(s) {', '.join(repr(u) for u in unknown)}; "
            f"known settings: {', '.join(sorted(known))}"
        )


def merge_config(kind: type[_Config], config: Union[_Config, str, None] = None, /, **overrides: Any) -> _Config:
    """One merge of defaults, a preset or config, and keyword overrides, checked once.

    Args:
        kind: the config class (:class:`MatchConfig` or a subclass).
        config: ``None`` (the defaults), a preset name of ``kind.presets``, or a ``kind`` instance.
        overrides: field values that replace the config's.

    Raises:
        ValueRangeError: an unknown preset or field name, or a value out of range.
        DTypeError: ``config`` is of another type.
    """
    if config is None:
        config = "default"
    if isinstance(config, str):
        check_choice(config, "preset", tuple(kind.presets))
        _check_names(kind, overrides)
        return kind(**{**kind.presets[config], **overrides})
    if not isinstance(config, kind):
        raise DTypeError(f"config must be a {kind.__name__}, a preset name or None, got {type(config).__name__}")
    return config.replace(**overrides) if overrides else config


def _parse_patch_size(text: str) -> Union[int, tuple[int, int]]:
    parts = [p.strip() for p in text.split(",")]
    values = tuple(int(p) for p in parts)
    if len(values) == 1:
        return values[0]
    if len(values) == 2:
        return values
    raise ValueError(text)


def _parse_bool(text: str) -> bool:
    lowered = text.strip().lower()
    if lowered in ("1", "true", "yes", "on"):
        return True
    if lowered in ("0", "false", "no", "off"):
        return False
    raise ValueError(text)


def _option_type(name: str, annotation: str, default: Any) -> tuple[Callable[[str], Any], str]:
    """An argparse type for a config field (from its annotation) and the metavar it shows."""
    if name == "patch_size":
        base: Callable[[str], Any] = _parse_patch_size
        metavar, expected = "P|FINE,COARSE", "a patch side or FINE,COARSE (e.g. 16,32)"
    elif isinstance(default, bool):
        base, metavar, expected = _parse_bool, "true/false", "true or false"
    elif "int" in annotation:
        base, metavar, expected = int, "INT", "a whole number"
    elif "float" in annotation:
        base, metavar, expected = float, "FLOAT", "a number"
    else:
        base, metavar, expected = str, "TEXT", "text"
    optional = annotation.startswith("Optional")
    if optional:
        metavar, expected = metavar + "|none", expected + " or none"

    def parse(text: str) -> Any:
        if optional and text.strip().lower() == "none":
            return None
        try:
            return base(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None

    return parse, metavar


def add_config_arguments(parser: argparse.ArgumentParser, kind: type[MatchConfig], preset: str = "default") -> None:
    """Add ``--preset NAME`` and one ``--<field>`` option per field of ``kind`` (dashes for underscores).

    :func:`config_from_args` builds the config from them; every value is checked by the config itself, so
    the command line and the Python API refuse the same things. ``preset`` is the default of ``--preset``.
    """
    check_choice(preset, "preset", tuple(kind.presets))
    parser.add_argument(
        "--preset", default=preset, choices=sorted(kind.presets), help=f"{kind.__name__} preset (default: {preset})"
    )
    group = parser.add_argument_group(f"{kind.__name__} settings (default: the preset's value)")
    defaults = merge_config(kind, preset)
    for f in fields(kind):
        if not f.init:
            continue
        default = getattr(defaults, f.name)
        parse, metavar = _option_type(f.name, str(f.type), default)
        shown = ",".join(str(v) for v in default) if isinstance(default, tuple) else default
        group.add_argument(
            "--" + f.name.replace("_", "-"),
            dest=_DEST + f.name,
            type=parse,
            default=None,
            metavar=metavar,
            help=f"(default {shown})",
        )


def config_from_args(kind: type[_Config], args: argparse.Namespace) -> _Config:
    """The config of ``--preset`` and the ``--<field>`` options that :func:`add_config_arguments` added."""
    overrides = {}
    for name, value in vars(args).items():
        if name.startswith(_DEST) and value is not None:
            overrides[name[len(_DEST) :]] = value
    return merge_config(kind, getattr(args, "preset", None), **overrides)


_DEST = "config__"
