"""The expectation p(x_b,k1) = P[x_b,k1 in R_m(X_hat)] of eqs. (11)-(12).

MPOI model (decided here, used identically by the planners and by the simulation)
--------------------------------------------------------------------------------
The estimate of the MPOI is ``X_hat = X_w + u`` with ``u`` isotropic Gaussian,
``Sigma = sigma2 * I`` [m^2]. By default ``sigma2 = r_w`` numerically (paper V-A:
``Sigma_w = r_w I``), i.e. a standard deviation ``sqrt(r_w)`` of 0.45-0.55 m, which is
*larger* than the TROI radius. Paper III-B says the MPOI lies in the TROI, so by default
the Gaussian is **truncated to the TROI disc** ``|u| <= r_w`` (``truncation="troi"``): the
density is ``exp(-|u|^2 / (2 sigma2)) / Z`` inside the disc and zero outside. With
``truncation="none"`` the plain Gaussian is used (MPOIs may then lie outside the TROI).

Evaluators
----------
* Reference (any body pose, any region): an equal-weight deterministic quadrature of the
  MPOI distribution, a Vogel (golden-angle) spiral mapped through the exact inverse radial
  CDF: ``s_k = F^-1((k + 1/2) / n)``, ``theta_k = k * 2.39996...``. ``p`` is the fraction
  of nodes whose ``X_w + u_k`` is in R_m; the numba kernel runs over the poses on numba's
  thread count (:func:`_p_batch`).
  With the default 4096 nodes its error against the exact value is below 0.003 for the
  truncated model and 0.0045 for the untruncated one (measured maxima 0.0024 and 0.0031 on
  ring regions against :func:`ring_probability_exact` over 2000 random configurations;
  checked in ``tests/test_planning_expectation.py``).
* Fast path for maps: the distribution is rotation invariant, so ``p`` depends only on the
  TROI centre in B: ``p = (F_m * K)(X_w in B)`` with ``K`` the distribution's mass per grid
  cell. :func:`map_probability_grid` computes that convolution once per (radius, model);
  at lattice points it is the exact integral of the nearest-cell map (up to the 8x8
  sub-cell rule for ``K``), between lattice points it is interpolated bilinearly.
* Fast path for rings: :func:`ring_probability_exact`, a 1-D Gauss-Legendre integral over
  the MPOI radius of the closed-form angular fraction (error < 1e-8).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
from numba import njit

from reachmap._rows import run_rows
from reachmap.errors import ConfigError, InputError
from reachmap.runtime import configure

TRUNCATIONS = ("troi", "none")
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))  # [rad]
_TAIL = 1e-9  # mass ignored beyond the cut radius of an untruncated Gaussian [-]
QUADRATURE_ERROR_BOUND = 0.003  # max |p_quad - p_exact| at 4096 nodes, truncated model [-]
QUADRATURE_ERROR_BOUND_NONE = 0.0045  # the same for the untruncated Gaussian [-]


@dataclass(frozen=True)
class MPOIModel:
    """Distribution of the MPOI estimate X_hat around the TROI centre X_w.

    Attributes:
        sigma2: Variance per axis [m^2]; ``None`` means ``sigma2 = r_w`` (paper V-A).
        truncation: ``"troi"`` (truncated to the TROI disc, default) or ``"none"``.
        n_nodes: Number of nodes of the reference quadrature [-].
    """

    sigma2: float | None = None
    truncation: str = "troi"
    n_nodes: int = 4096

    def __post_init__(self) -> None:
        if self.sigma2 is not None:
            v = self.sigma2
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise ConfigError(f"mpoi: sigma2 must be a finite number > 0, got {v!r}")
        if self.truncation not in TRUNCATIONS:
            raise ConfigError(f"mpoi: truncation {self.truncation!r} is not one of "
                              f"{', '.join(TRUNCATIONS)}")
        if isinstance(self.n_nodes, bool) or not isinstance(self.n_nodes, int) \
                or self.n_nodes < 16:
            raise ConfigError(f"mpoi: n_nodes must be an integer >= 16, got {self.n_nodes!r}")

    def variance(self, r: float) -> float:
        """sigma^2 [m^2] for a TROI of radius ``r`` [m]."""
        return float(r) if self.sigma2 is None else float(self.sigma2)

    def support(self, r: float) -> float:
        """Radius [m] beyond which the density is zero (or beyond which lies 1e-9 of the mass)."""
        s2 = self.variance(r)
        if self.truncation == "troi":
            return float(r)
        return math.sqrt(-2.0 * s2 * math.log(_TAIL))

    def _z(self, r: float) -> float:
        """Probability mass of the untruncated Gaussian inside the support [-]."""
        if self.truncation == "none":
            return 1.0
        return -math.expm1(-r * r / (2.0 * self.variance(r)))

    def radial_quantile(self, u: np.ndarray, r: float) -> np.ndarray:
        """Inverse radial CDF: the radius s [m] with P[|X_hat - X_w| <= s] = u."""
        s2 = self.variance(r)
        return np.sqrt(-2.0 * s2 * np.log1p(-np.asarray(u, dtype=float) * self._z(r)))

    def sample(self, rng: np.random.Generator, center: np.ndarray, r: float,
               size: int) -> np.ndarray:
        """Draw ``size`` MPOIs [m], shape (size, 2), for a TROI (center (2,), radius r)."""
        s = self.radial_quantile(rng.random(size), r)
        th = rng.random(size) * (2.0 * math.pi)
        c = np.asarray(center, dtype=float)
        return np.stack([c[0] + s * np.cos(th), c[1] + s * np.sin(th)], axis=-1)

    def nodes(self, r: float, n: int | None = None) -> np.ndarray:
        """Equal-weight quadrature nodes u_k [m], shape (n, 2) (offsets from X_w)."""
        n = self.n_nodes if n is None else int(n)
        k = np.arange(n, dtype=float)
        s = self.radial_quantile((k + 0.5) / n, r)
        th = k * GOLDEN_ANGLE
        return np.ascontiguousarray(np.stack([s * np.cos(th), s * np.sin(th)], axis=-1))

    def radial_density(self, s: np.ndarray, r: float) -> np.ndarray:
        """Density of |X_hat - X_w| [1/m] at radii ``s`` [m] (integrates to 1)."""
        s = np.asarray(s, dtype=float)
        s2 = self.variance(r)
        f = s / s2 * np.exp(-s * s / (2.0 * s2)) / self._z(r)
        if self.truncation == "troi":
            f = np.where(s <= r, f, 0.0)
        return f

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON description (the ``mpoi_model`` key of the JSON contracts)."""
        return {
            "distribution": "isotropic gaussian around the TROI centre",
            "sigma2": "r_w" if self.sigma2 is None else self.sigma2,
            "sigma2_unit": "m^2",
            "truncation": "troi_disc" if self.truncation == "troi" else "none",
            "quadrature": {"kind": "vogel_spiral_equal_mass", "n_nodes": self.n_nodes,
                           "max_abs_error": QUADRATURE_ERROR_BOUND if self.truncation == "troi"
                           else QUADRATURE_ERROR_BOUND_NONE},
        }


