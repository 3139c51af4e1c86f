"""Inference backends agree with eager; a missing optional backend names the extra to install."""

import importlib.util
import shutil

import pytest
import torch
from _handmade import FilterBankDescriptor

from kornia_selc import DTypeError, SELCDescriptor, ShapeError, ValueRangeError, make_backend
from kornia_selc.backends import (
    BackendUnavailableError,
    DenseDescriptor,
    ModuleDescriptor,
    as_descriptor,
    default_backend,
)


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


@pytest.mark.skipif(importlib.util.find_spec("onnxruntime") is None, reason="the onnx extra is not installed")
def test_onnxruntime_agrees_and_exports_once_per_patch_size(net: SELCDescriptor) -> None:
    backend = make_backend(net, "onnxruntime")
    _agree(backend, net)
    _agree(backend, net)
    assert len(backend.run._sessions) == 1  # type: ignore[attr-defined]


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
    assert default_backend() == "eager"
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
