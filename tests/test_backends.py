"""Inference backends agree with eager; a missing optional backend names the extra to install; the compiled
backend compiles once per bucket; the ONNX export is cached on disk."""

import importlib.util
import logging
import shutil
from pathlib import Path

import pytest
import torch
from _handmade import FilterBankDescriptor

from kornia_selc import DTypeError, SELCDescriptor, ShapeError, ValueRangeError, make_backend
from kornia_selc import maps as maps_module
from kornia_selc.backends import (
    BackendUnavailableError,
    DenseDescriptor,
    ModuleDescriptor,
    as_descriptor,
    cache_dir,
    compile_bucket,
    default_backend,
)

HAVE_ONNX = importlib.util.find_spec("onnxruntime") is not None and importlib.util.find_spec("onnx") is not None
HAVE_NUMBA = importlib.util.find_spec("numba") is not None


@pytest.fixture(autouse=True)
def onnx_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Each test's own ONNX cache folder (never the user's)."""
    folder = tmp_path_factory.mktemp("cache")
    monkeypatch.setenv("KORNIA_SELC_CACHE", str(folder))
    return folder


class TinyDescriptor(torch.nn.Module):
    """A one-convolution dense descriptor: fast to compile and to export."""

    in_channels = 1
    descriptor_dim = 4

    def __init__(self) -> None:
        super().__init__()
        self.conv = torch.nn.Conv2d(1, 4, 3, padding=1)

    def forward(self, patches: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.conv(patches))


@pytest.fixture(scope="module")
def net() -> SELCDescriptor:
    torch.manual_seed(0)
    net = SELCDescriptor().eval()
    with torch.no_grad():  # non-trivial batch-norm statistics, so folding them matters
        for block in net.blocks:
            block.norm.running_mean.uniform_(-0.3, 0.3)
            block.norm.running_var.uniform_(0.5, 2.0)
            block.norm.weight.uniform_(0.5, 1.5)
        net.scale_logits.copy_(torch.tensor([0.2, -0.1, 0.4, 0.0]))
    return net


def _agree(backend: DenseDescriptor, net: SELCDescriptor, patch: int = 16) -> None:
    x = torch.rand(7, 1, patch, patch)
    with torch.inference_mode():
        got, ref = backend.describe(x), net.describe(x)
        q = ref.sample(torch.full((7, 2), patch / 2 - 0.3))
        torch.testing.assert_close(got.dense(), ref.dense(), atol=1e-4, rtol=0)
        torch.testing.assert_close(got.similarity(q), ref.similarity(q), atol=1e-4, rtol=0)


def test_eager_folds_batch_norm_and_agrees(net: SELCDescriptor) -> None:
    backend = make_backend(net, "eager")
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in backend.module.modules())  # type: ignore[attr-defined]
    _agree(backend, net)
    _agree(backend, net, patch=32)


@pytest.mark.skipif(not HAVE_ONNX, reason="the onnx extra is not installed")
def test_onnxruntime_agrees_and_exports_once_per_patch_size(net: SELCDescriptor) -> None:
    backend = make_backend(net, "onnxruntime")
    _agree(backend, net)
    _agree(backend, net)
    assert len(backend.run._sessions) == 1  # type: ignore[attr-defined]


@pytest.mark.skipif(not HAVE_ONNX, reason="the onnx extra is not installed")
@pytest.mark.parametrize("runner", ["graph", "numba"])
def test_onnxruntime_gives_the_norm_map_and_leaves_no_traced_tensor_in_the_caches(
    net: SELCDescriptor, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, runner: str
) -> None:
    """The norm map comes with the maps: from the exported graph, or (with numba) from the loop beside the
    export of the levels alone."""
    from kornia_selc import backends

    if runner == "numba" and not HAVE_NUMBA:
        pytest.skip("numba is not installed")
    monkeypatch.setattr(backends, "use_numba", lambda: runner == "numba")
    monkeypatch.setenv("KORNIA_SELC_CACHE", str(tmp_path))
    for cached in (maps_module._resize_matrix, maps_module._stacked_resize, maps_module._norm_weights):
        cached.cache_clear()  # type: ignore[attr-defined]  # the export is the first to build the resize matrices
    x = torch.rand(5, 1, 24, 24)
    with torch.inference_mode():
        backend = make_backend(net, "onnxruntime")
        got = backend.describe(x)
        assert got._inv_norm is not None  # type: ignore[attr-defined]  # made with the maps, not afterwards
        (session,) = backend.run._sessions.values()  # type: ignore[attr-defined]
        levels = len(net.scale_weights)
        assert len(session.get_outputs()) == (levels + 1 if runner == "graph" else levels)
        ref = net.describe(x)  # eager, after the export: from matrices made outside any traced graph
        torch.testing.assert_close(got.inverse_norm, ref.inverse_norm, atol=1e-5, rtol=0)
        assert isinstance(float(ref.inverse_norm.sum()), float)


@pytest.mark.skipif(shutil.which("g++") is None, reason="torch.compile needs a C++ compiler")
def test_compile_agrees(net: SELCDescriptor) -> None:
    _agree(make_backend(net, "compile"), net)


def test_missing_onnxruntime_names_the_extra(net: SELCDescriptor, monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "onnxruntime" else real(name, *a))
    with pytest.raises(BackendUnavailableError, match=r"kornia-selc\[onnx\]"):
        make_backend(net, "onnxruntime")


def test_compile_without_a_compiler_warns_and_runs_eager(net: SELCDescriptor, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.delenv("CXX", raising=False)
    with pytest.warns(RuntimeWarning, match="C\\+\\+ compiler"):
        backend = make_backend(net, "compile")
    _agree(backend, net)


def test_default_backend_follows_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("KORNIA_SELC_BACKEND", raising=False)
    fastest = "onnxruntime" if HAVE_ONNX else "eager"
    assert default_backend() == default_backend(SELCDescriptor()) == fastest  # the shipped network's whole graph
    assert default_backend(SELCDescriptor().double()) == "eager"  # ONNX Runtime runs float32
    assert default_backend(FilterBankDescriptor()) == "eager"  # another module: not exported unasked
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None)
    assert default_backend(SELCDescriptor()) == "eager"  # the onnx extra not installed
    monkeypatch.undo()
    monkeypatch.setenv("KORNIA_SELC_BACKEND", "eager")
    assert default_backend(SELCDescriptor()) == "eager"
    monkeypatch.setenv("KORNIA_SELC_BACKEND", "onnxruntime")
    assert default_backend() == "onnxruntime"
    monkeypatch.setenv("KORNIA_SELC_BACKEND", "tpu")
    with pytest.raises(ValueRangeError, match="KORNIA_SELC_BACKEND"):
        default_backend()


def test_any_module_follows_the_protocol() -> None:
    desc = as_descriptor(FilterBankDescriptor())
    assert isinstance(desc, ModuleDescriptor) and desc.in_channels == 1 and desc.descriptor_dim == 25
    maps = make_backend(FilterBankDescriptor(), "eager").describe(torch.rand(3, 1, 16, 16))
    assert maps.dense().shape == (3, 25, 16, 16)
    with pytest.raises(DTypeError, match="descriptor"):
        as_descriptor(lambda x: x)
    with pytest.raises(ShapeError, match="patches"):
        desc.describe(torch.rand(3, 3, 16, 16))
    with pytest.raises(ValueRangeError, match="backend"):
        make_backend(FilterBankDescriptor(), "tensorrt")


def test_module_descriptor_leaves_the_training_mode_alone() -> None:
    net = SELCDescriptor().train()
    as_descriptor(torch.nn.Sequential(net))
    assert net.training


def test_device_and_dtype_follow_the_module_after_wrapping() -> None:
    net = SELCDescriptor()
    desc = as_descriptor(net)
    assert desc.dtype == torch.float32
    net.double()  # moved in place after wrapping: the descriptor follows
    assert desc.dtype == torch.float64 and desc.device == torch.device("cpu")
    maps = desc.describe(torch.rand(2, 1, 16, 16, dtype=torch.float64))
    assert maps.dtype == torch.float64
    assert ModuleDescriptor(torch.nn.Identity()).dtype == torch.float32  # no parameters: the defaults


def test_compile_buckets_are_few_and_cover_the_batch() -> None:
    sizes = [compile_bucket(n) for n in range(1, 5000)]
    assert all(b >= n for n, b in zip(range(1, 5000), sizes))
    assert sorted(set(sizes)) == [128, 256, 512, 1024, 2048, 3072, 4096, 5120]
    assert [compile_bucket(n) for n in (1, 128, 129, 256, 257, 600, 1024, 1025)] == [128] * 2 + [256] * 2 + [
        512,
        1024,
        1024,
        2048,
    ]


@pytest.mark.skipif(shutil.which("g++") is None, reason="torch.compile needs a C++ compiler")
def test_compile_does_not_recompile_within_its_buckets(caplog: pytest.LogCaptureFixture) -> None:
    from torch._dynamo.utils import counters

    torch.manual_seed(0)
    net = TinyDescriptor().eval()
    backend = make_backend(net, "compile")
    graphs = lambda: counters["stats"]["unique_graphs"]  # noqa: E731
    before = graphs()
    with caplog.at_level(logging.INFO, logger="kornia_selc.backends"), torch.inference_mode():
        for n in (5, 200):  # warm-up: buckets 128 and 256
            backend.describe(torch.rand(n, 1, 12, 12))
        warm = graphs()
        assert warm - before == 2
        for n in (1, 7, 127, 128, 129, 200, 256, 17, 2):
            x = torch.rand(n, 1, 12, 12)
            got = backend.describe(x).dense()
            assert got.shape == (n, 4, 12, 12)
            torch.testing.assert_close(got, net(x), atol=1e-5, rtol=0)
        assert graphs() == warm  # no new compile
        backend.describe(torch.rand(0, 1, 12, 12))  # an empty batch runs eagerly
        assert graphs() == warm
    compiles = [r.getMessage() for r in caplog.records if r.getMessage().startswith("compiling")]
    assert len(compiles) == 2 and "(128, 1, 12, 12)" in compiles[0] and "(256, 1, 12, 12)" in compiles[1]


def _count_exports(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    calls: list[int] = []
    real = torch.onnx.export

    def counting(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(torch.onnx, "export", counting)
    return calls


@pytest.mark.skipif(not HAVE_ONNX, reason="the onnx extra is not installed")
def test_onnx_export_is_cached_on_disk(
    onnx_cache: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    assert cache_dir() == onnx_cache
    exports = _count_exports(monkeypatch)
    torch.manual_seed(0)
    net = TinyDescriptor().eval()
    x = torch.rand(5, 1, 12, 12)
    with caplog.at_level(logging.INFO, logger="kornia_selc.backends"):
        first = make_backend(net, "onnxruntime").describe(x).dense()
        assert len(exports) == 1 and "exporting the descriptor to ONNX" in caplog.text
        files = sorted((onnx_cache / "onnx").iterdir())
        assert len(files) == 1 and files[0].suffix == ".onnx"  # no temporary file left
        assert str(files[0]) in caplog.text
        caplog.clear()
        again = make_backend(net, "onnxruntime").describe(x).dense()  # a new backend, as in a new run
        assert len(exports) == 1 and "from the cache" in caplog.text
    torch.testing.assert_close(first, net(x).detach(), atol=1e-5, rtol=0)
    torch.testing.assert_close(again, first, atol=0, rtol=0)
    make_backend(net, "onnxruntime").describe(torch.rand(3, 1, 16, 16))  # another patch size: its own export
    with torch.no_grad():
        net.conv.bias.add_(0.5)  # other weights: their own export
    moved = make_backend(net, "onnxruntime").describe(x).dense()
    assert len(exports) == 3 and len(list((onnx_cache / "onnx").iterdir())) == 3
    torch.testing.assert_close(moved, net(x).detach(), atol=1e-5, rtol=0)


@pytest.mark.skipif(not HAVE_ONNX, reason="the onnx extra is not installed")
def test_corrupt_onnx_cache_file_is_exported_again(onnx_cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    exports = _count_exports(monkeypatch)
    net = TinyDescriptor().eval()
    x = torch.rand(4, 1, 12, 12)
    make_backend(net, "onnxruntime").describe(x)
    (path,) = (onnx_cache / "onnx").iterdir()
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 3])  # a truncated file
    with pytest.warns(RuntimeWarning, match=f"cached ONNX export {path}.*exporting it again"):
        got = make_backend(net, "onnxruntime").describe(x).dense()
    assert len(exports) == 2 and path.read_bytes() == good
    torch.testing.assert_close(got, net(x).detach(), atol=1e-5, rtol=0)


@pytest.mark.skipif(not HAVE_ONNX, reason="the onnx extra is not installed")
def test_unwritable_onnx_cache_still_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("KORNIA_SELC_CACHE", str(blocker))
    net = TinyDescriptor().eval()
    x = torch.rand(4, 1, 12, 12)
    with pytest.warns(RuntimeWarning, match="cannot write the ONNX cache file"):
        got = make_backend(net, "onnxruntime").describe(x).dense()
    torch.testing.assert_close(got, net(x).detach(), atol=1e-5, rtol=0)


@pytest.mark.skipif(not HAVE_ONNX, reason="the onnx extra is not installed")
@pytest.mark.parametrize("runner", ["graph", "numba"])
def test_onnxruntime_runs_the_match_and_the_peak_search_in_one_call_each_and_agrees(
    net: SELCDescriptor, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture, runner: str
) -> None:
    """With numba the backend runs the match, the peak search and the norm map as compiled loops (one export:
    the levels of the network); without, as exported graphs (the network with its norm map, the match, the
    peak search)."""
    from kornia_selc import backends
    from kornia_selc.config import MatchConfig
    from kornia_selc.maps import DenseMaps
    from kornia_selc.matching import match_descriptors, match_maps, run_locate, run_match

    if runner == "numba" and not HAVE_NUMBA:
        pytest.skip("numba is not installed")
    monkeypatch.setattr(backends, "use_numba", lambda: runner == "numba")
    graphs = runner == "graph"
    backend = make_backend(net, "onnxruntime")
    cfg = MatchConfig(temperature=0.05)
    torch.manual_seed(1)
    scene = torch.rand(1, 1, 40, 40)
    exports = _count_exports(monkeypatch)
    with torch.inference_mode():
        for k in (1, 6):  # the export's batch is not fixed to the first one
            x0 = scene[..., 4:20, 4:20].expand(k, 1, 16, 16) + 0.01 * torch.rand(k, 1, 16, 16)
            x1 = torch.roll(x0, (1, 2), dims=(-2, -1))  # moved by (x=2, y=1): one clear peak
            maps0, maps1 = backend.describe(x0), backend.describe(x1)
            points0 = torch.full((k, 2), 7.0) + torch.rand(k, 2)
            with caplog.at_level(logging.INFO):
                got = run_match(backend, maps0, points0, maps1, cfg, mutual=True)
                anchors = maps0.sample(points0)
                found = run_locate(backend, anchors, maps1, cfg)
            ref = match_maps(maps0, points0, maps1, cfg, mutual=True)  # torch, after the export (no traced cache)
            assert set(got) == {"points1", "confidence", "margin", "points0_back"}
            for key in got:
                torch.testing.assert_close(got[key], ref[key], atol=1e-4, rtol=0)
            assert isinstance(float(ref["points1"].sum()), float)
            expected = match_descriptors(anchors, maps1, cfg)
            assert set(found) == {"points1", "confidence", "margin"}
            for key in found:
                torch.testing.assert_close(found[key], expected[key], atol=1e-4, rtol=0)
        exported = ("exporting the match to ONNX" in caplog.text, "exporting the peak search to ONNX" in caplog.text)
        assert exported == (graphs, graphs)
        assert "WARNING" not in caplog.text  # the exporter's own notes are not passed on
        assert len(exports) == (3 if graphs else 1)  # the descriptor, the match and the peak search, once each
        no_back = run_match(backend, maps0, points0, maps1, cfg, mutual=False)
        assert "points0_back" not in no_back and len(exports) == (3 if graphs else 1)
        torch.testing.assert_close(no_back["points1"], ref["points1"], atol=1e-4, rtol=0)
        # other peak settings: their own graph (the loops take them as arguments); maps it does not take: torch
        other = MatchConfig(temperature=0.02, subpixel="quadratic")
        quadratic = run_match(backend, maps0, points0, maps1, other, mutual=True)
        torch.testing.assert_close(
            quadratic["points1"], match_maps(maps0, points0, maps1, other)["points1"], atol=1e-4, rtol=0
        )
        assert len(exports) == (4 if graphs else 1)
        dense0, dense1 = DenseMaps(maps0.dense()), DenseMaps(maps1.dense())
        assert backend.match(dense0, points0, dense1, cfg, True) is None  # type: ignore[attr-defined]
        assert backend.locate(anchors, dense1, cfg) is None  # type: ignore[attr-defined]
        with pytest.raises(ShapeError, match="points"):  # torch's typed error, not the graph's
            run_match(backend, maps0, points0[:, :1], maps1, cfg, mutual=True)
        fallback = run_match(backend, dense0, points0, dense1, cfg, mutual=True)
        assert "similarity" in fallback
        torch.testing.assert_close(fallback["points1"], ref["points1"], atol=1e-4, rtol=0)
    # with a gradient to keep, torch matches
    source = torch.rand(2, 2, requires_grad=True)
    with torch.no_grad():
        m0, m1 = backend.describe(torch.rand(2, 1, 16, 16)), backend.describe(torch.rand(2, 1, 16, 16))
    assert backend.match(m0, source + 6.0, m1, cfg, True) is None  # type: ignore[attr-defined]


@pytest.mark.skipif(not HAVE_ONNX, reason="the onnx extra is not installed")
@pytest.mark.parametrize("runner", ["graph", "numba"])
def test_onnxruntime_runs_the_photometric_step_in_one_call_and_agrees(
    net: SELCDescriptor, monkeypatch: pytest.MonkeyPatch, runner: str
) -> None:
    """With numba the backend runs the step as its compiled loop (no export); without, as one exported graph."""
    from kornia_selc import backends
    from kornia_selc.photometric import photometric_refine, run_photometric, sample_windows

    if runner == "numba" and not HAVE_NUMBA:
        pytest.skip("numba is not installed")
    monkeypatch.setattr(backends, "use_numba", lambda: runner == "numba")
    backend = make_backend(net, "onnxruntime")
    torch.manual_seed(2)
    image = torch.nn.functional.avg_pool2d(torch.rand(1, 1, 40, 48), 5, 1, 2)
    moved = torch.roll(image, (1, -1), dims=(-2, -1))  # moved by (x=-1, y=1)
    exports = _count_exports(monkeypatch)
    with torch.inference_mode():
        for n in (1, 4):
            points0 = torch.rand(1, n, 2) * torch.tensor([28.0, 20.0]) + 10.0
            template = sample_windows(image, points0, 9)
            start = points0 + torch.tensor([-0.7, 1.2])
            got = run_photometric(backend, moved, start, template, 5, 0.5, 1.0)
            ref = photometric_refine(moved, start, template, 5, 0.5, 1.0)
            assert torch.equal(got["accepted"], ref["accepted"]) and bool(ref["accepted"].any())
            torch.testing.assert_close(got["points"], ref["points"], atol=1e-4, rtol=0)
            torch.testing.assert_close(got["ncc"], ref["ncc"], atol=1e-4, rtol=0)
        assert len(exports) == (runner == "graph")  # one graph for this window and settings, or none
        big = torch.nn.functional.avg_pool2d(torch.rand(1, 1, 72, 96), 5, 1, 2)  # another image size: the same graph
        big_points = torch.tensor([[[40.0, 30.0], [60.0, 50.0]]])
        big_template = sample_windows(torch.roll(big, (-1, 1), dims=(-2, -1)), big_points, 9)
        got = run_photometric(backend, big, big_points + 0.6, big_template, 5, 0.5, 1.0)
        ref = photometric_refine(big, big_points + 0.6, big_template, 5, 0.5, 1.0)
        torch.testing.assert_close(got["points"], ref["points"], atol=1e-4, rtol=0)
        assert torch.equal(got["accepted"], ref["accepted"]) and len(exports) == (runner == "graph")
        # what the graph does not take is refined in torch: two images, no points
        pair = torch.cat([moved, moved])
        two = run_photometric(backend, pair, start.expand(2, -1, -1), template.expand(2, -1, -1, -1))
        assert two["points"].shape == (2, n, 2) and len(exports) == (runner == "graph")
        assert backend.refine_photometric(moved, start[:, :0], template[:, :0], 5, 0.5, 1.0) is None  # type: ignore[attr-defined]
        with pytest.raises(ShapeError, match="points must have batch size 1"):  # torch's typed error, not the graph's
            run_photometric(backend, moved, start.expand(2, -1, -1), template.expand(2, -1, -1, -1))


@pytest.mark.skipif(not HAVE_ONNX, reason="the onnx extra is not installed")
def test_selc_export_pools_by_convolution_and_is_not_reused_for_other_code(
    net: SELCDescriptor, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The exported descriptor pools by depthwise convolution (no ``AveragePool`` node) and agrees with eager;
    its cache file names the code it was exported from, so an export of other code is made again."""
    import onnx

    from kornia_selc import backends

    backend = make_backend(net, "onnxruntime")
    _agree(backend, net)
    path = backend.run.cache_path(16, 16)  # type: ignore[attr-defined]
    kinds = [node.op_type for node in onnx.load(str(path)).graph.node]
    assert "AveragePool" not in kinds and kinds.count("Conv") == 2 * len(net.blocks) - 1
    monkeypatch.setattr(backends, "_descriptor_code", lambda: "other code")
    assert backend.run.cache_path(16, 16) != path  # type: ignore[attr-defined]
