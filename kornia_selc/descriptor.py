"""SELCDescriptor: the ~5K-parameter patch CNN that turns a patch into a dense L2-normalised descriptor map."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Any, Optional, Sequence, Union

import torch
import torch.nn.functional as F
from torch import nn

from ._checks import check_floating, check_positive, check_tensor
from .errors import ShapeError, ValueRangeError, WeightsError

__all__ = ["SELCDescriptor", "default_weights_path"]

_DEFAULT_WEIGHTS = "selc.pt"


def default_weights_path(name: str = _DEFAULT_WEIGHTS) -> Path:
    """Path of a weights file shipped in ``kornia_selc/weights/`` (the file may not exist)."""
    return Path(str(resources.files("kornia_selc") / "weights" / name))


class _ConvBlock(nn.Module):
    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, 3, padding=1, bias=False)
        self.norm = nn.BatchNorm2d(cout)
        self.act = nn.LeakyReLU(0.1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.norm(self.conv(x)))


class SELCDescriptor(nn.Module):
    r"""Dense descriptors of image patches (paper Sec. III-B).

    Four 3x3 convolution blocks (convolution, batch normalisation, leaky ReLU), the first at the patch's
    full resolution and each later one after a 2x2 average pooling. Every scale's map is projected by a
    1x1 convolution to ``descriptor_dim`` channels and the projections are merged coarse to fine (the sum
    so far is upsampled bilinearly to the next finer scale and added to its projection). Like the paper's
    "upsample, concatenate, project", every scale reaches the full-resolution output through a linear
    projection, but the projections run at each scale's own resolution, which costs a fraction of the FLOPs
    and of the memory traffic. The result is L2-normalised per pixel. Each input patch is first standardised
    (zero mean, unit variance) so that gain and offset changes of the lighting do not reach the network.
    :meth:`from_pretrained` loads the shipped weights (see the model card, ``kornia_selc/weights/MODEL_CARD.md``).

    With the default configuration: 5,308 parameters and 0.91 MFLOP (multiply-adds counted twice by
    :class:`torch.utils.flop_counter.FlopCounterMode`) for one 32x32 grayscale patch.

    Args:
        in_channels: 1 (grayscale) or 3 (RGB).
        descriptor_dim: channels ``D`` of the output map (default 32).
        channels: output channels of the four convolution blocks.
        standardize: standardise each input patch.

    Shape:
        - patches: :math:`(M,C,P,P)` with ``P >= 8`` (or :math:`(B,N,C,P,P)`, flattened and restored)
        - output: :math:`(M,D,P,P)`, unit L2 norm along ``D``

    Example:
        >>> net = SELCDescriptor()
        >>> desc = net(torch.rand(10, 1, 32, 32))
        >>> desc.shape
        torch.Size([10, 32, 32, 32])
        >>> torch.allclose(desc.norm(dim=1), torch.ones(10, 32, 32), atol=1e-5)
        True
    """

    def __init__(
        self,
        in_channels: int = 1,
        descriptor_dim: int = 32,
        channels: Sequence[int] = (4, 8, 16, 16),
        standardize: bool = True,
    ) -> None:
        super().__init__()
        if in_channels not in (1, 3):
            raise ValueRangeError(f"in_channels must be 1 or 3, got {in_channels}")
        check_positive(descriptor_dim, "descriptor_dim", integer=True)
        channels = tuple(int(c) for c in channels)
        if len(channels) != 4 or min(channels) < 1:
            raise ValueRangeError(f"channels must be four positive ints, got {channels}")
        self.in_channels = in_channels
        self.descriptor_dim = int(descriptor_dim)
        self.channels = channels
        self.standardize = standardize
        cins = (in_channels,) + channels[:-1]
        self.blocks = nn.ModuleList(_ConvBlock(ci, co) for ci, co in zip(cins, channels))
        self.heads = nn.ModuleList(
            nn.Conv2d(c, self.descriptor_dim, 1, bias=(i == 0)) for i, c in enumerate(channels)
        )

    @property
    def config(self) -> dict[str, Any]:
        """Constructor arguments, as stored in weight files."""
        return {
            "in_channels": self.in_channels,
            "descriptor_dim": self.descriptor_dim,
            "channels": list(self.channels),
            "standardize": self.standardize,
        }

    def forward(self, patches: torch.Tensor) -> torch.Tensor:
        patches = check_tensor(patches, "patches")
        lead: Optional[torch.Size] = None
        if patches.dim() == 5:
            lead = patches.shape[:2]
            patches = patches.flatten(0, 1)
        if patches.dim() != 4:
            raise ShapeError(f"patches must have shape (M,C,P,P) or (B,N,C,P,P), got {tuple(patches.shape)}")
        check_floating(patches, "patches")
        if patches.shape[1] != self.in_channels:
            raise ShapeError(
                f"patches must have {self.in_channels} channel(s) for this descriptor, got shape {tuple(patches.shape)}"
            )
        h, w = patches.shape[-2:]
        if h < 8 or w < 8:
            raise ShapeError(f"patches must be at least 8x8, got {h}x{w}")
        x = patches
        if self.standardize:
            mean = x.mean(dim=(1, 2, 3), keepdim=True)
            var = x.var(dim=(1, 2, 3), keepdim=True, unbiased=False)
            x = (x - mean) / torch.sqrt(var + 1e-4)
        feats = [self.blocks[0](x)]
        for block in self.blocks[1:]:
            feats.append(block(F.avg_pool2d(feats[-1], 2)))
        # coarse-to-fine: project each scale and add the (bilinearly) upsampled sum of the coarser ones.
        # channels-last makes CPU bilinear upsampling about 10x faster than the default layout.
        out = self.heads[-1](feats[-1])
        for feat, head in zip(feats[-2::-1], self.heads[-2::-1]):
            up = F.interpolate(
                out.contiguous(memory_format=torch.channels_last), size=feat.shape[-2:], mode="bilinear",
                align_corners=False,
            )
            out = head(feat) + up
        desc = F.normalize(out, p=2.0, dim=1, eps=1e-8)
        if lead is not None:
            desc = desc.reshape(*lead, *desc.shape[1:])
        return desc

    # ----------------------------------------------------------------------------------------- weights
    def save(self, path: Union[str, os.PathLike], **metadata: Any) -> None:
        """Write the weights and configuration to ``path`` atomically (temporary file, then rename)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {"config": self.config, "state_dict": self.state_dict(), "metadata": dict(metadata)}
        tmp = path.with_name(path.name + ".tmp")
        torch.save(payload, tmp)
        os.replace(tmp, path)

    @classmethod
    def from_file(
        cls, path: Union[str, os.PathLike], map_location: Union[str, torch.device] = "cpu"
    ) -> SELCDescriptor:
        """Load a descriptor written by :meth:`save` (or a training checkpoint) with ``weights_only=True``.

        Raises:
            WeightsError: the file is missing, corrupt, or does not hold SELC descriptor weights.
        """
        path = Path(path)
        if not path.is_file():
            raise WeightsError(f"weights file not found: {path}")
        try:
            payload = torch.load(path, map_location=map_location, weights_only=True)
        except Exception as exc:  # torch raises several types for truncated / foreign files
            raise WeightsError(f"weights file {path} is corrupt or not a torch file: {exc}") from exc
        if not isinstance(payload, dict):
            raise WeightsError(f"weights file {path} does not hold a dict with 'config' and 'state_dict'")
        if "model" in payload and isinstance(payload["model"], dict):  # a training checkpoint
            payload = payload["model"]
        if "state_dict" not in payload or "config" not in payload:
            raise WeightsError(f"weights file {path} has no 'config' / 'state_dict' entries")
        try:
            model = cls(**payload["config"])
            model.load_state_dict(payload["state_dict"])
        except (TypeError, RuntimeError, ValueError) as exc:
            raise WeightsError(f"weights file {path} does not match SELCDescriptor: {exc}") from exc
        return model.eval()

    @classmethod
    def from_pretrained(
        cls, name: str = _DEFAULT_WEIGHTS, map_location: Union[str, torch.device] = "cpu"
    ) -> SELCDescriptor:
        """Load weights shipped inside the package (``kornia_selc/weights/<name>``); nothing is downloaded.

        Args:
            name: file name inside ``kornia_selc/weights/`` (default ``"selc.pt"``), or a path to a file.
            map_location: where to load the tensors.

        Returns:
            the descriptor in ``eval()`` mode.

        Raises:
            WeightsError: no weights are shipped under that name, or the file is corrupt.
        """
        candidate = Path(name)
        path = candidate if candidate.is_file() else default_weights_path(name)
        if not path.is_file():
            raise WeightsError(
                f"no pretrained weights named {name!r} are shipped in {path.parent}; "
                "train your own with `kornia-selc train` and load them with SELCDescriptor.from_file(path)"
            )
        return cls.from_file(path, map_location)
