"""Synthetic low-quality data with exact ground truth, from scikit-image's bundled photos.

Run: ``python examples/synthetic_data.py`` (add ``--hpatches DIR`` to also write an HPatches-layout stand-in,
``--timing`` to measure generation speed at 240x320 and 480x640).

1. Pairs of the three splits, streamed by a DataLoader with worker processes, checked against the truth.
2. A 120-frame sequence whose camera moves smoothly; the ground truth of a grid of points of frame 0.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from torch.utils.data import DataLoader

from kornia_selc.data import SPLITS, HPatchesDataset, SyntheticPairs, SyntheticSequence, warp_points, write_hpatches
from kornia_selc.data.homographies import warp_image


def pairs_demo(workers: int) -> None:
    for split in SPLITS:
        pairs = SyntheticPairs(split, photos="eval", num_pairs=16, seed=0)
        loader = DataLoader(pairs, batch_size=8, num_workers=workers)
        batch = next(iter(loader))
        # the ground truth: warping clean image0 by the homography gives clean image1 on the overlap
        clean = SyntheticPairs(split, photos="eval", num_pairs=16, seed=0, degrade=False).sample(0)
        warped = warp_image(clean["clean0"], clean["homography"])
        inside = warp_image(np.ones_like(clean["clean0"]), clean["homography"], interpolation="nearest") > 0.5
        error = np.abs(warped - clean["clean1"])[inside].mean()
        centre = warp_points(torch.tensor([[160.0, 120.0]]), batch["homography"][0])[0].tolist()
        print(
            f"{split:>12}: image0 {tuple(batch['image0'].shape)}, names {batch['name'][:2]}, "
            f"centre -> ({centre[0]:.1f}, {centre[1]:.1f}), clean warp error {error:.4f}"
        )


def sequence_demo() -> None:
    seq = SyntheticSequence("chelsea", num_frames=120, seed=1, motion="moderate", degrade="low_quality")
    ys, xs = torch.meshgrid(torch.linspace(0, 239, 7), torch.linspace(0, 319, 9), indexing="ij")
    points0 = torch.stack([xs, ys], dim=-1).reshape(-1, 2)
    positions, visible = seq.ground_truth(points0)
    speed = (positions[1:] - positions[:-1]).norm(dim=-1).mean()
    print(
        f"sequence '{seq.name}': frames {tuple(seq.frames.shape)}, mean motion {speed:.2f} px/frame, "
        f"points still visible at the last frame {int(visible[-1].sum())}/{len(points0)}"
    )


def timing() -> None:
    torch.set_num_threads(1)
    for size in ((240, 320), (480, 640)):
        for split in SPLITS:
            pairs = SyntheticPairs(split, num_pairs=40, image_size=size, seed=2)
            for i in range(len(pairs.photo_names)):  # warm the photo cache
                pairs[i]
            start = time.perf_counter()
            for i in range(len(pairs)):
                pairs[i]
            ms = (time.perf_counter() - start) / len(pairs) * 1e3
            print(f"{size[0]}x{size[1]} {split:>12}: {ms:.1f} ms per pair")
        for degrade in ("none", "low_quality"):
            seq = SyntheticSequence("astronaut", num_frames=60, image_size=size, seed=2, degrade=degrade)
            start = time.perf_counter()
            seq.render()
            ms = (time.perf_counter() - start) / 60 * 1e3
            print(f"{size[0]}x{size[1]} sequence ({degrade}): {ms:.1f} ms per frame")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workers", type=int, default=2, help="DataLoader worker processes (default 2)")
    parser.add_argument("--hpatches", metavar="DIR", help="write an HPatches-layout stand-in into DIR")
    parser.add_argument("--timing", action="store_true", help="measure ms per pair / per frame")
    args = parser.parse_args()
    pairs_demo(args.workers)
    sequence_demo()
    if args.hpatches:
        folders = write_hpatches(args.hpatches, overwrite=True)
        data = HPatchesDataset(args.hpatches)
        print(f"wrote {len(folders)} sequences to {args.hpatches}; HPatchesDataset reads {len(data)}")
    if args.timing:
        timing()


if __name__ == "__main__":
    main()
