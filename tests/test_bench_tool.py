"""tools/bench.py's throughput measurement times the path the solver takes: straight from the
compiled kernel into the upper triangle for a block that is coloured, element matrices
otherwise."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from febkit.mechanics import kernels
from febkit.solver.assembly import SparsePattern

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    spec = importlib.util.spec_from_file_location("bench", ROOT / "tools" / "bench.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_small_block_is_timed_through_element_matrices():
    d = _bench().throughput(600, runs=1)
    assert d["ne"] == 8 * 8 * 9 and d["ndof"] == 3 * 9 * 9 * 10      # the nearest block
    assert d["direct"] is False                    # below PARALLEL_MIN_ELEMENTS: not coloured
    assert d["total_s"] > 0 and d["dof_per_s"] == pytest.approx(d["ndof"] / d["total_s"])
    assert d["fastest_s"] <= d["total_s"]


def test_coloured_block_is_timed_straight_from_the_kernel(monkeypatch):
    if not kernels.available():
        pytest.skip("numba kernels unavailable")
    monkeypatch.setattr(SparsePattern, "PARALLEL_MIN_ELEMENTS", 0)
    d = _bench().throughput(600, runs=1)
    assert d["direct"] is True and d["kernel"] is True


def test_header_names_the_mkl_threading_layer():
    from febkit.solver import linear

    s = _bench().mkl_threading()
    if not linear.pardiso_available():
        assert s == "no MKL"
    else:
        assert s.split()[0] in ("tbb", "default") and s.split()[0] == linear.THREADING["layer"]
