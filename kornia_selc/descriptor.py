"""SELCDescriptor: the ~4K-parameter patch CNN that turns a patch into dense multi-scale descriptor maps."""

from __future__ import annotations

import os
import zipfile
from importlib import resources
from pathlib import Path
from typing import Any, Optional, Sequence, Union, cast

import torch
import torch.nn.functional as F
from torch import nn

from ._checks import check_bool, check_choice, check_floating, check_path, check_range, check_tensor
from ._graph import exporting, in_graph
from ._io import atomic_torch_save
from .errors import DeviceError, ShapeError, ValueRangeError, WeightsError
from .maps import MultiScaleMaps

__all__ = ["SELCDescriptor", "default_weights_path"]

_DEFAULT_WEIGHTS = "selc.pt"

#: Widest layer (descriptor channels, convolution channels) a descriptor is built with.
_MAX_WIDTH = 4096


def default_weights_path(name: str = _DEFAULT_WEIGHTS) -> Path:
    """Path of a weights file shipped in ``kornia_selc/weights/`` (the file may not exist)."""
    check_path(name, "name")
    return Path(str(resources.files("kornia_selc") / "weights" / name))


def _check_archive(path: Path) -> None:
    """Refuse a torch zip archive whose members fail their CRC check (torch's reader does not check it)."""
    if not zipfile.is_zipfile(path):
        return  # not an archive: torch.load reports what it is
    try:
        with zipfile.ZipFile(path) as archive:
            broken = archive.testzip()
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise WeightsError(f"weights file {path} is corrupt: {exc}") from exc
    if broken is not None:
        raise WeightsError(f"weights file {path} is corrupt: {broken} fails its CRC check")


