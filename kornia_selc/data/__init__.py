"""Data for kornia-selc: real dataset layouts and synthetic low-quality pairs and sequences.

- Real datasets, read from their official layouts: :class:`HPatchesDataset`, :class:`EuRoCDataset`,
  :class:`KITTIOdometryDataset`, plus :class:`ImageFolderDataset` and :class:`VideoDataset` for any frames,
  and :class:`ClipDataset` / :func:`iter_clips` for clips of consecutive frames.
- Real footage (:data:`FOOTAGE`: real clips with source, licence and a training / held-out split,
  :func:`read_footage`) and a real video codec for training (:func:`reencode_video`).
- A real pair with truth: :func:`stereo_motorcycle` (scikit-image's rectified stereo pair and its disparity).
- Synthetic data with exact ground truth, made from real photos (scikit-image's bundled photos,
  :data:`TRAIN_PHOTOS` / :data:`EVAL_PHOTOS`, or a folder of your own): :class:`SyntheticPairs` (splits
  :data:`SPLITS`), :class:`SyntheticSequence` / :class:`SyntheticSequences` (a camera moving over a photo),
  :class:`RealisticSequence` / :class:`RealisticSequences` (a hand-held camera, objects moving on their own,
  per-layer motion blur, a real camera's light and noise), round trips (:func:`round_trip_clip`), and
  :func:`write_hpatches`, which writes pairs in the HPatches layout. Both kinds of sequence take the camera
  as ``degrade`` (a preset name or a :class:`SequenceDegradation`).
- The camera effects (blur, noise, JPEG, light changes) and their random compositions:
  :mod:`kornia_selc.data.effects`.

The building blocks live in their submodules: :mod:`~kornia_selc.data.homographies` (random homographies and
trajectories, warping), :mod:`~kornia_selc.data.photos` (photo sets, image files),
:mod:`~kornia_selc.data.views` (rendering views of a photo plane), :mod:`~kornia_selc.data.camera` (the
camera of the synthetic videos), :mod:`~kornia_selc.data.rendered` (the base of the synthetic videos and
their datasets).
"""

from __future__ import annotations

from . import effects, footage
from .camera import SEQUENCE_DEGRADATIONS, SequenceDegradation
from .footage import *  # noqa: F403 - every name of footage.__all__, listed there once
from .homographies import (
    HOMOGRAPHY_PRESETS,
    TRAJECTORY_PRESETS,
    HomographyStrength,
    TrajectoryStrength,
    warp_points,
)
from .hpatches import HPatchesDataset, read_homography, write_hpatches
from .photos import (
    EVAL_PHOTOS,
    PHOTO_NAMES,
    TRAIN_PHOTOS,
    DataFormatError,
    DatasetNotFoundError,
    load_photo,
    load_photo_folder,
    read_image,
)
from .realistic import (
    REALISTIC_PRESETS,
    ForegroundObjects,
    HandheldMotion,
    PointTruth,
    RealisticSequence,
    RealisticSequences,
)
from .round_trip import RoundTrip, round_trip_clip
from .sequences import (
    ClipDataset,
    EuRoCDataset,
    FrameFolderDataset,
    ImageFolderDataset,
    KITTIOdometryDataset,
    VideoDataset,
    iter_clips,
)
from .stereo import StereoPair, stereo_motorcycle
from .synthetic import SPLITS, SyntheticPairs, SyntheticSequence, SyntheticSequences

__all__ = [
    # datasets: synthetic, with exact truth
    "SyntheticPairs",
    "SyntheticSequence",
    "SyntheticSequences",
    "RealisticSequence",
    "RealisticSequences",
    "PointTruth",
    "RoundTrip",
    "round_trip_clip",
    "stereo_motorcycle",
    "StereoPair",
    "warp_points",
    # their settings
    "SPLITS",
    "SequenceDegradation",
    "SEQUENCE_DEGRADATIONS",
    "REALISTIC_PRESETS",
    "HandheldMotion",
    "ForegroundObjects",
    "TrajectoryStrength",
    "TRAJECTORY_PRESETS",
    "HomographyStrength",
    "HOMOGRAPHY_PRESETS",
    # photos
    "TRAIN_PHOTOS",
    "EVAL_PHOTOS",
    "PHOTO_NAMES",
    # datasets and readers on disk
    "HPatchesDataset",
    "write_hpatches",
    "read_homography",
    "EuRoCDataset",
    "KITTIOdometryDataset",
    "ImageFolderDataset",
    "VideoDataset",
    "FrameFolderDataset",
    "ClipDataset",
    "iter_clips",
    "read_image",
    "load_photo",
    "load_photo_folder",
    "DatasetNotFoundError",
    "DataFormatError",
    # real footage
    *footage.__all__,
    # the camera effects
    "effects",
]
