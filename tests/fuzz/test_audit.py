"""The bad-input audit (tests/fuzz/audit.py) finds nothing silently wrong and nothing crashing."""

from __future__ import annotations

import pytest

from . import audit


# "faults" forks interpreters: tests/test_fork_safety.py covers those
@pytest.mark.parametrize("category", [c for c in audit.CATEGORIES if c != "faults"])
def test_audit_category_is_clean(category):
    bad = []
    n = 0
    for case in audit.CATEGORIES[category]():
        outcome, detail = audit.run(case)
        n += 1
        if outcome in ("silently wrong", "crash"):
            bad.append(f"[{outcome}] {case.name}: {detail}")
    assert n > 10
    assert not bad, "\n".join(bad)
