"""Track keypoints through a synthetic video with SELCTracker and compare with the exact ground truth.

    python examples/track_sequence.py                        # shipped weights
    python examples/track_sequence.py --weights my_selc.pt   # weights from `kornia-selc train`

Writes ``track_sequence.png`` (the tracks drawn on the last frame) and prints the error per frame.
"""

from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np

from kornia_selc import SELCDescriptor, WeightsError
from kornia_selc.data import SyntheticSequence
from kornia_selc.tracker import SELCTracker, TrackStatus
from kornia_selc.visualization import TrackHistory, draw_tracks


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", default=None, help="descriptor weights (default: shipped)")
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--out", default="track_sequence.png")
    args = parser.parse_args()
    try:
        net = SELCDescriptor.from_file(args.weights) if args.weights else SELCDescriptor.from_pretrained()
    except WeightsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1

    # A camera moving over a real photo, with mild blur, noise and JPEG; exact homographies frame 0 -> t.
    seq = SyntheticSequence("chelsea", num_frames=args.frames, image_size=(480, 640), degrade="mild")
    tracker = SELCTracker(net, max_points=300)
    history = TrackHistory()
    births: dict[int, tuple[int, np.ndarray]] = {}
    homographies = seq.homographies.numpy()
    for t, frame in enumerate(seq.frames):
        out = tracker.update(frame)  # (C,H,W) tensor in [0, 1]; numpy uint8 frames work as well
        history.add(out)
        errors = []
        for i, p, s in zip(out.ids.tolist(), out.positions.numpy(), out.status.tolist()):
            if s == TrackStatus.NEW:
                births[i] = (t, p.astype(np.float64))
            elif s == TrackStatus.TRACKED:  # truth: the homography from the birth frame to frame t
                t0, p0 = births[i]
                q = homographies[t] @ np.linalg.inv(homographies[t0]) @ np.array([p0[0], p0[1], 1.0])
                errors.append(np.hypot(q[0] / q[2] - p[0], q[1] / q[2] - p[1]))
        if errors:
            e = np.asarray(errors)
            print(
                f"frame {t:3d}: {len(e)} tracked, {int(out.new.sum())} new, {int(out.lost.sum())} lost, "
                f"mean error {e.mean():.2f} px, within 1 px {np.mean(e <= 1):.1%}"
            )
    cv2.imwrite(args.out, draw_tracks(seq.frames[-1], out, history, tail=args.frames))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
