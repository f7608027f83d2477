"""Shared test fixtures: the ../shared folder and small random Fields with missing values."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from maplang import Field, Grid

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"


def load_script(relpath: str):
    """Import a model or script file of the repository by path (once per test session), as
    the CLI finds models: no ``sys.path`` entry, a module name unique to the file. A script is
    also registered under its file name, so a sibling script that imports it by name (as it
    does when run from its folder) finds it."""
    path = (ROOT / relpath).resolve()
    name = "maplang_test_" + "_".join(path.relative_to(ROOT).with_suffix("").parts)
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        if path.parent.name == "scripts":
            sys.modules.setdefault(path.stem, module)
    return sys.modules[name]


def shared_path(*parts) -> Path:
    """Path under ../shared; skips the test (with the reason) when shared/ is absent."""
    p = SHARED.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"needs {p} (the ../shared folder beside the checkout)")
    return p


def make_grid(shape=(17, 23), cellsize=10.0, crs="EPSG:32633") -> Grid:
    return Grid.from_origin(500000.0, 4000000.0, cellsize, shape, crs=crs)


def random_scalar(rng, grid, mv_fraction=0.1, low=-10.0, high=10.0) -> Field:
    """Scalar Field with uniform values and about ``mv_fraction`` missing cells."""
    a = rng.uniform(low, high, grid.shape)
    a[rng.random(grid.shape) < mv_fraction] = np.nan
    return Field.from_numpy(a, like=grid)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def grid():
    return make_grid()
