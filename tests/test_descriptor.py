import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

from kornia_selc import (
    DTypeError,
    SELCDescriptor,
    ShapeError,
    ValueRangeError,
    WeightsError,
    default_weights_path,
)


def test_shapes_norm_and_dtype() -> None:
    net = SELCDescriptor().eval()
    out = net(torch.rand(5, 1, 32, 32))
    assert out.shape == (5, 32, 32, 32)
    torch.testing.assert_close(out.norm(dim=1), torch.ones(5, 32, 32))
    rgb = SELCDescriptor(in_channels=3, descriptor_dim=16).eval()
    assert rgb(torch.rand(2, 3, 20, 24)).shape == (2, 16, 20, 24)
    five = net(torch.rand(2, 3, 1, 16, 16))
    assert five.shape == (2, 3, 32, 16, 16)
    net64 = SELCDescriptor().double().eval()
    assert net64(torch.rand(1, 1, 16, 16, dtype=torch.float64)).dtype == torch.float64


def test_budget_parameters_and_flops() -> None:
    net = SELCDescriptor().eval()
    assert sum(p.numel() for p in net.parameters()) <= 10_000
    with FlopCounterMode(display=False) as counter:
        net.scale_maps(torch.rand(1, 1, 32, 32))  # the network; the norm map is resampling, not counted here
    assert counter.get_total_flops() <= 600_000


def test_gain_and_offset_invariance() -> None:
    net = SELCDescriptor().eval()
    x = torch.rand(3, 1, 32, 32) * 0.5 + 0.2
    torch.testing.assert_close(net(x), net(0.5 * x + 0.1), atol=2e-3, rtol=0)


def test_gradcheck() -> None:
    net = SELCDescriptor(channels=(2, 2, 2, 2), descriptor_dim=8).double().eval()
    x = torch.rand(2, 1, 8, 8, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(net, (x,), fast_mode=True)


def test_bad_inputs() -> None:
    net = SELCDescriptor()
    with pytest.raises(ShapeError, match="channel"):
        net(torch.rand(1, 3, 32, 32))
    with pytest.raises(ShapeError, match="8x8"):
        net(torch.rand(1, 1, 4, 4))
    with pytest.raises(ShapeError, match="patches"):
        net(torch.rand(32, 32))
    with pytest.raises(DTypeError, match="patches"):
        net(torch.zeros(1, 1, 32, 32, dtype=torch.uint8))
    with pytest.raises(ValueRangeError, match="in_channels"):
        SELCDescriptor(in_channels=2)


def test_save_and_load_roundtrip(tmp_path) -> None:
    net = SELCDescriptor(descriptor_dim=16)
    for p in net.parameters():
        p.data.normal_()
    path = tmp_path / "w" / "model.pt"
    net.save(path, note="test")
    loaded = SELCDescriptor.from_file(path)
    assert not loaded.training
    x = torch.rand(2, 1, 16, 16)
    torch.testing.assert_close(loaded(x), net.eval()(x))
    assert SELCDescriptor.from_pretrained(str(path)).descriptor_dim == 16
    assert not (tmp_path / "w" / "model.pt.tmp").exists()


def test_weight_errors_name_the_file(tmp_path) -> None:
    with pytest.raises(WeightsError, match="not found"):
        SELCDescriptor.from_file(tmp_path / "missing.pt")
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"this is not a torch file")
    with pytest.raises(WeightsError, match="corrupt.pt"):
        SELCDescriptor.from_file(bad)
    other = tmp_path / "other.pt"
    torch.save({"config": {"descriptor_dim": 8}, "state_dict": {"nonsense": torch.zeros(1)}}, other)
    with pytest.raises(WeightsError, match="does not match"):
        SELCDescriptor.from_file(other)
    with pytest.raises(WeightsError, match="no-such-weights.pt"):
        SELCDescriptor.from_pretrained("no-such-weights.pt")
    assert default_weights_path().name == "selc.pt"


def test_describe_is_the_dense_map_and_casts_the_dtype() -> None:
    net = SELCDescriptor().eval()
    x = torch.rand(3, 1, 16, 16, dtype=torch.float64)
    maps = net.describe(x)
    assert maps.dtype == torch.float32 and [lv.shape[-1] for lv in maps.levels] == [16, 8, 4, 2]
    torch.testing.assert_close(maps.dense(), net(x.float()))
    assert float(net.scale_weights.sum()) == pytest.approx(1.0)
    with pytest.raises(ShapeError, match="describe"):
        net.describe(torch.rand(2, 3, 1, 16, 16))
    with pytest.raises(ValueRangeError, match="descriptor_dim"):
        SELCDescriptor(descriptor_dim=4)


