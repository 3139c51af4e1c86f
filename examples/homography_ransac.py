"""Estimate a homography with kornia's RANSAC from SELCMatcher matches, on a photo pair with a known warp.

    python examples/homography_ransac.py                        # shipped weights
    python examples/homography_ransac.py --weights my_selc.pt   # weights from `kornia-selc train`

The pair is scikit-image's ``camera`` photo and the same photo warped by a known homography (a small
rotation, zoom, shift and perspective, the kind of motion between two video frames); the example prints the
number of matches and inliers and how far the estimated homography moves the image corners from the truth.
"""

from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np
import skimage.data
import torch
from kornia.geometry.ransac import RANSAC

from kornia_selc import SELCDescriptor, WeightsError
from kornia_selc.interop import SELCMatcher


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", default=None, help="descriptor weights (default: shipped)")
    parser.add_argument("--out", default="homography_ransac.png", help="image of the inlier matches")
    args = parser.parse_args()
    try:
        net = SELCDescriptor.from_file(args.weights) if args.weights else SELCDescriptor.from_pretrained()
    except WeightsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1

    photo = skimage.data.camera()  # 512x512 uint8
    h, w = photo.shape
    rotation = cv2.getRotationMatrix2D((w / 2, h / 2), 3.0, 1.03)  # 3 degrees, 3 % zoom
    truth = np.eye(3)
    truth[:2] = rotation
    truth[:2, 2] += (7.0, -5.0)
    truth[2, :2] = (2e-5, -1e-5)  # a little perspective
    warped = cv2.warpPerspective(photo, truth, (w, h), flags=cv2.INTER_LINEAR)

    to_tensor = lambda a: torch.from_numpy(a).float()[None, None] / 255.0  # noqa: E731
    matcher = SELCMatcher(net, max_keypoints=500)
    with torch.inference_mode():
        out = matcher({"image0": to_tensor(photo), "image1": to_tensor(warped)})
    kp0, kp1 = out["keypoints0"], out["keypoints1"]
    print(f"{kp0.shape[0]} matches (keys: {', '.join(sorted(out))})")

    model, inliers = RANSAC("homography", inl_th=1.0, seed=0)(kp0, kp1)
    model = model.double().numpy()
    model = model / model[2, 2]
    corners = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], np.float64)
    a, b = corners @ model.T, corners @ truth.T
    corner_error = np.linalg.norm(a[:, :2] / a[:, 2:] - b[:, :2] / b[:, 2:], axis=1)
    print(
        f"{int(inliers.sum())} RANSAC inliers; corner error of the estimated homography: "
        f"mean {corner_error.mean():.2f} px, max {corner_error.max():.2f} px"
    )

    canvas = np.concatenate(
        [cv2.cvtColor(photo, cv2.COLOR_GRAY2BGR), cv2.cvtColor(warped, cv2.COLOR_GRAY2BGR)], 1
    )
    for (x0, y0), (x1, y1) in zip(kp0[inliers].tolist(), kp1[inliers].tolist()):
        cv2.line(canvas, (round(x0), round(y0)), (round(x1) + w, round(y1)), (0, 200, 0), 1, cv2.LINE_AA)
    cv2.imwrite(args.out, canvas)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
