"""Write the example pictures of the data page into ``docs/_static/data/``.

Run from the repository root: ``python docs/make_data_figures.py``. Every picture is fixed by its seed, so a
rerun writes the same files. The PNGs are palette-quantised to stay small.
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from PIL import Image  # noqa: E402

from kornia_selc._io import atomic_write  # noqa: E402
from kornia_selc.data import (  # noqa: E402
    RealisticSequence,
    SyntheticPairs,
    SyntheticSequence,
    load_photo,
    stereo_motorcycle,
    warp_points,
)
from kornia_selc.data.effects import (  # noqa: E402
    adjust_gamma,
    defocus_blur,
    jpeg_compress,
    low_light,
    motion_blur,
    sensor_noise,
    uneven_shading,
    vignetting,
)

OUT = Path(__file__).resolve().parent / "_static" / "data"
COLORS = plt.get_cmap("tab10")(np.arange(10))[:, :3]


def _save(fig: plt.Figure, path: Path, colors: int = 128) -> int:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=fig.dpi)
    plt.close(fig)
    image = Image.open(buffer).convert("RGB").quantize(colors=colors, method=Image.Quantize.FASTOCTREE)
    atomic_write(path, lambda tmp: image.save(tmp, optimize=True))
    return path.stat().st_size


def _show(ax: plt.Axes, image: torch.Tensor, title: str) -> None:
    array = image.permute(1, 2, 0).numpy()
    ax.imshow(array[..., 0] if array.shape[2] == 1 else array, cmap="gray", vmin=0, vmax=1)
    ax.set_title(title, fontsize=8)
    ax.set_axis_off()


def pairs_figure(path: Path) -> int:
    """One pair per split with ground-truth correspondences (same colour = same scene point)."""
    splits = ("illumination", "viewpoint", "low_quality")
    fig, axes = plt.subplots(len(splits), 2, figsize=(4.8, 5.6), dpi=100)
    grid = torch.stack(torch.meshgrid(torch.linspace(40, 280, 4), torch.linspace(40, 200, 3), indexing="xy"), -1)
    points0 = grid.reshape(-1, 2)
    photos = ("chelsea", "motorcycle_left", "gravel")
    seeds = (5, 3, 3)
    for row, (split, photo, seed) in enumerate(zip(splits, photos, seeds)):
        item = SyntheticPairs(split, photos=photo, num_pairs=1, seed=seed)[0]
        points1 = warp_points(points0, item["homography"])
        _show(axes[row, 0], item["image0"], f"{split}: image0")
        _show(axes[row, 1], item["image1"], f"{split}: image1")
        for k, (p0, p1) in enumerate(zip(points0.tolist(), points1.tolist())):
            if not (0 <= p1[0] <= 319 and 0 <= p1[1] <= 239):
                continue  # leaves image1
            c = COLORS[k % 10]
            axes[row, 0].plot(*p0, "o", ms=5, mfc=c, mec="white", mew=0.8)
            axes[row, 1].plot(*p1, "o", ms=5, mfc=c, mec="white", mew=0.8)
    fig.tight_layout(pad=0.3)
    return _save(fig, path)


def sequence_figure(path: Path) -> int:
    """Frames of a low-quality sequence with the ground-truth tracks of a grid of frame-0 points."""
    seq = SyntheticSequence("coins", num_frames=90, seed=5, motion="moderate", degrade="low_quality")
    ys, xs = torch.meshgrid(torch.linspace(10, 229, 6), torch.linspace(10, 309, 8), indexing="ij")
    points0 = torch.stack([xs, ys], -1).reshape(-1, 2)
    positions, visible = seq.ground_truth(points0)
    shown = (0, 30, 60, 89)
    fig, axes = plt.subplots(1, len(shown), figsize=(9.6, 2.2), dpi=100)
    for ax, t in zip(axes, shown):
        _show(ax, seq.frame(t), f"frame {t}")
        for n in range(points0.shape[0]):
            trail = positions[max(0, t - 20) : t + 1, n]
            seen = visible[max(0, t - 20) : t + 1, n]
            if seen[-1]:
                c = COLORS[n % 10]
                ax.plot(trail[seen, 0], trail[seen, 1], "-", lw=1.5, color=c)
                ax.plot(*positions[t, n].tolist(), "o", ms=3, mfc=c, mec="white", mew=0.5)
        ax.set_xlim(-0.5, 319.5)
        ax.set_ylim(239.5, -0.5)
    fig.tight_layout(pad=0.3)
    return _save(fig, path)


def realistic_figure(path: Path) -> int:
    """Frames of a realistic sequence, clean and low quality (same scene), with the truth of a grid of points:
    trails of the background points in one colour, of the points on moving objects in another; hidden points
    are not drawn."""
    shown = (0, 13, 26, 39)
    fig, axes = plt.subplots(2, len(shown), figsize=(10.4, 4.2), dpi=100)
    for row, preset in enumerate(("clean", "low_quality")):
        seq = RealisticSequence("coins", num_frames=40, seed=5, degrade=preset)
        ys, xs = torch.meshgrid(torch.arange(20.0, 480, 40), torch.arange(20.0, 640, 40), indexing="ij")
        truth = seq.truth(torch.stack([xs, ys], -1).reshape(-1, 2))
        for ax, t in zip(axes[row], shown):
            _show(ax, seq.frame(t), f"{preset}: frame {t}")
            for n in range(truth.layer.shape[0]):
                seen = truth.visible[max(0, t - 10) : t + 1, n]
                if not seen[-1]:
                    continue
                trail = truth.positions[max(0, t - 10) : t + 1, n][seen]
                color = COLORS[0] if int(truth.layer[n]) == 0 else COLORS[1 + int(truth.layer[n])]
                ax.plot(trail[:, 0], trail[:, 1], "-", lw=1.0, color=color)
                ax.plot(*truth.positions[t, n].tolist(), "o", ms=2.5, mfc=color, mec="white", mew=0.4)
            ax.set_xlim(-0.5, 639.5)
            ax.set_ylim(479.5, -0.5)
    fig.tight_layout(pad=0.3)
    return _save(fig, path)


def stereo_figure(path: Path) -> int:
    """The stereo pair with the true right-image position of FAST-like grid points of the left image."""
    pair = stereo_motorcycle()
    ys, xs = torch.meshgrid(torch.arange(60.0, 480, 70), torch.arange(120.0, 700, 80), indexing="ij")
    points0 = torch.stack([xs, ys], -1).reshape(-1, 2)
    points1, ok = pair.true_points(points0)
    fig, axes = plt.subplots(1, 2, figsize=(9.6, 3.4), dpi=100)
    _show(axes[0], pair.image0, "left (x, y)")
    _show(axes[1], pair.image1, "right (x - d(x, y), y)")
    for k in range(points0.shape[0]):
        if not bool(ok[k]):
            continue
        c = COLORS[k % 10]
        axes[0].plot(*points0[k].tolist(), "o", ms=5, mfc=c, mec="white", mew=0.8)
        axes[1].plot(*points1[k].tolist(), "o", ms=5, mfc=c, mec="white", mew=0.8)
    fig.tight_layout(pad=0.3)
    return _save(fig, path)


def degradations_figure(path: Path) -> int:
    """Each degradation on the same crop."""
    photo = load_photo("astronaut")[40:220, 150:390]
    rng = np.random.default_rng(0)
    effects = [
        ("original", photo),
        ("gamma 2.2", adjust_gamma(photo, 2.2)),
        ("uneven shading 1.5 stops", uneven_shading(photo, np.random.default_rng(4), 1.5)),
        ("vignetting 0.6", vignetting(photo, 0.6)),
        ("low light x0.05", low_light(photo, rng, brightness=0.05, photons=1000, read_noise=3)),
        ("motion blur 9 px, 30 deg", motion_blur(photo, 9.0, 30.0)),
        ("defocus r=3 px", defocus_blur(photo, 3.0)),
        ("shot+read noise", sensor_noise(photo, rng, photons=100.0, sigma=0.02)),
        ("JPEG q=10", jpeg_compress(photo, 10)),
    ]
    fig, axes = plt.subplots(3, 3, figsize=(6.0, 5.0), dpi=100)
    for ax, (title, image) in zip(axes.ravel(), effects):
        _show(ax, torch.from_numpy(image)[None], title)
    fig.tight_layout(pad=0.3)
    return _save(fig, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=OUT, help="output folder (default: docs/_static/data)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    sizes = {
        "pairs.png": pairs_figure(args.out / "pairs.png"),
        "sequence.png": sequence_figure(args.out / "sequence.png"),
        "degradations.png": degradations_figure(args.out / "degradations.png"),
        "realistic.png": realistic_figure(args.out / "realistic.png"),
        "stereo.png": stereo_figure(args.out / "stereo.png"),
    }
    for name, size in sizes.items():
        print(f"{args.out / name}: {size / 1024:.0f} KB")


if __name__ == "__main__":
    main()
