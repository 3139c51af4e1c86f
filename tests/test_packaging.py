"""What a wheel carries: every module, the weights and their model card, the training recipes, the license,
the entry point and the runtime dependencies (tomli below Python 3.11, the ``onnx`` extra)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from kornia_selc.train.config import RECIPE_DIR, RECIPES, load_config

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> zipfile.ZipFile:
    """A wheel built (without build isolation, with the installed setuptools) from a copy of the sources."""
    setuptools = pytest.importorskip("setuptools")
    if int(setuptools.__version__.split(".")[0]) < 77:
        pytest.skip("building needs setuptools >= 77 (PEP 639 license metadata)")
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "kornia_selc", src / "kornia_selc", ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path_factory.mktemp("dist")
    code = f"import setuptools.build_meta as b; print(b.build_wheel({str(out)!r}))"
    proc = subprocess.run([sys.executable, "-c", code], cwd=src, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return zipfile.ZipFile(out / proc.stdout.strip().splitlines()[-1])


def test_wheel_holds_modules_weights_recipes_and_license(wheel: zipfile.ZipFile) -> None:
    names = set(wheel.namelist())
    modules = {p.relative_to(ROOT).as_posix() for p in (ROOT / "kornia_selc").rglob("*.py")}
    assert modules and modules <= names, sorted(modules - names)
    data = {
        "kornia_selc/py.typed",
        "kornia_selc/weights/selc.pt",
        "kornia_selc/weights/MODEL_CARD.md",
        *(f"kornia_selc/configs/{name}.toml" for name in RECIPES),
    }
    assert data <= names, sorted(data - names)
    assert {"tiny", "selc_synthetic", "kitti"} <= set(RECIPES)
    info = next(n.split("/")[0] for n in names if n.endswith(".dist-info/METADATA"))
    assert f"{info}/licenses/LICENSE" in names
    assert "Apache License" in wheel.read(f"{info}/licenses/LICENSE").decode()
    assert "kornia-selc = kornia_selc.cli:main" in wheel.read(f"{info}/entry_points.txt").decode()
    meta = wheel.read(f"{info}/METADATA").decode()
    assert "License-Expression: Apache-2.0" in meta
    assert 'Requires-Dist: tomli>=2.0; python_version < "3.11"' in meta  # the CLI imports it below 3.11
    for dist in ("onnx", "onnxscript", "onnxruntime"):
        assert any(
            line.startswith(f"Requires-Dist: {dist}>=") and 'extra == "onnx"' in line for line in meta.splitlines()
        )
    assert 'Requires-Dist: kornia-selc[onnx]; extra == "test"' in meta


def test_shipped_recipes_load_by_name_and_repository_path() -> None:
    assert RECIPE_DIR == ROOT / "kornia_selc" / "configs"
    for name in RECIPES:
        cfg = load_config(name)
        assert load_config(f"configs/{name}.toml") == cfg == load_config(RECIPE_DIR / f"{name}.toml")
    assert not (ROOT / "configs").exists()  # one copy of the recipes, inside the package
