"""kornia-selc: self-supervised efficient local correspondence for low-quality images, in PyTorch.

The public names follow kornia's conventions: images ``(B,C,H,W)`` in [0, 1], keypoints ``(B,N,2)`` as
(x, y) pixels, a pure function plus a thin :class:`torch.nn.Module` per operation.
"""

from __future__ import annotations

from . import losses, supervision
from .descriptor import SELCDescriptor, default_weights_path
from .errors import DeviceError, DTypeError, SELCError, ShapeError, ValueRangeError, WeightsError
from .interop import SELCMatcher
from .matching import LocalMatcher, find_peaks, local_match, match_dense, sample_descriptors, similarity_map
from .optical_flow import calc_optical_flow
from .patches import PatchExtractor, antialias_downsample, extract_patches, image_to_patch, patch_to_image
from .refine import SoftArgmaxRefine, quadratic_refine, soft_argmax_refine
from .tracker import SELCTracker, TrackerOutput, TrackStatus

__version__ = "0.1.0.dev0"

__all__ = [
    "DTypeError",
    "DeviceError",
    "LocalMatcher",
    "PatchExtractor",
    "SELCDescriptor",
    "SELCError",
    "SELCMatcher",
    "SELCTracker",
    "ShapeError",
    "SoftArgmaxRefine",
    "TrackStatus",
    "TrackerOutput",
    "ValueRangeError",
    "WeightsError",
    "__version__",
    "antialias_downsample",
    "calc_optical_flow",
    "default_weights_path",
    "extract_patches",
    "find_peaks",
    "image_to_patch",
    "local_match",
    "losses",
    "match_dense",
    "patch_to_image",
    "quadratic_refine",
    "sample_descriptors",
    "similarity_map",
    "soft_argmax_refine",
    "supervision",
]