def _half(x: torch.Tensor) -> torch.Tensor:
    """2x2 average pooling (``F.avg_pool2d(x, 2)``), in the form each runtime runs fastest, the same values:

    - eager: the mean of four strided views, about three times faster than ``F.avg_pool2d`` on CPU for these
      small maps;
    - exported (ONNX Runtime): a depthwise 2x2 convolution of stride 2 with weights 1/4, which ONNX Runtime's
      convolution kernels run faster than its ``AveragePool`` (``benchmarks/descriptor_graph.py``);
    - compiled (``torch.compile``): ``F.avg_pool2d``, which its own kernels fuse.
    """
    if exporting():
        c = x.shape[1]
        return F.conv2d(x, x.new_full((c, 1, 2, 2), 0.25), stride=2, groups=c)
    if in_graph():
        return F.avg_pool2d(x, 2)
    h, w = (x.shape[-2] // 2) * 2, (x.shape[-1] // 2) * 2
    return (x[..., 0:h:2, 0:w:2] + x[..., 1:h:2, 0:w:2] + x[..., 0:h:2, 1:w:2] + x[..., 1:h:2, 1:w:2]) * 0.25


def _project_fused(conv: nn.Conv2d, x: torch.Tensor) -> torch.Tensor:
    """A 1x1 convolution ``conv(x)`` of ``x (M,C,H,W)`` as one ``torch.baddbmm`` with the weight and the bias
    expanded to the batch: several times faster on CPU in eager mode than a convolution or an einsum for so
    few channels."""
    m, c, h, w = x.shape
    weight = conv.weight[:, :, 0, 0]
    bias = cast(torch.Tensor, conv.bias)
    product = torch.baddbmm(bias[None, :, None].expand(m, -1, h * w), weight.expand(m, -1, -1), x.reshape(m, c, h * w))
    return product.view(m, len(weight), h, w)


def _project(conv: nn.Conv2d, x: torch.Tensor) -> torch.Tensor:
    """A 1x1 convolution ``conv(x)`` of ``x (M,C,H,W)`` as one batched product, in the form each runtime runs
    fastest: eager, :func:`_project_fused`; exported (ONNX Runtime), the weight and the bias broadcast over the
    batch (``MatMul`` and ``Add``), the same values in 0.90-0.97 of the expanded form's time
    (``benchmarks/descriptor_graph.py``)."""
    if not exporting():
        return _project_fused(conv, x)
    m, c, h, w = x.shape
    weight = conv.weight[:, :, 0, 0]
    bias = cast(torch.Tensor, conv.bias)
    return (torch.matmul(weight, x.reshape(m, c, h * w)) + bias[:, None]).view(m, len(weight), h, w)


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
    full resolution and each later one after a 2x2 average pooling, give feature maps at four scales
    (``P``, ``P/2``, ``P/4``, ``P/8``). Each scale is projected by a 1x1 convolution to
    ``descriptor_dim / 4`` channels and L2-normalised per pixel; the dense descriptor is the concatenation of
    the four scales upsampled bilinearly to ``P x P`` (the paper's "upsampled and concatenated"), each scale
    weighted by :math:`\sqrt{w_s}` with learned weights :math:`w = \operatorname{softmax}(\ell)` that sum to 1.
    So the similarity of two descriptors (Eq. 1) is the weighted mean of the four scales' cosine
    similarities and lies in [-1, 1]: coarse scales make the similarity map smooth and unambiguous, the full
    resolution scale makes its peak sharp. Each input patch is first standardised (zero mean, unit variance)
    so that gain and offset changes of the lighting do not reach the network.

    :meth:`describe` returns the maps per scale (:class:`~kornia_selc.maps.MultiScaleMaps`), which matching
    uses without ever building the ``D``-channel full-resolution map; :meth:`forward` returns that map
    :math:`(M,D,P,P)` (for the losses and any code that wants the tensor). :meth:`from_pretrained` loads the
    shipped weights (see the model card, ``kornia_selc/weights/MODEL_CARD.md``).

    With the default configuration: 4,256 parameters and 0.56 MFLOP (multiply-adds counted twice by
    :class:`torch.utils.flop_counter.FlopCounterMode`) for one 32x32 grayscale patch.

    Args:
        in_channels: 1 (grayscale) or 3 (RGB).
        descriptor_dim: channels ``D`` of the dense map, a multiple of 4, at least 8 (default 32: 8 per scale).
        channels: output channels of the four convolution blocks.
        standardize: standardise each input patch.

    Shape:
        - patches: :math:`(M,C,P,P)` with ``P >= 8`` (or :math:`(B,N,C,P,P)`, flattened and restored)
        - output: :math:`(M,D,P,P)`

    Example:
        >>> net = SELCDescriptor()
        >>> dense = net(torch.rand(10, 1, 32, 32))
        >>> dense.shape
        torch.Size([10, 32, 32, 32])
        >>> maps = net.describe(torch.rand(10, 1, 32, 32))
        >>> [tuple(level.shape[1:]) for level in maps.levels]
        [(8, 32, 32), (8, 16, 16), (8, 8, 8), (8, 4, 4)]
    """

    #: number of scales of the network.
    num_scales = 4

    def __init__(
        self,
        in_channels: int = 1,
        descriptor_dim: int = 32,
        channels: Sequence[int] = (4, 8, 16, 16),
        standardize: bool = True,
    ) -> None:
        super().__init__()
        check_choice(in_channels, "in_channels", (1, 3))
        check_range(descriptor_dim, "descriptor_dim", 1, _MAX_WIDTH, integer=True)
        if descriptor_dim % self.num_scales != 0 or descriptor_dim < 2 * self.num_scales:
            raise ValueRangeError(
                f"descriptor_dim must be a multiple of {self.num_scales} and at least {2 * self.num_scales} "
                f"(two channels per scale, normalised per pixel), got {descriptor_dim}"
            )
        if not isinstance(channels, (tuple, list)) or len(channels) != self.num_scales:
            raise ValueRangeError(f"channels must be {self.num_scales} positive ints, got {channels!r}")
        for c in channels:
            check_range(c, "channels", 1, _MAX_WIDTH, integer=True)
        channels = tuple(int(c) for c in channels)
        self.in_channels = in_channels
        self.descriptor_dim = int(descriptor_dim)
        self.channels = channels
        self.standardize = check_bool(standardize, "standardize")
        cins = (in_channels,) + channels[:-1]
        self.blocks = nn.ModuleList(_ConvBlock(ci, co) for ci, co in zip(cins, channels))
        per_scale = self.descriptor_dim // self.num_scales
        self.heads = nn.ModuleList(nn.Conv2d(c, per_scale, 1) for c in channels)
        self.scale_logits = nn.Parameter(torch.zeros(self.num_scales))

    @property
    def config(self) -> dict[str, Any]:
        """Constructor arguments, as stored in weight files."""
        return {
            "in_channels": self.in_channels,
            "descriptor_dim": self.descriptor_dim,
            "channels": list(self.channels),
            "standardize": self.standardize,
        }

    @property
    def device(self) -> torch.device:
        """Device of the parameters."""
        return self.scale_logits.device

    @property
    def dtype(self) -> torch.dtype:
        """Floating dtype of the parameters (patches are cast to it)."""
        return self.scale_logits.dtype

    @property
    def scale_weights(self) -> torch.Tensor:
        r"""The weights :math:`w_s` of the scales in the similarity :math:`(4,)`, summing to 1."""
        return torch.softmax(self.scale_logits, dim=0)

    @property
    def level_squared_norms(self) -> tuple[torch.Tensor, ...]:
        """The squared norm of every pixel of each scale's map, :math:`w_s` (the maps are normalised per pixel)."""
        return tuple(self.scale_weights.unbind())

    def _check_patches(self, patches: object) -> tuple[torch.Tensor, Optional[torch.Size]]:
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
        if patches.device != self.device:
            raise DeviceError(f"patches are on {patches.device} but the descriptor is on {self.device}")
        return patches.to(self.dtype), lead

    def scale_maps(self, patches: torch.Tensor) -> tuple[torch.Tensor, ...]:
        r"""The weighted, per-pixel L2-normalised maps of the four scales, finest first.

        Scale ``s`` is :math:`\sqrt{w_s}\,\hat{h}_s` with :math:`\hat{h}_s` the normalised projection
        :math:`(M,D/4,P/2^s,P/2^s)`. No input check: :meth:`describe` and :meth:`forward` check.
        """
        x = patches
        if self.standardize and x.shape[0] > 0:  # (an empty batch has no statistics to take)
            mean = x.mean(dim=(1, 2, 3), keepdim=True)
            var = x.var(dim=(1, 2, 3), keepdim=True, unbiased=False)
            x = (x - mean) * torch.rsqrt(var + 1e-4)
        feats = [self.blocks[0](x)]
        for block in self.blocks[1:]:
            feats.append(block(_half(feats[-1])))
        weights = self.scale_weights.sqrt()
        out = []
        for i, (feat, head) in enumerate(zip(feats, self.heads)):
            h = _project(cast(nn.Conv2d, head), feat)
            out.append(h * (weights[i] * torch.rsqrt((h * h).sum(dim=1, keepdim=True) + 1e-12)))
        return tuple(out)

    def describe(self, patches: torch.Tensor) -> MultiScaleMaps:
        """Descriptor maps of ``patches`` :math:`(M,C,P,P)`, per scale (the fast representation).

        Example:
            >>> net = SELCDescriptor()
            >>> maps = net.describe(torch.rand(4, 1, 16, 16))
            >>> maps.similarity(maps.sample(torch.full((4, 2), 8.0))).shape
            torch.Size([4, 16, 16])
        """
        patches, lead = self._check_patches(patches)
        if lead is not None:
            raise ShapeError(f"describe takes patches of shape (M,C,P,P), got {tuple(lead)} leading dimensions")
        return MultiScaleMaps(self.scale_maps(patches), squared_norms=self.level_squared_norms)

    def forward(self, patches: torch.Tensor) -> torch.Tensor:
        """Dense descriptor maps :math:`(M,D,P,P)` of ``patches`` :math:`(M,C,P,P)` (or ``(B,N,C,P,P)``)."""
        patches, lead = self._check_patches(patches)
        dense = MultiScaleMaps(self.scale_maps(patches), squared_norms=self.level_squared_norms).dense()
        return dense if lead is None else dense.reshape(*lead, *dense.shape[1:])

    # ----------------------------------------------------------------------------------------- weights
    def save(self, path: Union[str, os.PathLike], **metadata: Any) -> None:
        """Write the weights and configuration to ``path`` atomically (temporary file, then rename)."""
        path = check_path(path, "path")
        payload = {"config": self.config, "state_dict": self.state_dict(), "metadata": dict(metadata)}
        atomic_torch_save(path, payload)

    @classmethod
    def from_file(cls, path: Union[str, os.PathLike], map_location: Union[str, torch.device] = "cpu") -> SELCDescriptor:
        """Load a descriptor written by :meth:`save` (or a training checkpoint) with ``weights_only=True``.

        Raises:
            WeightsError: the file is missing, corrupt, or does not hold SELC descriptor weights.
        """
        path = check_path(path, "path")
        if not path.is_file():
            raise WeightsError(f"weights file not found: {path}")
        _check_archive(path)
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
        bad = [name for name, t in model.state_dict().items() if t.is_floating_point() and not bool(t.isfinite().all())]
        if bad:
            raise WeightsError(f"weights file {path} holds NaN or infinite values in {', '.join(bad)}")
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
        candidate = check_path(name, "name")
        path = candidate if candidate.is_file() else default_weights_path(name)
        if not path.is_file():
            raise WeightsError(
                f"no pretrained weights named {name!r} are shipped in {path.parent}; "
                "train your own with `kornia-selc train` and load them with SELCDescriptor.from_file(path)"
            )
        return cls.from_file(path, map_location)
