"""What one frame of the log holds: the contact network of the slope at one instant.

This module is the contract between the simulator (which fills frames), the log (which
stores them) and the monitor (which turns them into force-chain networks). It depends on
numpy only.

Conventions (SI throughout):

* particle ``id`` is the particle's index in the settled pile; it never changes during a run,
  so ``id`` identifies the same grain of soil in every frame;
* contact ``i < j`` are particle ids; walls and the plate are not particles and their
  contacts are not in the contact arrays (their forces appear on the plate channel);
* normal force ``fn`` is positive in compression (particles pushed apart) and negative in
  tension (a bond holding them together); ``fn = fn_contact + fn_bond`` where
  ``fn_contact >= 0`` is the Hertz-Mindlin part and ``fn_bond`` the parallel-bond part;
* ``ft`` is the magnitude of the tangential force (contact plus bond), N;
* ``bonded`` is 1 while an intact bond joins the pair, else 0 (stored as uint8);
* a pair is listed when the particles touch (overlap >= 0) or an intact bond joins them
  (a bond can act across a small gap).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

PARTICLE_FIELDS: dict[str, np.dtype] = {
    "id": np.dtype(np.int32),
    "x": np.dtype(np.float64),  # m
    "y": np.dtype(np.float64),  # m
    "vx": np.dtype(np.float64),  # m/s
    "vy": np.dtype(np.float64),  # m/s
    "omega": np.dtype(np.float64),  # rad/s, about z
    "radius": np.dtype(np.float64),  # m
}

CONTACT_FIELDS: dict[str, np.dtype] = {
    "i": np.dtype(np.int32),
    "j": np.dtype(np.int32),
    "fn": np.dtype(np.float64),  # N, + compression
    "fn_contact": np.dtype(np.float64),  # N, Hertz-Mindlin part (>= 0)
    "fn_bond": np.dtype(np.float64),  # N, parallel-bond part (+ compression, - tension)
    "ft": np.dtype(np.float64),  # N, magnitude of tangential force
    "bonded": np.dtype(np.uint8),  # 1 = intact bond
}


def _coerce(arrays: dict[str, Any], spec: dict[str, np.dtype], what: str) -> dict[str, np.ndarray]:
    missing = [k for k in spec if k not in arrays]
    if missing:
        raise ValueError(f"{what}: missing field(s) {', '.join(missing)}")
    out = {k: np.ascontiguousarray(arrays[k], dtype=spec[k]) for k in spec}
    n = {v.shape for v in out.values()}
    if len(n) != 1 or len(next(iter(n))) != 1:
        raise ValueError(f"{what}: fields must be 1-D arrays of one length, got shapes {sorted(n)}")
    return out


@dataclass(frozen=True)
class Particles:
    """Particle arrays of one frame, each shape ``(N,)``; see the module docstring for units."""

    id: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    omega: np.ndarray
    radius: np.ndarray

    @classmethod
    def from_arrays(cls, **arrays: Any) -> "Particles":
        return cls(**_coerce(arrays, PARTICLE_FIELDS, "particles"))

    def __len__(self) -> int:
        return int(self.id.shape[0])


@dataclass(frozen=True)
class Contacts:
    """Contact arrays of one frame, each shape ``(M,)``; see the module docstring for units."""

    i: np.ndarray
    j: np.ndarray
    fn: np.ndarray
    fn_contact: np.ndarray
    fn_bond: np.ndarray
    ft: np.ndarray
    bonded: np.ndarray

    @classmethod
    def from_arrays(cls, **arrays: Any) -> "Contacts":
        return cls(**_coerce(arrays, CONTACT_FIELDS, "contacts"))

    def __len__(self) -> int:
        return int(self.i.shape[0])


@dataclass(frozen=True)
class Frame:
    """One published frame.

    Attributes
    ----------
    index : int
        Frame number in the run, from 0.
    t : float
        Simulated time, s (loading starts at t = 0).
    particles, contacts
        The arrays described in the module docstring.
    extra : dict
        Fields a newer writer added that this version does not know (name -> array).
    """

    index: int
    t: float
    particles: Particles
    contacts: Contacts
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def check(self) -> "Frame":
        """Raise ``ValueError`` unless the frame keeps the contract; return it.

        Particle ids must be 0..N-1, each once (they index per-grain arrays: a negative id
        indexes from the end, and an id of 2e9 made the monitor allocate 9 GiB); positions
        and radii must be finite and radii > 0; contacts must name particles of the frame.
        The reader calls this for every frame it decodes: 0.11 ms for 1500 grains and 3500
        contacts, measured at load average 9.6 on 2 cores (the monitor's region II metrics take
        about 1.3 ms idle).
        """
        ids, n = self.particles.id, len(self.particles)
        if n and not np.array_equal(ids, _identity(n)):
            lo, hi = int(ids.min()), int(ids.max())
            if lo < 0 or hi >= n:
                raise ValueError(f"frame {self.index}: particle id {lo if lo < 0 else hi} is outside 0..{n - 1}")
            if np.unique(ids).size != n:  # (a permutation of 0..N-1 is fine)
                raise ValueError(f"frame {self.index}: particle ids repeat")
        p = self.particles
        # one sum per array: a NaN or inf anywhere makes it non-finite (the exact place is
        # looked up only then)
        for name in ("x", "y", "radius"):
            values = getattr(p, name)
            if not math.isfinite(float(np.add.reduce(values))) and not np.isfinite(values).all():
                raise ValueError(f"frame {self.index}: particle {name} not finite "
                                 f"(id {int(ids[np.flatnonzero(~np.isfinite(values))[0]])})")
        if n and not p.radius.min() > 0:
            raise ValueError(f"frame {self.index}: a particle radius is <= 0")
        if not math.isfinite(self.t):
            raise ValueError(f"frame {self.index}: time {self.t} is not finite")
        c = self.contacts
        if len(c) and (min(c.i.min(), c.j.min()) < 0 or max(c.i.max(), c.j.max()) >= n):
            raise ValueError(f"frame {self.index}: a contact names a particle outside 0..{n - 1}")
        return self


@functools.lru_cache(maxsize=4)
def _identity(n: int) -> np.ndarray:
    """0..n-1 as int32 (the ids of a frame of n grains), read-only and shared."""
    ids = np.arange(n, dtype=PARTICLE_FIELDS["id"])
    ids.flags.writeable = False
    return ids


# --- small scalar records, one per message on their JSON channels -------------------------


@dataclass(frozen=True)
class ProbeSample:
    """Mean velocity of the particles within the probe radius of point E, m/s."""

    t: float
    vx: float
    vy: float
    n: int  # particles averaged

    @classmethod
    def mean_of(cls, t: float, particles: "Particles", select: np.ndarray) -> "ProbeSample":
        """The mean velocity of the grains ``select`` picks (indices or a mask) at time ``t``;
        0 with ``n = 0`` when it picks none (an empty bin).

        >>> p = Particles.from_arrays(id=[0, 1], x=[0, 1], y=[0, 0], vx=[1.0, 3.0], vy=[0, 0],
        ...                           omega=[0, 0], radius=[1, 1])
        >>> ProbeSample.mean_of(0.5, p, np.array([True, True])).vx, ProbeSample.mean_of(0.5, p, np.array([], int)).n
        (2.0, 0)
        """
        vx, vy = particles.vx[select], particles.vy[select]
        if vx.size == 0:
            return cls(t=t, vx=0.0, vy=0.0, n=0)
        return cls(t=t, vx=float(vx.mean()), vy=float(vy.mean()), n=int(vx.size))


def near_point(x: np.ndarray, y: np.ndarray, xy: tuple[float, float], radius: float) -> np.ndarray:
    """Mask of the grains whose centres (``x``, ``y``, m) are within ``radius`` (m) of ``xy``:
    probe E's grains (at t = 0 for the followed reading, in every frame for the bin)."""
    return np.hypot(x - xy[0], y - xy[1]) <= radius


@dataclass(frozen=True)
class PlateSample:
    """The metal plate: centre x and bottom y (m) and the force the soil exerts on it (N)."""

    t: float
    x: float
    y: float
    fx: float
    fy: float


@dataclass(frozen=True)
class BondBreak:
    """One bond broke for good at time t; ``mode`` is ``"tension"`` or ``"shear"``; x, y in m."""

    t: float
    i: int
    j: int
    mode: str
    x: float
    y: float


@dataclass(frozen=True)
class BondCount:
    """Bond tally at time t: intact bonds and the breaks so far by mode."""

    t: float
    intact: int
    broken_tension: int
    broken_shear: int


@dataclass(frozen=True)
class RunEnd:
    """End-of-run marker: ``status`` is ``"finished"`` or ``"error"`` (then ``message`` says why)."""

    t: float
    frames: int
    status: str
    message: str = ""


#: Everything a log yields, in write order.
Record = Frame | ProbeSample | PlateSample | BondBreak | BondCount | RunEnd
