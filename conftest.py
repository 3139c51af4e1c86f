"""Shared pytest configuration: doctest namespace, the opt-in ``slow`` marker and the suite's backend."""

import os

import pytest
import torch

import kornia_selc

# The suite runs the descriptors eagerly unless a test picks a backend: ``backend="auto"`` would export each
# random-weight network of the tests to ONNX (seconds each); the backends' own tests cover the other choices.
os.environ.setdefault("KORNIA_SELC_BACKEND", "eager")


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--runslow", action="store_true", default=False, help="run tests marked slow")


def pytest_collection_modifyitems(config: pytest.Config, items: list) -> None:
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(autouse=True)
def _doctest_namespace(doctest_namespace: dict) -> None:
    torch.manual_seed(0)
    doctest_namespace["torch"] = torch
    for name in kornia_selc.__all__:
        doctest_namespace[name] = getattr(kornia_selc, name)
