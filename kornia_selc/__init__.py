"""kornia-selc: self-supervised efficient local correspondence for low-quality images, in PyTorch.

The public names follow kornia's conventions: images ``(B,C,H,W)`` in [0, 1], keypoints ``(B,N,2)`` as
(x, y) pixels, a pure function plus a thin :class:`torch.nn.Module` per operation.
"""

from __future__ import annotations

# _startup first: a Ctrl-C while the command line imports torch (seconds) exits with one line, no traceback
from . import _startup, losses, supervision  # noqa: F401
from ._checks import checks, checks_enabled
from .backends import BackendUnavailableError, DenseDescriptor, make_backend
from .config import MatchConfig, PhotometricConfig
from .descriptor import SELCDescriptor, default_weights_path
from .errors import DeviceError, DTypeError, SELCError, ShapeError, ValueRangeError, WeightsError
from .interop import SELCMatcher
from .maps import DenseMaps, DescriptorMaps, MultiScaleMaps
from .matching import LocalMatcher, find_peaks, local_match, match_dense, sample_descriptors, similarity_map
from .optical_flow import calc_optical_flow
from .patches import PatchExtractor, antialias_downsample, extract_patches, image_to_patch, patch_to_image
from .pyramid import PyramidConfig, SearchLevel, SearchPyramid, build_pyramid
from .refine import SoftArgmaxRefine, quadratic_refine, refine_peaks, soft_argmax_refine
from .refiner import SELCRefiner, refine_matches
from .tracker import AcceptanceConfig, LKPassConfig, LossReason, SELCTracker, TrackerConfig, TrackerOutput, TrackStatus

__version__ = "0.1.0.dev0"

__all__ = [
    "AcceptanceConfig",
    "LKPassConfig",
    "BackendUnavailableError",
    "DTypeError",
    "DenseDescriptor",
    "DenseMaps",
    "DescriptorMaps",
    "DeviceError",
    "LocalMatcher",
    "LossReason",
    "MatchConfig",
    "MultiScaleMaps",
    "PatchExtractor",
    "PhotometricConfig",
    "PyramidConfig",
    "SELCDescriptor",
    "SELCError",
    "SELCMatcher",
    "SELCRefiner",
    "SELCTracker",
    "SearchLevel",
    "SearchPyramid",
    "ShapeError",
    "SoftArgmaxRefine",
    "TrackStatus",
    "TrackerConfig",
    "TrackerOutput",
    "ValueRangeError",
    "WeightsError",
    "__version__",
    "antialias_downsample",
    "build_pyramid",
    "calc_optical_flow",
    "checks",
    "checks_enabled",
    "default_weights_path",
    "extract_patches",
    "find_peaks",
    "image_to_patch",
    "local_match",
    "losses",
    "make_backend",
    "match_dense",
    "patch_to_image",
    "quadratic_refine",
    "refine_matches",
    "refine_peaks",
    "sample_descriptors",
    "similarity_map",
    "soft_argmax_refine",
    "supervision",
]
