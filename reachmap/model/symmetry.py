"""Left-right mirror symmetry of a robot's arm kinematics in the body ground frame B.

Most mobile manipulators are built symmetric about the body's x-z plane (y = 0 in B). If
the arm is, the reflection M = diag(1, -1, 1) of a configuration's tool and camera poses
is again reachable, by the configuration ``signs * q``: a revolute joint whose axis lies in
the plane turns the other way (sign -1), one whose axis is normal to it the same way (+1).
:func:`mirror_signs` finds those signs from the chain at q = 0 and accepts them only if the
forward kinematics of random configurations confirm them to 1e-9 m.

The map builder uses mirrored witnesses only as *seeds* for the mirrored cells: each is
solved and checked like any other candidate (joint limits, the constraint at the cell
centre, collisions, the body's occlusion of the view), so a robot whose collision boxes,
joint limits or camera are not symmetric gets correct maps too, just fewer cells from
this step.

:func:`mirror_verdict` says *why* a robot is or is not symmetric (which joint is off the
plane or has a tilted axis, which frame does not mirror and by how much), and finds the
symmetry that holds up to a constant joint offset: a camera mounted turned about the
last joint's axis from a symmetric placement mirrors with ``s * q + offset``
(``offset`` non-zero on that joint only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from reachmap.maps import grid_index
from reachmap.model.kinematics import PRISMATIC, Chain, Frame, fk_batch

MIRROR = np.diag([1.0, -1.0, 1.0])  # reflection of B across its x-z plane


def _zero_axes(chain: Chain) -> tuple[np.ndarray, np.ndarray]:
    """Joint axes (nj, 3) and joint origins (nj, 3) [m] in B at q = 0."""
    nj = chain.nq
    R = np.zeros((nj, 3, 3))
    p = np.zeros((nj, 3))
    for j in range(nj):  # parents first
        k = chain.parent[j]
        Rp, pp = (chain.base_rot, chain.base_pos) if k < 0 else (R[k], p[k])
        R[j] = Rp @ chain.rot[j]
        p[j] = pp + Rp @ chain.pos[j]
    return np.einsum("jab,jb->ja", R, chain.axis), p


@dataclass(frozen=True)
class MirrorVerdict:
    """Whether an arm is mirror-symmetric about the x-z plane of B, and why.

    ``signs`` s (nq,) and ``offset`` o (nq,) [rad or m] satisfy pose(s * q + o) = M pose(q)
    (M = diag(1, -1, 1)) for the frames checked, when found (both None otherwise);
    ``offset`` is zero for a plain symmetry. ``reason`` is one line.
    """

    signs: np.ndarray | None
    offset: np.ndarray | None
    reason: str

    @property
    def symmetric(self) -> bool:
        """Symmetric with no offset (what the builder's mirror pass uses)."""
        return self.signs is not None and self.offset is not None and not np.any(self.offset)

    @property
    def with_offset(self) -> bool:
        """Symmetric only up to a non-zero constant joint offset."""
        return self.signs is not None and self.offset is not None and bool(np.any(self.offset))


def _vec(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:+.3f}" for x in v) + ")"


def _residuals(chain: Chain, frames: list[tuple[Frame, np.ndarray | None]], Q: np.ndarray,
               s: np.ndarray, o: np.ndarray) -> list[tuple[float, float]]:
    """Per frame: max position error [m] and max orientation error [rad] of the mirror
    over the configurations Q (n, nq)."""
    flip = np.diag([-1.0, 1.0, 1.0])
    out = []
    for frame, vec in frames:
        T = fk_batch(chain, frame, Q)
        Tm = fk_batch(chain, frame, Q * s + o)
        dp = float(np.max(np.linalg.norm(Tm[:, :3, 3] - T[:, :3, 3] @ MIRROR, axis=1)))
        if vec is None:  # all three axes, x flipped
            want = MIRROR @ T[:, :3, :3] @ flip
            got = Tm[:, :3, :3]
            c = (np.einsum("nij,nij->n", got, want) - 1.0) / 2.0
        else:
            want = T[:, :3, :3] @ vec @ MIRROR
            got = Tm[:, :3, :3] @ vec
            c = np.einsum("ni,ni->n", got, want)
        da = float(np.max(np.arccos(np.clip(c, -1.0, 1.0))))
        # arccos is blunt near 0: use the chord length, which is the error the check uses
        chord = float(np.max(np.abs(got - want)))
        out.append((dp, max(chord, da if da > 1e-6 else 0.0)))
    return out


