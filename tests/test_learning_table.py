"""benchmarks/learning_table.py: the permutation test behind "central critic measurably ahead"."""

from __future__ import annotations

import math

import pytest
from bench_scripts import load

learning_table = load("learning_table")


def test_permutation_p_by_hand():
    # 3 vs 3 runs: 20 splits; only the observed one has a difference >= 2 -> p = 1/20
    assert learning_table.permutation_p([1.0, 2.0, 3.0], [0.0, 0.0, 0.0]) == pytest.approx(1 / 20)
    # reversed: every split is at least as extreme as the worst one -> p = 1
    assert learning_table.permutation_p([0.0, 0.0, 0.0], [1.0, 2.0, 3.0]) == 1.0
    # lower is better (collisions): the same data counts the other way
    p = learning_table.permutation_p([0.0] * 3, [1.0, 2.0, 3.0], higher_is_better=False)
    assert p == pytest.approx(1 / 20)
    # identical groups (observed difference 0): of the 6 splits of [1, 0, 1, 0] only {0, 0} vs {1, 1}
    # is below it
    p = learning_table.permutation_p([1.0, 0.0], [1.0, 0.0])
    assert p == pytest.approx(5 / math.comb(4, 2))


def test_permutation_p_sampled_when_too_many_splits():
    a, b = [1.0] * 12, [0.0] * 12  # C(24, 12) = 2.7M splits > limit: sampled, seeded
    p = learning_table.permutation_p(a, b, limit=20_000)
    assert p < 1e-3 and p == learning_table.permutation_p(a, b, limit=20_000)
