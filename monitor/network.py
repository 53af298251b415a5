"""Frame -> force-chain network: which contacts of a frame become edges, by named rule.

Nodes are particles (by their permanent ``id``); edges are undirected and unweighted, as in
the paper (section 2.2). A rule looks only at the contact arrays of :mod:`sim.frame`:

``all``
    every listed pair that carries a normal force or holds an intact bond
    (``fn != 0`` or ``bonded``) -- the paper's "normal force chain network";
``compressive``
    pairs in compression, ``fn > 0`` (a bond in tension is not a force chain link);
``strong``
    Radjai's strong network: ``fn`` above the mean normal force of the frame's compressive
    contacts (the mean is over ``fn > 0`` so that bonds in tension do not pull it down);
``bonds``
    intact bonds only (``bonded == 1``), whatever the force;
``persistent`` / ``persistent:K``
    pairs that pass the ``all`` rule in each of the last K frames (default K = 2), which
    filters out loose debris that makes and breaks contacts every frame. Until K frames have
    been seen, "the last K" means all frames seen so far.

The default is ``persistent`` (K = 2): it is the paper's contact network, so it sees new
contacts made by the plate's squeeze (the paper's rising clustering) as well as bonds that
break, while the one-frame flicker of debris -- which made a prototype's all-contact metrics
noisy -- is removed. See ``docs/monitor.md``.

Examples
--------
>>> import numpy as np
>>> from sim.frame import Contacts
>>> c = Contacts.from_arrays(i=[0, 0, 1], j=[1, 2, 2], fn=[2.0, -1.0, 0.5],
...     fn_contact=[2.0, 0.0, 0.5], fn_bond=[0.0, -1.0, 0.0], ft=[0, 0, 0], bonded=[0, 1, 0])
>>> make_edge_rule("compressive").edges(c).tolist()
[[0, 1], [1, 2]]
>>> make_edge_rule("bonds").edges(c).tolist()
[[0, 2]]
"""

from __future__ import annotations

import numpy as np

from sim.frame import Contacts

#: The rule used when none is named.
DEFAULT_EDGE_RULE = "persistent"

_KEY_SHIFT = np.int64(32)