def mirror_verdict(chain: Chain, frames: list[tuple[Frame, np.ndarray | None]],
                   n_check: int = 64, tol: float = 1e-9, seed: int = 0,
                   search_offset: bool = True) -> MirrorVerdict:
    """The mirror symmetry of ``chain`` for ``frames`` (as :func:`mirror_signs`), with the
    reason, and (``search_offset``) the symmetry up to a constant offset of one revolute
    joint when the plain one fails on the frames only.

    The offset is searched joint by joint, last first: a scan of [-180, 180) deg in 1 deg
    steps on 8 configurations, refined, then confirmed like the plain symmetry on
    ``n_check`` configurations to ``tol``.
    """
    names = chain.joint_names
    ax, org = _zero_axes(chain)
    off = np.abs(org[:, 1]) > tol
    if np.any(off):
        j = int(np.argmax(off))
        return MirrorVerdict(None, None, (
            f"joint {names[j]!r} is off the x-z plane of B at q = 0 (y = {org[j, 1]:+.4f} m, "
            f"{1000 * abs(org[j, 1]):.1f} mm)"))
    inplane = np.abs(ax[:, 1]) < 1e-9
    normal = np.abs(np.abs(ax[:, 1]) - 1.0) < 1e-9
    bad = ~(inplane | normal)
    if np.any(bad):
        j = int(np.argmax(bad))
        return MirrorVerdict(None, None, (
            f"joint {names[j]!r} has its axis {_vec(ax[j])} in B at q = 0, neither in the x-z "
            f"plane nor normal to it ({math.degrees(math.asin(min(1.0, abs(ax[j, 1])))):.1f} "
            "deg out of the plane)"))
    # reflection reverses orientation: a rotation about an in-plane axis mirrors to the
    # opposite rotation, one about the normal to the same; translations the other way round
    s = np.where(inplane, -1.0, 1.0)
    s = np.where(chain.jtype == PRISMATIC, -s, s)
    lo, hi = chain.lower, chain.upper
    rng = np.random.default_rng(seed)
    Q = rng.uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi), (n_check, chain.nq))
    zero = np.zeros(chain.nq)
    res = _residuals(chain, frames, Q, s, zero)
    if all(dp <= tol and da <= tol for dp, da in res):
        return MirrorVerdict(s, zero, (
            "joint origins on the x-z plane of B, axes in it or normal to it, and "
            + ", ".join(f"{f.name!r}" for f, _ in frames)
            + f" mirror (signs {' '.join(f'{int(v):+d}' for v in s)}; {n_check} "
            f"configurations to {tol:g})"))
    k = int(np.argmax([max(dp / 1e-3, da / 1e-3) for dp, da in res]))
    dp, da = res[k]
    why = (f"{frames[k][0].name!r} does not mirror: its mirrored pose is off by "
           f"{1000 * dp:.1f} mm and {math.degrees(da):.1f} deg"
           + (" (a frame turned about its axis, or placed off the plane)"
              if frames[k][1] is None else ""))
    if search_offset:
        found = _offset_search(chain, frames, Q, s, tol)
        if found is not None:
            j, o = found
            return MirrorVerdict(s, o, (
                f"symmetric up to a constant offset of joint {names[j]!r} by "
                f"{math.degrees(o[j]) if chain.jtype[j] != PRISMATIC else o[j]:+.1f} "
                f"{'deg' if chain.jtype[j] != PRISMATIC else 'm'}: s * q + offset mirrors "
                "every frame (a frame mounted turned about that joint from a symmetric "
                f"placement); without it {why}"))
    return MirrorVerdict(None, None, why)


def _offset_search(chain: Chain, frames: list[tuple[Frame, np.ndarray | None]],
                   Q: np.ndarray, s: np.ndarray, tol: float) -> tuple[int, np.ndarray] | None:
    """A revolute joint j and offset o (nq,), non-zero at j only, that mirror every frame
    on the configurations Q, or None."""
    from scipy.optimize import minimize_scalar

    few = Q[:8]
    grid = np.radians(np.arange(-180.0, 180.0, 1.0))
    for j in range(chain.nq - 1, -1, -1):
        if chain.jtype[j] == PRISMATIC:
            continue

        def cost(t: float, j: int = j, Qs: np.ndarray = few) -> float:
            o = np.zeros(chain.nq)
            o[j] = t
            return sum(dp + da for dp, da in _residuals(chain, frames, Qs, s, o))

        c = np.array([cost(t) for t in grid])
        t0 = float(grid[int(np.argmin(c))])
        if c.min() > 0.05:
            continue
        r = minimize_scalar(cost, bounds=(t0 - 0.02, t0 + 0.02), method="bounded",
                            options={"xatol": 1e-13})
        t = float(np.round(r.x / (np.pi / 2**20)) * (np.pi / 2**20))  # exact multiples
        for cand in (t, float(r.x)):
            o = np.zeros(chain.nq)
            o[j] = math.remainder(cand, 2 * math.pi)
            if abs(o[j]) < 1e-12:
                continue
            if all(dp <= tol and da <= tol for dp, da in _residuals(chain, frames, Q, s, o)):
                return j, o
    return None


def mirror_signs(chain: Chain, frames: list[tuple[Frame, np.ndarray | None]],
                 n_check: int = 64, tol: float = 1e-9, seed: int = 0) -> np.ndarray | None:
    """Joint signs s (nq,) with pose(s * q) = M pose(q) for every configuration, or None.

    Args:
        chain: the arm.
        frames: the frames that must mirror, each with the unit vector (3,) in the frame
            that must mirror to itself, or None for a camera optical frame (z forward,
            y down mirror to themselves; x right mirrors to -x: the image flips left-right).
        n_check: random configurations within the joint limits used to confirm the signs.
        tol: position [m] and direction tolerance of the confirmation.
        seed: random seed of those configurations.

    Returns:
        ``s`` with entries +-1, or None when the kinematics are not mirror-symmetric
        about y = 0 in B (:func:`mirror_verdict` says why).
    """
    v = mirror_verdict(chain, frames, n_check, tol, seed, search_offset=False)
    return v.signs if v.symmetric else None


def mirror_index(y: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """For a grid axis y (ny,) [m], the index of -y[j] on it, or -1 where -y[j] is off the
    grid or not a grid point, (ny,) int64."""
    return grid_index(-y, y, tol)