def test_corrupt_or_non_finite_weights_are_refused(tmp_path) -> None:
    net = SELCDescriptor()
    path = tmp_path / "w.pt"
    net.save(path)
    data = bytearray(path.read_bytes())
    blob = data.index(b"data/0") + 200  # inside the first stored tensor
    data[blob] ^= 0xFF
    flipped = tmp_path / "flipped.pt"
    flipped.write_bytes(bytes(data))
    with pytest.raises(WeightsError, match="flipped.pt.*CRC"):
        SELCDescriptor.from_file(flipped)
    with torch.no_grad():
        net.heads[1].weight.fill_(float("nan"))
    net.save(tmp_path / "nan.pt")
    with pytest.raises(WeightsError, match="nan.pt.*heads.1.weight"):
        SELCDescriptor.from_file(tmp_path / "nan.pt")


def test_scale_maps_follow_the_layers_as_written() -> None:
    # the fast forms (fused head products, pooling by strided views) against the plain layers they replace
    torch.manual_seed(0)
    net = SELCDescriptor().eval()
    with torch.no_grad():
        for p in net.parameters():
            p.add_(torch.randn_like(p) * 0.1)  # non-zero biases
    patches = torch.rand(3, 1, 32, 32)
    with torch.no_grad():
        x = patches - patches.mean(dim=(1, 2, 3), keepdim=True)
        x = x * torch.rsqrt(x.pow(2).mean(dim=(1, 2, 3), keepdim=True) + 1e-4)
        feats = [net.blocks[0](x)]
        for block in net.blocks[1:]:
            feats.append(block(torch.nn.functional.avg_pool2d(feats[-1], 2)))
        weights = torch.softmax(net.scale_logits, dim=0)
        want = [
            torch.nn.functional.normalize(head(f), dim=1) * weights[i].sqrt()
            for i, (f, head) in enumerate(zip(feats, net.heads))
        ]
        got = net.scale_maps(patches)
    assert len(got) == len(want) == 4
    for g, w in zip(got, want):
        assert g.shape == w.shape and torch.allclose(g, w, atol=1e-5)


def test_empty_batch_gives_empty_maps() -> None:
    for net in (SELCDescriptor(), SELCDescriptor().eval()):
        assert net(torch.rand(0, 1, 16, 16)).shape == (0, 32, 16, 16)
        assert len(net.describe(torch.rand(0, 1, 16, 16))) == 0


def test_paths_that_are_not_paths_are_typed_errors() -> None:
    with pytest.raises(DTypeError, match="path"):
        SELCDescriptor.from_file(3)  # type: ignore[arg-type]
    with pytest.raises(DTypeError, match="path"):
        SELCDescriptor().save(None)  # type: ignore[arg-type]
    with pytest.raises(DTypeError, match="name"):
        SELCDescriptor.from_pretrained(3)  # type: ignore[arg-type]


@pytest.mark.parametrize("size", [(16, 16), (9, 7)])
def test_half_pooling_is_the_same_in_eager_compiled_and_exported_form(size: tuple[int, int]) -> None:
    """The 2x2 pooling between the blocks: strided views in eager mode, ``F.avg_pool2d`` for ``torch.compile``
    and a depthwise strided convolution for the ONNX export give the values of ``F.avg_pool2d`` (odd sides
    drop their last row / column)."""
    from kornia_selc import descriptor as desc_module

    x = torch.rand(3, 5, *size, dtype=torch.float64)
    ref = torch.nn.functional.avg_pool2d(x, 2)
    torch.testing.assert_close(desc_module._half(x), ref, atol=1e-12, rtol=0)

    class Pool(torch.nn.Module):
        def forward(self, t: torch.Tensor) -> torch.Tensor:
            return desc_module._half(t)

    program = torch.export.export(Pool(), (x,))  # traced as the ONNX exporter traces
    ops = {str(node.target) for node in program.graph.nodes if node.op == "call_function"}
    assert any("conv" in op for op in ops) and not any("avg_pool" in op for op in ops)
    torch.testing.assert_close(program.module()(x), ref, atol=1e-12, rtol=0)


@pytest.mark.parametrize("batch", [0, 1, 5])
def test_a_head_is_the_same_product_in_eager_and_in_export(batch: int, monkeypatch: pytest.MonkeyPatch) -> None:
    from kornia_selc import descriptor as module

    generator = torch.Generator().manual_seed(batch)
    head = torch.nn.Conv2d(4, 8, 1)
    x = torch.randn(batch, 4, 6, 5, generator=generator)
    want = head(x)
    eager = module._project(head, x)  # noqa: SLF001
    monkeypatch.setattr(module, "exporting", lambda: True)
    exported = module._project(head, x)  # noqa: SLF001
    assert eager.shape == exported.shape == (batch, 8, 6, 5)
    torch.testing.assert_close(eager, want, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(exported, want, atol=1e-5, rtol=1e-5)
