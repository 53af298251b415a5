"""Edge rules on hand-made frames."""

import numpy as np
import pytest

from monitor.network import (EDGE_RULES, PersistentContacts, keys_to_edges, make_edge_rule,
                             pair_keys)
from sim.frame import Contacts


def contacts(pairs, fn, bonded):
    m = len(pairs)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    fn = np.asarray(fn, dtype=float)
    return Contacts.from_arrays(i=pairs[:, 0], j=pairs[:, 1], fn=fn, fn_contact=np.maximum(fn, 0),
                                fn_bond=np.minimum(fn, 0), ft=np.zeros(m), bonded=bonded)


# pair:            (0,1) comp  (1,2) zero  (2,3) tension bond  (0,3) strong  (3,4) zero force bond
FRAME = contacts([(0, 1), (2, 1), (2, 3), (0, 3), (3, 4)], [1.0, 0.0, -2.0, 5.0, 0.0], [0, 0, 1, 0, 1])


@pytest.mark.parametrize("name, expected", [
    ("all", [(0, 1), (0, 3), (2, 3), (3, 4)]),           # force-carrying or bonded; (1,2) has no force
    ("compressive", [(0, 1), (0, 3)]),
    ("strong", [(0, 3)]),                                  # mean of compressive fn = 3 N
    ("bonds", [(2, 3), (3, 4)]),
])
def test_stateless_rules(name, expected):
    assert [tuple(e) for e in make_edge_rule(name).edges(FRAME).tolist()] == expected


def test_pairs_are_normalised_and_unique():
    c = contacts([(3, 1), (1, 3), (2, 0)], [1.0, 1.0, 1.0], [0, 0, 0])
    assert make_edge_rule("all").edges(c).tolist() == [[0, 2], [1, 3]]


def test_strong_network_with_no_compression_is_empty():
    c = contacts([(0, 1)], [-1.0], [1])
    assert len(make_edge_rule("strong").edges(c)) == 0


def test_persistent_needs_presence_in_each_of_last_k_frames():
    rule = make_edge_rule("persistent:3")
    assert isinstance(rule, PersistentContacts) and rule.frames == 3
    f1 = contacts([(0, 1), (1, 2), (2, 3)], [1, 1, 1], [0, 0, 0])
    f2 = contacts([(0, 1), (2, 3)], [1, 1, 1][:2], [0, 0])
    f3 = contacts([(0, 1), (1, 2), (2, 3)], [1, 1, 1], [0, 0, 0])
    f4 = contacts([(0, 1), (1, 2)], [1, 1], [0, 0])
    assert rule.edges(f1).tolist() == [[0, 1], [1, 2], [2, 3]]   # only one frame seen so far
    assert rule.edges(f2).tolist() == [[0, 1], [2, 3]]
    assert rule.edges(f3).tolist() == [[0, 1], [2, 3]]           # (1,2) missed frame 2
    assert rule.edges(f4).tolist() == [[0, 1]]                   # (1,2) missed f2, (2,3) gone now


def test_default_persistent_is_two_frames_over_all_contacts():
    rule = make_edge_rule("persistent")
    a = contacts([(0, 1), (1, 2)], [1.0, 0.0], [0, 1])   # (1,2) bonded without force: counts
    b = contacts([(0, 1), (1, 2)], [0.0, 0.0], [0, 1])   # (0,1) lost its force
    rule.edges(a)
    assert rule.edges(b).tolist() == [[1, 2]]


def test_rule_names_and_errors():
    for name in EDGE_RULES:
        assert make_edge_rule(name).name == name
    for bad in ("nope", "persistent:0", "persistent:x"):
        with pytest.raises(ValueError, match="unknown edge rule"):
            make_edge_rule(bad)
    with pytest.raises(ValueError):
        PersistentContacts(0)


def test_pair_keys_round_trip():
    rng = np.random.default_rng(1)
    i, j = rng.integers(0, 2**31 - 1, 100), rng.integers(0, 2**31 - 1, 100)
    e = keys_to_edges(pair_keys(i, j))
    assert (e[:, 0] == np.minimum(i, j)).all() and (e[:, 1] == np.maximum(i, j)).all()


def test_sorted_unique_equals_numpy():
    from monitor.network import sorted_unique
    rng = np.random.default_rng(3)
    for n in (0, 1, 2, 50, 1000):
        k = rng.integers(0, 40, n).astype(np.int64)
        assert sorted_unique(k).tolist() == np.unique(k).tolist()


def _persistent_by_intersection(frames_keys, k):
    """Independent reference: a pair is an edge when it is in this frame and in each of the
    k - 1 frames before it (fewer while fewer have been seen)."""
    out = []
    for n, keys in enumerate(frames_keys):
        window = frames_keys[max(0, n - k + 1):n + 1]
        out.append(sorted(set.intersection(*map(set, window))))
    return out


@pytest.mark.parametrize("k", [1, 2, 3, 7, 1000])
def test_persistent_equals_the_intersection_of_the_last_k_frames(k):
    rng = np.random.default_rng(k)
    pool = [(a, b) for a in range(8) for b in range(a + 1, 8)]
    frames = []
    for _ in range(40):  # contacts that come and go, some for good
        pick = [p for p in pool if rng.random() < (0.9 if p[0] < 3 else 0.5)]
        frames.append(contacts(pick, np.ones(len(pick)), np.zeros(len(pick), dtype=int)))
    rule = make_edge_rule(f"persistent:{k}")
    got = [[tuple(e) for e in rule.edges(f).tolist()] for f in frames]
    want_keys = _persistent_by_intersection([make_edge_rule("all").edge_keys(f).tolist() for f in frames], k)
    want = [[tuple(e) for e in keys_to_edges(np.array(w, dtype=np.int64)).tolist()] for w in want_keys]
    assert got == want
    assert sum(map(len, want)) > 0  # the frames keep some pairs for k frames at a time