@njit(cache=True, inline="always")
def _p_one(spec: tuple, px: float, py: float, pyaw: float, tx: float, ty: float,
           nodes: np.ndarray) -> float:
    """p for one pose: fraction of the nodes u_k (m, 2) with the pose in R_m(T + u_k)."""
    m = nodes.shape[0]
    kind, x0, y0, inv_h, f, ri2, ro2 = spec
    c = math.cos(pyaw)
    s = math.sin(pyaw)
    dx = tx - px
    dy = ty - py
    bx0 = c * dx + s * dy
    by0 = -s * dx + c * dy
    cnt = 0
    for q in range(m):
        ux = nodes[q, 0]
        uy = nodes[q, 1]
        bx = bx0 + c * ux + s * uy
        by = by0 - s * ux + c * uy
        if kind == 0:
            ti = (bx - x0) * inv_h + 0.5
            tj = (by - y0) * inv_h + 0.5
            if ti >= 0.0 and tj >= 0.0:
                i = int(ti)
                j = int(tj)
                if i < f.shape[0] and j < f.shape[1] and f[i, j] != 0:
                    cnt += 1
        else:
            d2 = bx * bx + by * by
            if ri2 <= d2 <= ro2:
                cnt += 1
    return cnt / m


@njit(cache=True, nogil=True)
def _p_rows(first: int, step: int, spec: tuple, poses: np.ndarray, tx: float, ty: float,
            nodes: np.ndarray, out: np.ndarray) -> None:
    """p for the poses k = first, first + step, ... of poses (n, 3): fraction of the nodes
    u_k (m, 2) with the pose in R_m(T+u_k); writes out (n,)."""
    for k in range(first, poses.shape[0], step):
        out[k] = _p_one(spec, poses[k, 0], poses[k, 1], poses[k, 2], tx, ty, nodes)


