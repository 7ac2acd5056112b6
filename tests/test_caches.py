"""spherekit's caches: byte budgets, one registry, `spherekit.clear_caches()`."""

from __future__ import annotations

import numpy as np
import pytest

import spherekit as sk
from spherekit._cache import LRUCache, nbytes_of
from spherekit.projections import ERP, PLAN_CACHE, Cubemap


def test_entry_count_and_recency():
    c = LRUCache(2)
    assert [c.get(k, lambda k=k: k * 10) for k in (1, 2, 1, 3)] == [10, 20, 10, 30]
    assert 1 in c and 3 in c and 2 not in c


def test_byte_budget_evicts_least_recent_and_skips_oversized_values():
    c = LRUCache(max_bytes=2000)
    built = []

    def make(n):
        built.append(n)
        return np.zeros(n, np.uint8)

    c.get("a", lambda: make(900))
    c.get("b", lambda: make(900))
    assert c.nbytes == 1800 and len(c) == 2
    c.get("a", lambda: make(900))                 # hit: "a" is now the most recent
    c.get("c", lambda: make(900))                 # evicts "b"
    assert "b" not in c and "a" in c and "c" in c and c.nbytes == 1800
    big = c.get("d", lambda: make(5000))          # returned, not stored (larger than the budget)
    assert big.size == 5000 and "d" not in c and c.nbytes == 1800
    assert built == [900, 900, 900, 5000]


def test_bad_limits_raise():
    for kw in ({"maxsize": -1}, {"max_bytes": 1.5}, {"max_bytes": True}):
        with pytest.raises(ValueError, match="must be None or an int"):
            LRUCache(**kw)


def test_nbytes_of_counts_arrays_once_through_containers_and_attributes():
    a = np.zeros(10)

    class Holder:
        def __init__(self):
            self.x, self.y, self.same = a, np.zeros(4, np.float32), a

    assert nbytes_of([a, {"k": a}, (Holder(),)]) == 80 + 16
    assert nbytes_of(np.zeros((3, 3))[:, 0]) == 24        # a view counts its own size
    torch = pytest.importorskip("torch")
    assert nbytes_of({"t": torch.zeros(5, dtype=torch.float64)}) == 40


def test_clear_caches_empties_every_registered_cache():
    mine = LRUCache(4)
    mine.get("k", lambda: 1)
    img = np.zeros((1, 8, 16), np.float32)
    sk.orthogonal_view(img)
    sk.erp_to_cubemap(img, 4)
    assert len(mine) == 1 and len(PLAN_CACHE) > 0
    sk.clear_caches()
    assert len(mine) == 0 and len(PLAN_CACHE) == 0
    assert "k" not in mine


def test_projection_grids_are_cached_and_rebuilt_after_clearing():
    sk.clear_caches()
    g1, v1 = sk.projection_grid(ERP(8, 16), Cubemap(4))
    g2, v2 = sk.projection_grid(ERP(8, 16), Cubemap(4))
    assert g1 is g2 and v1 is v2
    assert not v1.flags.writeable                               # cached masks are read-only
    sk.clear_caches()
    g3, _ = sk.projection_grid(ERP(8, 16), Cubemap(4))
    assert g3 is not g1
    np.testing.assert_array_equal(g3.x, g1.x)


def test_plan_cache_is_bounded_in_bytes(monkeypatch):
    sk.clear_caches()
    monkeypatch.setattr(PLAN_CACHE, "max_bytes", 20_000)
    img = np.zeros((1, 16, 32), np.float32)
    for S in (4, 5, 6, 7, 8, 9):
        sk.erp_to_cubemap(img, S)
        assert PLAN_CACHE.nbytes <= 20_000
    assert len(PLAN_CACHE) < 6                                  # the oldest plans were evicted
    sk.clear_caches()
