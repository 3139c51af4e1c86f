"""Matching configuration: checked dataclasses with presets, shared by every entry point that matches patches.

:class:`MatchConfig` holds the search levels (:class:`~kornia_selc.pyramid.PyramidConfig`'s fields), the
sub-pixel peak and the acceptance of a match, and nests the final photometric step's settings as a
:class:`PhotometricConfig` (``MatchConfig.photometric``). :func:`~kornia_selc.local_match`,
:class:`~kornia_selc.LocalMatcher`, :class:`~kornia_selc.SELCMatcher`, :func:`~kornia_selc.calc_optical_flow`
and the evaluation take one (or a preset name) plus keyword overrides, merged once by :func:`merge_config`
(LightGlue's ``default_conf`` pattern); :class:`~kornia_selc.tracker.TrackerConfig` extends it with the
tracker's own fields. A nested config is overridden by a dict of its settings (merged into the current one)
or replaced by an instance; on the command line its settings are ``--photometric.window`` and so on. Every
value is checked when the config is made, so a bad one fails at construction with an error naming it.

Example:
    >>> cfg = merge_config(MatchConfig, "fast", min_confidence=0.5, photometric={"min_ncc": 0.7})
    >>> cfg.patch_size, cfg.min_confidence, cfg.photometric.max_shift, cfg.photometric.min_ncc
    ((16, 32), 0.5, 3.0, 0.7)
    >>> merge_config(MatchConfig, None, widow_size=3)
    Traceback (most recent call last):
    ...
    kornia_selc.errors.ValueRangeError: unknown MatchConfig setting(s) 'widow_size'; ...
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any, Callable, ClassVar, Optional, TypeVar, Union, cast

from ._checks import check_choice, check_odd_positive, check_positive, check_range
from .errors import DTypeError, ValueRangeError
from .pyramid import PyramidConfig
from .refine import SUBPIXEL_METHODS

__all__ = [
    "COARSE_MODES",
    "MatchConfig",
    "PhotometricConfig",
    "add_config_arguments",
    "config_from_args",
    "get_setting",
    "merge_config",
    "nest_overrides",
]

#: When the coarse search levels run (:attr:`MatchConfig.coarse`).
COARSE_MODES = ("auto", "always")

_Config = TypeVar("_Config", bound="MatchConfig")
_Settings_T = TypeVar("_Settings_T", bound="_Settings")


class _Settings:
    """What every config dataclass shares: checked :meth:`replace`, nested :meth:`to_dict`, and pointers from
    the names of settings that moved into a nested config (``moved``: old name -> new dotted path)."""

    moved: ClassVar[dict[str, str]] = {}

    def replace(self: _Settings_T, **overrides: Any) -> _Settings_T:
        """A copy with ``overrides`` (checked like the constructor's arguments; a dict for a nested config is
        merged into it, an instance replaces it)."""
        return _merged(type(self), self, overrides)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict, nested configs as nested dicts (e.g. to save with results);
        ``merge_config(type(cfg), None, **cfg.to_dict())`` gives the config back."""
        return {
            f.name: value.to_dict() if isinstance(value, _Settings) else value
            for f in fields(self)  # type: ignore[arg-type]
            if f.init
            for value in (getattr(self, f.name),)
        }

    if not TYPE_CHECKING:  # a pointer for code that reads a moved setting; invisible to the type checker

        def __getattr__(self, name: str) -> Any:
            moved = type(self).moved
            if name in moved:
                raise AttributeError(f"{type(self).__name__}.{name} is now {type(self).__name__}.{moved[name]}")
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")


def _nested(kind: type) -> dict[str, type[_Settings]]:
    """The fields of ``kind`` that hold a nested config: name -> its config class."""
    return {
        f.name: f.default_factory  # type: ignore[misc]
        for f in fields(kind)
        if f.init and isinstance(f.default_factory, type) and issubclass(f.default_factory, _Settings)
    }


def _check_nested(config: object) -> None:
    """Refuse a nested config field that holds something else than its config class (e.g. a dict)."""
    for name, sub in _nested(type(config)).items():
        if not isinstance(getattr(config, name), sub):
            raise DTypeError(
                f"{name} must be a {sub.__name__}, got {type(getattr(config, name)).__name__} (a dict of its "
                f"settings is merged by merge_config, replace and the tracker's keyword arguments)"
            )