def _p_batch(spec: tuple, poses: np.ndarray, tx: float, ty: float,
            nodes: np.ndarray) -> np.ndarray:
    """p for each pose (n, 3) [m, m, rad] of the TROI centre (tx, ty) [m] and the nodes
    u_k (k, 2) [m], on numba's thread count (:func:`reachmap._rows.run_rows`); returns
    (n,). Unchecked: the poses must come from :func:`check_poses` and the nodes be a
    C-contiguous float64 (k, 2) array (:func:`probability_reference` does both)."""
    out = np.empty(poses.shape[0])
    run_rows(_p_rows, (spec, poses, tx, ty, nodes, out), poses.shape[0], min_rows=8)
    return out


def check_poses(body_poses: np.ndarray, what: str = "body pose") -> np.ndarray:
    """Validate body poses: finite, shape (3,) or (n, 3); returns float64 (n, 3) C-order."""
    p = np.asarray(body_poses, dtype=np.float64)
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"{what} must have shape (3,) or (n, 3), got {np.shape(body_poses)}")
    if not np.all(np.isfinite(p)):
        raise InputError(f"{what} must be finite numbers")
    return np.ascontiguousarray(p)


def check_troi(troi: np.ndarray) -> tuple[float, float, float]:
    """Validate a TROI (x, y, r) [m]: finite, r > 0."""
    t = np.asarray(troi, dtype=np.float64).reshape(-1)
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise InputError(f"TROI must be 3 finite numbers x, y, r, got {troi!r}")
    if t[2] <= 0:
        raise InputError(f"TROI radius must be > 0 m, got {t[2]}")
    return float(t[0]), float(t[1]), float(t[2])


def probability_reference(spec: tuple, body_poses: np.ndarray, troi: np.ndarray,
                          model: MPOIModel, nodes: np.ndarray | None = None) -> np.ndarray:
    """Reference evaluator of p(x_b) (eq. 12) for a region spec.

    Args:
        spec: R_m region spec (see ``_geometry``).
        body_poses: (x, y, yaw) [m, m, rad], shape (n, 3) or (3,).
        troi: (x_w, y_w, r_w) [m].
        model: MPOI distribution.
        nodes: Quadrature nodes (m, 2) [m]; default ``model.nodes(r_w)``.

    Returns:
        p [-], shape (n,).
    """
    configure()
    p = check_poses(body_poses)
    tx, ty, r = check_troi(troi)
    u = model.nodes(r) if nodes is None else np.ascontiguousarray(nodes, dtype=np.float64)
    return _p_batch(spec, p, tx, ty, u)


# ----------------------------------------------------------------------------- rings

def _angular_fraction(s: np.ndarray, rho: np.ndarray, a: float, b: float) -> np.ndarray:
    """Fraction of the circle |u| = s around X_w whose points lie at a..b from the body.

    ``rho`` is the body-to-X_w distance [m]; s and rho broadcast.
    """
    s, rho = np.broadcast_arrays(np.asarray(s, float), np.asarray(rho, float))
    den = 2.0 * rho * s
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = np.clip((a * a - rho * rho - s * s) / den, -1.0, 1.0)
        hi = np.clip((b * b - rho * rho - s * s) / den, -1.0, 1.0)
        frac = np.maximum(np.arccos(lo) - np.arccos(hi), 0.0) / math.pi
    deg = den <= 1e-300
    if np.any(deg):
        dd = (rho + s)[deg]
        frac = np.where(deg, 0.0, frac)
        frac[deg] = ((dd >= a) & (dd <= b)).astype(float)
    return frac


@cache
def _gauss_legendre() -> tuple[np.ndarray, np.ndarray]:
    """96-point Gauss-Legendre nodes and weights on [-1, 1] (computed on first use)."""
    return np.polynomial.legendre.leggauss(96)


def ring_probability_exact(rho: np.ndarray, r: float, model: MPOIModel,
                           rm_in: float, rm_out: float) -> np.ndarray:
    """p for ring regions as a function of the body-to-TROI-centre distance.

    ``p(rho) = int_0^R f(s) A(s, rho) ds`` with f the radial density of the MPOI model and
    A the closed-form angular fraction; piecewise Gauss-Legendre (96 nodes per piece,
    pieces split at the kinks s = |rho +- rm_in|, |rho +- rm_out|). Error < 1e-8.

    Args:
        rho: Distances [m], shape (n,).
        r: TROI radius [m].
        model: MPOI distribution.
        rm_in, rm_out: Inner and outer radius of R_m [m].

    Returns:
        p [-], shape (n,).
    """
    configure()
    rho = np.atleast_1d(np.asarray(rho, dtype=float))
    smax = model.support(r)
    gl_x, gl_w = _gauss_legendre()
    out = np.empty(len(rho))
    for k, d in enumerate(rho):
        br = np.array([0.0, smax, abs(d - rm_in), d + rm_in, abs(d - rm_out), d + rm_out])
        br = np.unique(np.clip(br, 0.0, smax))
        tot = 0.0
        for lo, hi in zip(br[:-1], br[1:], strict=True):
            if hi - lo <= 0:
                continue
            s = 0.5 * (hi - lo) * gl_x + 0.5 * (hi + lo)
            w = 0.5 * (hi - lo) * gl_w
            tot += float(np.sum(w * model.radial_density(s, r) *
                                _angular_fraction(s, d, rm_in, rm_out)))
        out[k] = min(max(tot, 0.0), 1.0)
    return out


