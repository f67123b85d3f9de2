"""Seeded derangements (study.stimuli.derangement): no fixed point, a permutation, reproducible, uniform."""

from __future__ import annotations

import itertools
from collections import Counter

import pytest

from study.stimuli.derangement import check_derangement, cycles, random_derangement


@pytest.mark.parametrize("n", [2, 3, 4, 8, 20])
def test_no_fixed_point_and_a_permutation(n):
    items = [f"clip_{i}" for i in range(n)]
    for seed in range(50):
        d = random_derangement(items, seed)
        assert sorted(d) == sorted(items) and sorted(d.values()) == sorted(items)
        assert all(k != v for k, v in d.items())


def test_same_seed_same_pairing_other_seed_other_pairing():
    items = [f"c{i}" for i in range(8)]
    assert random_derangement(items, 7) == random_derangement(items, 7)
    assert len({tuple(random_derangement(items, s).values()) for s in range(20)}) > 10


def test_uniform_over_all_derangements_of_four():
    # D(4) = 9 derangements of 4 items (subfactorial, by hand: 4! (1 - 1 + 1/2 - 1/6 + 1/24) = 9)
    items = ["a", "b", "c", "d"]
    all_der = [p for p in itertools.permutations(items) if all(x != y for x, y in zip(items, p, strict=True))]
    assert len(all_der) == 9
    counts = Counter(tuple(random_derangement(items, s).values()) for s in range(1800))
    assert set(counts) == set(all_der)
    # 200 expected each; binomial sd ~ 13.3, so 140..260 is beyond 4.5 sd
    assert all(140 < c < 260 for c in counts.values()), counts


def test_two_items_swap():
    assert random_derangement(["x", "y"], 0) == {"x": "y", "y": "x"}


def test_errors():
    with pytest.raises(ValueError, match="at least 2"):
        random_derangement(["a"], 0)
    with pytest.raises(ValueError, match="distinct"):
        random_derangement(["a", "a"], 0)
    with pytest.raises(ValueError, match="paired with itself"):
        check_derangement({"a": "a", "b": "c", "c": "b"}, ["a", "b", "c"])
    with pytest.raises(ValueError, match="not a permutation"):
        check_derangement({"a": "b", "b": "a", "c": "a"}, ["a", "b", "c"])
    with pytest.raises(ValueError, match="not the experiment's clips"):
        check_derangement({"a": "b", "b": "a"}, ["a", "b", "c"])
    # the paper's example shape: body 1 gets the face of body 2, 2 of 5, and so on
    assert check_derangement({"1": "2", "2": "5", "5": "1"}, ["1", "2", "5"]) == {"1": "2", "2": "5", "5": "1"}


def test_cycles():
    assert cycles({"a": "b", "b": "a", "c": "d", "d": "e", "e": "c"}) == [["a", "b"], ["c", "d", "e"]]