@dataclass(frozen=True)
class PhotometricConfig(_Settings):
    """Settings of the final photometric step (:func:`~kornia_selc.photometric.photometric_refine`:
    Gauss-Newton on normalised intensities, which takes the descriptor's few-tenths-of-a-pixel match to
    Lucas-Kanade's precision), nested as :attr:`MatchConfig.photometric`.

    Args:
        window: odd window side; ``None`` switches the step off and keeps the descriptor's position (e.g. to
            train through :func:`~kornia_selc.local_match`: gradients reach the descriptor only through that
            position).
        iterations: Gauss-Newton iterations.
        min_ncc: smallest normalised cross-correlation at which the step is kept.
        max_shift: farthest (pixels) the step may move a match and be kept; it bounds the error of the
            descriptor's position it corrects (a few tenths of a pixel with 32 px fine patches; 16 px patches
            pull a match towards the patch centre by up to about a third of its offset, so the ``"fast"``
            preset allows 3 px).

    Example:
        >>> PhotometricConfig(window=None).replace(max_shift=2.0)
        PhotometricConfig(window=None, iterations=5, min_ncc=0.8, max_shift=2.0)
        >>> PhotometricConfig(window=4)
        Traceback (most recent call last):
        ...
        kornia_selc.errors.ValueRangeError: photometric.window must be odd, got 4
    """

    window: Optional[int] = 13
    iterations: int = 5
    min_ncc: float = 0.8
    max_shift: float = 1.0

    def __post_init__(self) -> None:
        if self.window is not None:
            check_odd_positive(self.window, "photometric.window")
        check_positive(self.iterations, "photometric.iterations", integer=True)
        check_range(self.min_ncc, "photometric.min_ncc", -1.0, 1.0)
        check_positive(self.max_shift, "photometric.max_shift")


