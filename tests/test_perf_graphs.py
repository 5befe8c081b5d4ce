"""Graphs built once or in blocks equal the graphs built whole (geocage.reach.kernels)."""

from __future__ import annotations

import numpy as np
import pytest

import geocage.reach.kernels as kernels


def _masks():
    rng = np.random.default_rng(0)
    for shape in ((7, 9), (23, 17), (40, 41)):
        yield rng.random(shape) > 0.3


def _same_graph(a, b) -> None:
    np.testing.assert_array_equal(a.indptr, b.indptr)
    np.testing.assert_array_equal(a.indices, b.indices)
    np.testing.assert_array_equal(a.data, b.data)


@pytest.mark.parametrize("build", [kernels.corner_lattice_graph, kernels.centre_graph])
def test_blocked_assembly_equals_one_block(monkeypatch, build):
    for mask in _masks():
        whole = build(mask)  # one block: every node at once
        monkeypatch.setattr(kernels, "_ASSEMBLE_BLOCK", 7)
        blocked = build(mask)
        monkeypatch.setattr(kernels, "_ASSEMBLE_BLOCK", 1 << 18)
        _same_graph(whole, blocked)
        assert whole.nnz > 0
        # symmetric, as Dijkstra on it assumes
        assert abs(whole - whole.T).max() == 0


def test_lattice_is_kept_per_mask_and_rebuilt_when_it_changes():
    mask = np.ones((30, 30), dtype=bool)
    first = kernels.lattice_graph(mask)
    assert kernels.lattice_graph(mask.copy()) is first  # same bits, another array
    mask[10:20, 10:20] = False
    changed = kernels.lattice_graph(mask)
    assert changed is not first
    _same_graph(changed, kernels.corner_lattice_graph(mask))
    assert changed.nnz < first.nnz