# ------------------------------------------------------------------------------ maps

@dataclass(frozen=True)
class ProbabilityGrid:
    """p on a lattice of TROI-centre positions in B (the fast path for maps).

    ``p[i, j]`` is p for a TROI centred at ``(x0 + i h, y0 + j h)`` in B.
    """

    x0: float  # first lattice x [m]
    y0: float  # first lattice y [m]
    h: float  # lattice step [m]
    p: np.ndarray  # [-], shape (nx', ny')

    def at(self, points_b: np.ndarray) -> np.ndarray:
        """p at TROI centres ``points_b`` (n, 2) in B [m]; bilinear, exact on the lattice."""
        pts = np.atleast_2d(np.asarray(points_b, dtype=float))
        fi = (pts[:, 0] - self.x0) / self.h
        fj = (pts[:, 1] - self.y0) / self.h
        ri, rj = np.rint(fi), np.rint(fj)
        nx, ny = self.p.shape
        if np.abs(fi - ri).max() < 1e-6 and np.abs(fj - rj).max() < 1e-6:  # lattice points
            ii, jj = ri.astype(np.int64), rj.astype(np.int64)
            ok = (ii >= 0) & (ii < nx) & (jj >= 0) & (jj < ny)
            out = np.zeros(len(pts))
            out[ok] = self.p[ii[ok], jj[ok]]
            return out
        fi = np.where(np.abs(fi - ri) < 1e-6, ri, fi)
        fj = np.where(np.abs(fj - rj) < 1e-6, rj, fj)
        i0 = np.floor(fi).astype(np.int64)
        j0 = np.floor(fj).astype(np.int64)
        ti, tj = fi - i0, fj - j0
        p = self.p

        def g(i: np.ndarray, j: np.ndarray) -> np.ndarray:  # p, and 0 off the lattice
            ok = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
            return np.where(ok, p[np.clip(i, 0, nx - 1), np.clip(j, 0, ny - 1)], 0.0)

        v = ((1 - ti) * (1 - tj) * g(i0, j0) + ti * (1 - tj) * g(i0 + 1, j0)
             + (1 - ti) * tj * g(i0, j0 + 1) + ti * tj * g(i0 + 1, j0 + 1))
        return np.clip(v, 0.0, 1.0)


def cell_masses(h: float, r: float, model: MPOIModel, sub: int = 8) -> np.ndarray:
    """Probability mass of the MPOI offset u in each lattice cell, shape (2a+1, 2a+1).

    Cell (a + i, a + j) is the square of side h centred at (i h, j h). Cells entirely
    inside the support get the exact Gaussian mass (product of erf differences); cells cut
    by the truncation circle use an ``sub x sub`` midpoint rule; the result is normalised to
    sum 1 (that is the truncation's normalisation).
    """
    from scipy.special import erf  # imported here: scipy costs 0.2-0.6 s at start-up

    R = model.support(r)
    a = _half_width(h, R)
    s = math.sqrt(model.variance(r))
    c = np.arange(-a, a + 1, dtype=float)
    e = erf((np.append(c - 0.5, a + 0.5) * h) / (s * math.sqrt(2.0)))
    m1 = 0.5 * np.diff(e)  # 1-D cell masses of N(0, s^2)
    k = m1[:, None] * m1[None, :]
    if model.truncation == "troi":
        ax = np.abs(c) * h
        near = np.maximum(ax - 0.5 * h, 0.0)
        far = ax + 0.5 * h
        inside = far[:, None] ** 2 + far[None, :] ** 2 <= R * R
        outside = near[:, None] ** 2 + near[None, :] ** 2 > R * R
        cut = ~inside & ~outside
        k = np.where(inside, k, 0.0)
        ii, jj = np.nonzero(cut)
        off = ((np.arange(sub) + 0.5) / sub - 0.5) * h
        gx = c[ii][:, None, None] * h + off[None, :, None]
        gy = c[jj][:, None, None] * h + off[None, None, :]
        r2 = gx * gx + gy * gy
        dens = np.exp(-r2 / (2.0 * s * s)) / (2.0 * math.pi * s * s) * (r2 <= R * R)
        k[ii, jj] = dens.sum(axis=(1, 2)) * (h / sub) ** 2
    return k / k.sum()


