"""Label-free supervision: FAST keypoints, bidirectional Lucas-Kanade pseudo ground truth, multi-frame
tracks, and the patch samples the losses of :mod:`kornia_selc.losses` train on (paper Sec. III-A, VI-B).

The pipeline of one training pair is::

    keypoints, _ = detect_fast(image_a)                                  # FAST + NMS, strongest first
    points_b, valid, _ = bidirectional_lk(image_a, image_b, keypoints)   # forward-backward checked LK
    samples = make_pair_samples(image_a, image_b, keypoints[valid], points_b[valid])

and of one training clip::

    tracks = track_sequence(frames)                                      # tracks seen in >= 3 frames
    clips = make_sequence_samples(frames, tracks["positions"], tracks["valid"], num_frames=3)

and the match targets of a learned matcher such as kornia's LightGlue (:func:`lk_match_targets`)::

    targets = lk_match_targets(image0, image1, keypoints0, keypoints1)   # matches0 / matches1, -1 / -2

Detection and tracking run in OpenCV on 8-bit grayscale copies of the images, made by
:func:`kornia_selc.frames.gray_u8`: uint8 gray numpy images as they are, everything else as ITU-R BT.601
luma (:math:`0.299 R + 0.587 G + 0.114 B`, via kornia) times 255, rounded. Their results come back as
tensors on the device and in the dtype of the input tensor (CPU ``float32`` for numpy input). Nothing here
carries a gradient: the supervision is a fixed target. FAST detection lives in :mod:`kornia_selc.detection`
(the tracker uses it too); :func:`detect_fast` and :class:`FastDetector` are re-exported here.
"""

from __future__ import annotations

from ..detection import FastDetector, detect_fast
from .lk import MIN_NCC, BidirectionalLK, LKRunMemo, bidirectional_lk, bidirectional_lk_u8, track_sequence
from .samples import concat_samples, make_pair_samples, make_sequence_samples
from .targets import IGNORE, UNMATCHED, chain_matches, lk_match_targets

__all__ = [
    "IGNORE",
    "MIN_NCC",
    "UNMATCHED",
    "BidirectionalLK",
    "FastDetector",
    "LKRunMemo",
    "bidirectional_lk",
    "bidirectional_lk_u8",
    "chain_matches",
    "concat_samples",
    "detect_fast",
    "lk_match_targets",
    "make_pair_samples",
    "make_sequence_samples",
    "track_sequence",
]