def pair_keys(i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """One int64 key per unordered pair (min id in the high 32 bits), shape ``(M,)``."""
    a = np.minimum(i, j).astype(np.int64)
    b = np.maximum(i, j).astype(np.int64)
    return (a << _KEY_SHIFT) | b


def sorted_unique(keys: np.ndarray) -> np.ndarray:
    """``np.unique`` for int64 keys by sort-and-compare (np.unique was 100x slower here)."""
    s = np.sort(keys)
    if len(s) < 2:
        return s
    keep = np.empty(len(s), dtype=bool)
    keep[0] = True
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    return s[keep]


def keys_to_edges(keys: np.ndarray) -> np.ndarray:
    """Inverse of :func:`pair_keys`: ``(E, 2)`` int64 array of ``(i, j)`` with ``i < j``."""
    keys = np.asarray(keys, dtype=np.int64)
    return np.column_stack((keys >> _KEY_SHIFT, keys & np.int64(0xFFFFFFFF)))


class EdgeRule:
    """Base of the edge rules: ``edges(contacts)`` gives the frame's network edges.

    Subclasses implement :meth:`mask`; stateful rules also override :meth:`edges`.
    """

    name = "base"

    def mask(self, contacts: Contacts) -> np.ndarray:
        """Which contacts are edges, ``(M,)`` bool."""
        raise NotImplementedError

    def edge_keys(self, contacts: Contacts) -> np.ndarray:
        """Sorted unique pair keys of the edges (see :func:`pair_keys`), ``(E,)`` int64."""
        m = self.mask(contacts)
        return sorted_unique(pair_keys(contacts.i[m], contacts.j[m]))

    def edges(self, contacts: Contacts) -> np.ndarray:
        """Edges as ``(E, 2)`` int64 particle ids, ``i < j``, sorted."""
        return keys_to_edges(self.edge_keys(contacts))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


class AllContacts(EdgeRule):
    """Every pair carrying a normal force, and every intact bond."""

    name = "all"

    def mask(self, contacts: Contacts) -> np.ndarray:
        return (contacts.fn != 0) | (contacts.bonded != 0)


class CompressiveContacts(EdgeRule):
    """Pairs in compression, ``fn > 0``."""

    name = "compressive"

    def mask(self, contacts: Contacts) -> np.ndarray:
        return contacts.fn > 0


class StrongNetwork(EdgeRule):
    """Compressive pairs with ``fn`` above the mean of the frame's compressive ``fn``."""

    name = "strong"

    def mask(self, contacts: Contacts) -> np.ndarray:
        compressive = contacts.fn > 0
        if not compressive.any():
            return compressive
        return contacts.fn > contacts.fn[compressive].mean()


class IntactBonds(EdgeRule):
    """Intact bonds only."""

    name = "bonds"

    def mask(self, contacts: Contacts) -> np.ndarray:
        return contacts.bonded != 0


class PersistentContacts(EdgeRule):
    """Pairs that pass ``base`` in each of the last ``frames`` frames (this one included).

    Parameters
    ----------
    frames : int
        K >= 1, the number of consecutive frames a pair must be present in.
    base : EdgeRule, optional
        The per-frame rule (default :class:`AllContacts`).
    """

    def __init__(self, frames: int = 2, base: EdgeRule | None = None):
        if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
            raise ValueError(f"frames must be an integer >= 1, got {frames!r}")
        self.frames = frames
        self.base = base if base is not None else AllContacts()
        self.name = "persistent" if frames == 2 else f"persistent:{frames}"
        # each pair's run of consecutive frames (capped at K), so a frame costs the same for any K
        self._keys = np.empty(0, dtype=np.int64)
        self._runs = np.empty(0, dtype=np.int64)
        self._seen = 0  # frames so far: before K of them, a pair needs every frame seen

    def edge_keys(self, contacts: Contacts) -> np.ndarray:
        keys = self.base.edge_keys(contacts)
        if len(self._keys):
            at = np.searchsorted(self._keys, keys)
            np.minimum(at, len(self._keys) - 1, out=at)
            runs = np.where(self._keys[at] == keys, np.minimum(self._runs[at] + 1, self.frames), 1)
        else:
            runs = np.ones(len(keys), dtype=np.int64)
        self._keys, self._runs = keys, runs
        self._seen = min(self._seen + 1, self.frames)
        return keys[runs >= self._seen]

    def mask(self, contacts: Contacts) -> np.ndarray:  # pragma: no cover - stateful
        raise TypeError("PersistentContacts depends on earlier frames; use edges()")


_STATELESS = {r.name: r for r in (AllContacts, CompressiveContacts, StrongNetwork, IntactBonds)}

#: The rule names :func:`make_edge_rule` accepts (``persistent:K`` for any K >= 1 too).
EDGE_RULES = (*_STATELESS, "persistent")


def make_edge_rule(name: str) -> EdgeRule:
    """A fresh rule object from its name (``all``, ``compressive``, ``strong``, ``bonds``,
    ``persistent`` or ``persistent:K``).

    Raises
    ------
    ValueError
        Unknown name; the message lists the known ones.
    """
    key = str(name).strip().lower()
    if key in _STATELESS:
        return _STATELESS[key]()
    if key == "persistent":
        return PersistentContacts(2)
    if key.startswith("persistent:"):
        try:
            k = int(key.partition(":")[2])
        except ValueError:
            k = 0
        if k >= 1:
            return PersistentContacts(k)
    raise ValueError(f"unknown edge rule {name!r} (use {', '.join(EDGE_RULES)} or persistent:K)")