@dataclass(frozen=True)
class MatchConfig(PyramidConfig, _Settings):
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
        photometric: the final photometric step (:class:`PhotometricConfig`; ``photometric={"window": None}``
            switches it off).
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
    photometric: PhotometricConfig = field(default_factory=PhotometricConfig)

    #: Named presets: overrides of the defaults (a nested config's as a dict of its settings).
    presets: ClassVar[dict[str, dict[str, Any]]] = {
        "default": {},
        # 16 px fine patches under 32 px coarse ones: about a quarter of the descriptor work per point.
        "fast": {"patch_size": (16, 32), "photometric": {"max_shift": 3.0}},
        # wide search for pairs with large motion (HPatches-style viewpoint changes at 480x640).
        "wide": {"window_size": 256},
        # full resolution only (motion within a few pixels of the initial guesses).
        "single": {"levels": 1},
    }
    moved: ClassVar[dict[str, str]] = {
        f"photometric_{name}": f"photometric.{name}" for name in ("window", "iterations", "min_ncc", "max_shift")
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
        _check_nested(self)  # photometric, and a subclass's nested configs


def _init_names(kind: type) -> list[str]:
    return sorted(f.name for f in fields(kind) if f.init)


def _check_names(kind: type[_Settings], overrides: Mapping[str, Any], prefix: str = "", owner: str = "") -> None:
    """Refuse unknown setting names (``prefix``: the dotted path of a nested config inside ``owner``, the
    outermost config's name); a name that moved into a nested config gets a pointer to its new place."""
    owner = owner or kind.__name__
    known = _init_names(kind)
    unknown = sorted(set(overrides) - set(known))
    moved = [name for name in unknown if name in kind.moved]
    if moved:
        pointers = []
        for name in moved:
            sub, _, leaf = kind.moved[name].partition(".")
            pointers.append(
                f"{prefix}{name!r} is now {prefix}{kind.moved[name]!r} (pass {sub}={{{leaf!r}: ...}}, or "
                f"--{(prefix + kind.moved[name]).replace('_', '-')} on the command line)"
            )
        raise ValueRangeError(f"{owner} setting(s) moved: {'; '.join(pointers)}")
    if unknown:
        where = f"known {prefix[:-1]} settings" if prefix else "known settings"
        raise ValueRangeError(
            f"unknown {owner} setting(s) {', '.join(repr(prefix + u) for u in unknown)}; {where}: {', '.join(known)}"
        )


def _merged(
    kind: type[_Settings_T],
    current: Optional[_Settings_T],
    overrides: Mapping[str, Any],
    prefix: str = "",
    owner: str = "",
) -> _Settings_T:
    """``current`` (or the defaults of ``kind``) with ``overrides``: a dict for a nested config is merged into
    that config, an instance of its class replaces it. A config's names are checked before its values."""
    owner = owner or kind.__name__
    _check_names(kind, overrides, prefix, owner)
    nested = _nested(kind)
    values = {}
    for name, value in overrides.items():
        sub = nested.get(name)
        if sub is not None and isinstance(value, Mapping):
            base = getattr(current, name) if current is not None else sub()
            value = _merged(sub, base, value, f"{prefix}{name}.", owner)
        elif sub is not None and not isinstance(value, sub):
            raise DTypeError(
                f"{prefix}{name} must be a {sub.__name__} or a dict of its settings, got {type(value).__name__}"
            )
        values[name] = value
    if current is None:
        return kind(**values)
    return dataclasses.replace(current, **values) if values else current  # type: ignore[type-var]


#: (config class, preset name) -> that preset's config (see :func:`_preset`)
_PRESETS: dict[tuple[type, str], Any] = {}


def _preset(kind: type[_Config], name: str) -> _Config:
    """The config of preset ``name`` of ``kind``, built and checked once (configs are frozen, so one instance
    serves every call: a video's per-frame calls do not rebuild it)."""
    config = _PRESETS.get((kind, name))
    if config is None:
        config = _PRESETS[(kind, name)] = _merged(kind, None, kind.presets[name])
    return cast(_Config, config)


def merge_config(kind: type[_Config], config: Union[_Config, str, None] = None, /, **overrides: Any) -> _Config:
    """One merge of defaults, a preset or config, and keyword overrides, checked once.

    A preset is built and checked once per config class: without overrides, every call returns that same (frozen)
    instance, so a per-frame call costs a lookup.

    A nested config (:attr:`MatchConfig.photometric`, :attr:`~kornia_selc.tracker.TrackerConfig.acceptance`)
    takes a dict of its settings, merged into the preset's or config's, or an instance, which replaces it.

    Args:
        kind: the config class (:class:`MatchConfig` or a subclass).
        config: ``None`` (the defaults), a preset name of ``kind.presets``, or a ``kind`` instance.
        overrides: field values that replace the config's.

    Raises:
        ValueRangeError: an unknown preset or field name (a nested one is named by its dotted path, e.g.
            ``photometric.windw``), a setting that moved into a nested config (named with its new place), or
            a value out of range.
        DTypeError: ``config`` is of another type, or a nested config's override is neither a dict nor an
            instance of its class.

    Example:
        >>> merge_config(MatchConfig, "fast", photometric={"window": None}).photometric
        PhotometricConfig(window=None, iterations=5, min_ncc=0.8, max_shift=3.0)
        >>> merge_config(MatchConfig, None, photometric_window=None)
        Traceback (most recent call last):
        ...
        kornia_selc.errors.ValueRangeError: MatchConfig setting(s) moved: 'photometric_window' is now ...
    """
    if config is None:
        config = "default"
    if isinstance(config, str):
        check_choice(config, "preset", tuple(kind.presets))
        preset = _preset(kind, config)
        return _merged(kind, preset, overrides) if overrides else preset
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


def _flag(path: str) -> str:
    return "--" + path.replace("_", "-")


class _MovedFlag(argparse.Action):
    """A hidden flag of a setting that moved into a nested config: using it fails with the new flag."""

    def __init__(self, option_strings: list[str], dest: str, new: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs="?", default=argparse.SUPPRESS, help=argparse.SUPPRESS, **kwargs)
        self.new = new

    def __call__(self, parser: argparse.ArgumentParser, namespace: Any, values: Any, option_string: Any = None) -> None:
        parser.error(f"{option_string} is now {self.new}")


def _add_options(
    parser: argparse.ArgumentParser, kind: type[_Settings], defaults: _Settings, path: str, owner: str
) -> None:
    """One argument group of ``kind``'s fields (``--<path><field>``), then one per nested config, recursively."""
    title = f"{owner} settings" if not path else f"{owner}.{path[:-1]} settings ({kind.__name__})"
    group = parser.add_argument_group(f"{title}, default: the preset's value")
    nested = _nested(kind)
    for f in fields(kind):  # type: ignore[arg-type]
        if not f.init or f.name in nested:
            continue
        default = getattr(defaults, f.name)
        parse, metavar = _option_type(f.name, str(f.type), default)
        shown = ",".join(str(v) for v in default) if isinstance(default, tuple) else default
        group.add_argument(
            _flag(path + f.name), dest=_DEST + path + f.name, type=parse, default=argparse.SUPPRESS, metavar=metavar,
            help=f"(default {shown})",
        )  # fmt: skip
    for old, new in kind.moved.items():
        parser.add_argument(_flag(path + old), dest=_MOVED + path + old, action=_MovedFlag, new=_flag(path + new))
    for name, sub in nested.items():
        _add_options(parser, sub, getattr(defaults, name), f"{path}{name}.", owner)


def add_config_arguments(parser: argparse.ArgumentParser, kind: type[MatchConfig], preset: str = "default") -> None:
    """Add ``--preset NAME`` and one ``--<field>`` option per field of ``kind`` (dashes for underscores); a
    nested config's fields are ``--<nested>.<field>`` (e.g. ``--photometric.window``), in a group of their own.

    :func:`config_from_args` builds the config from them; every value is checked by the config itself, so
    the command line and the Python API refuse the same things. ``preset`` is the default of ``--preset``.

    Example:
        >>> parser = argparse.ArgumentParser()
        >>> add_config_arguments(parser, MatchConfig)
        >>> args = parser.parse_args(["--min-confidence", "0.5", "--photometric.window", "none"])
        >>> cfg = config_from_args(MatchConfig, args)
        >>> cfg.min_confidence, cfg.photometric.window
        (0.5, None)
    """
    check_choice(preset, "preset", tuple(kind.presets))
    parser.add_argument(
        "--preset", default=preset, choices=sorted(kind.presets), help=f"{kind.__name__} preset (default: {preset})"
    )
    _add_options(parser, kind, merge_config(kind, preset), "", kind.__name__)


def config_from_args(kind: type[_Config], args: argparse.Namespace) -> _Config:
    """The config of ``--preset`` and the ``--<field>`` / ``--<nested>.<field>`` options that
    :func:`add_config_arguments` added (a nested config's options become a dict merged into the preset's)."""
    dotted = {name: getattr(args, _DEST + name) for name in given_settings(args)}
    return merge_config(kind, getattr(args, "preset", None), **nest_overrides(dotted))


def given_settings(args: argparse.Namespace) -> set[str]:
    """The dotted names of the settings given on the command line (the options of :func:`add_config_arguments`)."""
    return {name[len(_DEST) :] for name in vars(args) if name.startswith(_DEST)}


def nest_overrides(dotted: Mapping[str, Any]) -> dict[str, Any]:
    """Overrides named by dotted paths (``"acceptance.jump_factor"``) as the nested dicts :func:`merge_config`
    takes (e.g. to sweep settings by name).

    Example:
        >>> nest_overrides({"min_confidence": 0.5, "photometric.window": None, "photometric.max_shift": 2.0})
        {'min_confidence': 0.5, 'photometric': {'window': None, 'max_shift': 2.0}}
    """
    overrides: dict[str, Any] = {}
    for name, value in dotted.items():
        *path, leaf = name.split(".")
        node = overrides
        for part in path:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueRangeError(f"{name!r} sets a setting inside {part!r}, which is also given a value")
        node[leaf] = value
    return overrides


def get_setting(config: _Settings, name: str) -> Any:
    """The value of the setting of ``config`` named by its dotted path (``"acceptance.jump_factor"``).

    Example:
        >>> get_setting(MatchConfig(), "photometric.window"), get_setting(MatchConfig(), "min_confidence")
        (13, 0.85)
    """
    value: Any = config
    for depth, part in enumerate(name.split(".")):
        known = _init_names(type(value)) if isinstance(value, _Settings) else []
        if part not in known:
            where = ".".join(name.split(".")[:depth])
            raise ValueRangeError(
                f"{type(config).__name__} has no setting {name!r}; known {where + ' ' if where else ''}settings: "
                f"{', '.join(known)}"
            )
        value = getattr(value, part)
    return value


_DEST = "config__"
_MOVED = "moved__"