def _half_width(h: float, support: float) -> int:
    """Half width a [cells] of the cell-mass kernel for a lattice step h and a support [m]."""
    return int(math.ceil(support / h + 0.5))


class MapConvolver:
    """``p = F_m * K`` on the R_m lattice by FFT, the map's transform kept between radii.

    The arithmetic is that of ``scipy.signal.fftconvolve(F, K, mode="same")`` on the map
    padded by the kernel's half width ``a`` (``scipy.fft.rfftn`` of both at the next fast
    length of the full size, product, ``irfftn``, centred crop): the same numbers bit for
    bit, without importing ``scipy.signal`` (about 1.3 s) and with the transform of the
    padded map computed once per ``a`` instead of once per TROI radius (a third of the
    work of each radius).

    Args:
        x, y: R_m cell centres in B [m], shapes (nx,), (ny,).
        feasible: R_m grid, bool (nx, ny).
        keep: Number of map transforms kept (one per kernel half width) [-].
    """

    def __init__(self, x: np.ndarray, y: np.ndarray, feasible: np.ndarray,
                 keep: int = 16) -> None:
        self.x0 = float(x[0])
        self.y0 = float(y[0])
        self.h = float(x[1] - x[0])
        self.feasible = np.asarray(feasible, dtype=float)
        self._keep = int(keep)
        self._spectra: OrderedDict[int, tuple[list[int], list[int], np.ndarray]] = \
            OrderedDict()

    def _map_spectrum(self, a: int) -> tuple[list[int], list[int], np.ndarray]:
        """(padded map shape, FFT shape, rfftn of the padded map) for half width a."""
        from scipy import fft as sp_fft

        hit = self._spectra.get(a)
        if hit is None:
            f = np.pad(self.feasible, a)
            s1 = list(f.shape)
            shape = [s1[i] + 2 * a for i in range(2)]  # full size: s1 + (2a + 1) - 1
            fshape = [sp_fft.next_fast_len(n, True) for n in shape]
            hit = (s1, fshape, sp_fft.rfftn(f, fshape, axes=[0, 1]))
            self._spectra[a] = hit
            if len(self._spectra) > self._keep:
                self._spectra.popitem(last=False)
        else:
            self._spectra.move_to_end(a)
        return hit

    def grid(self, r: float, model: MPOIModel) -> ProbabilityGrid:
        """p on the lattice padded by the support, for a TROI radius r [m]."""
        from scipy import fft as sp_fft

        k = cell_masses(self.h, r, model)
        a = (k.shape[0] - 1) // 2
        s1, fshape, sp1 = self._map_spectrum(a)
        sp2 = sp_fft.rfftn(k, fshape, axes=[0, 1])
        ret = sp_fft.irfftn(sp1 * sp2, fshape, axes=[0, 1])
        full = [s1[i] + k.shape[i] - 1 for i in range(2)]
        ret = ret[:full[0], :full[1]]
        i0, j0 = (full[0] - s1[0]) // 2, (full[1] - s1[1]) // 2
        p = ret[i0:i0 + s1[0], j0:j0 + s1[1]].copy()  # "same": the centre (k is symmetric)
        return ProbabilityGrid(self.x0 - a * self.h, self.y0 - a * self.h, self.h,
                               np.clip(p, 0.0, 1.0))


def map_probability_grid(x: np.ndarray, y: np.ndarray, feasible: np.ndarray, r: float,
                         model: MPOIModel) -> ProbabilityGrid:
    """Convolve the R_m grid with the MPOI cell masses: p for TROI centres at lattice points.

    Args:
        x, y: R_m cell centres in B [m], shapes (nx,), (ny,).
        feasible: R_m grid, bool (nx, ny).
        r: TROI radius [m].
        model: MPOI distribution (isotropic).

    Returns:
        ProbabilityGrid on the R_m lattice padded by the support of the distribution.
        :class:`MapConvolver` computes the same grid and keeps the map's transform for
        the next radius.
    """
    configure()
    return MapConvolver(x, y, feasible, keep=1).grid(r, model)
