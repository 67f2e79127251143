"""Problem types I-IV of the paper (IV-C), read off the two maps for one TROI radius.

Both maps are indexed by the target position in the body ground frame B, so for one body
yaw a body pose is in R_o(TROI) ∩ R_m(MPOI) exactly when the TROI centre, expressed in B,
is a cell of F_o ∩ (F_m - offset), where F_o, F_m are the feasible cells and ``offset``
the MPOI's position relative to the TROI centre (in B). The paper's rings are the
yaw-averaged picture of the same sets. With A = cell area:

* Type II: the overlap is significant (at least ``min_overlap`` of the smaller set) and
  neither set contains the other (each keeps at least ``min_own`` of itself outside).
* Type I: negligible overlap and F_m lies inside the holes of F_o (R_m within R_o's inner
  boundary); Type III: the same with the roles swapped.
* Type IV: negligible overlap and the MPOI lies outside the TROI (|offset| > r).
* Anything else is reported as ``"nested"`` (overlap but one set contains the other) or
  ``"disjoint"`` with the numbers, never forced into a type.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from reachmap.maps import ReachMap


@dataclass(frozen=True)
class ProblemType:
    """Result of :func:`classify`."""

    type: str  # "I", "II", "III", "IV", "nested" or "disjoint"
    r: float  # TROI radius used [m] (the map layer's radius)
    area_o: float  # area of R_o [m^2]
    area_m: float  # area of R_m [m^2]
    area_overlap: float  # area of R_o ∩ R_m [m^2]
    frac_m_in_o: float  # share of R_m inside R_o [-]
    frac_o_in_m: float  # share of R_o inside R_m [-]
    explanation: str

    def to_dict(self) -> dict:
        return asdict(self)


def _shift(f: np.ndarray, di: int, dj: int) -> np.ndarray:
    out = np.zeros_like(f)
    nx, ny = f.shape
    src = f[max(0, di):nx + min(0, di), max(0, dj):ny + min(0, dj)]
    out[max(0, -di):max(0, -di) + src.shape[0], max(0, -dj):max(0, -dj) + src.shape[1]] = src
    return out


def classify(m: ReachMap, r: float, mpoi_offset: tuple[float, float] = (0.0, 0.0),
             min_overlap: float = 0.05, min_own: float = 0.01) -> ProblemType:
    """Classify the CAPM problem of a TROI of radius ``r`` [m] (paper IV-C).

    Args:
        m: the maps.
        r: TROI radius [m]; evaluated at the map layer :meth:`ObservationMap.layer_for_radius`.
        mpoi_offset: MPOI minus TROI centre, in B [m]; (0, 0) for the co-centred case.
        min_overlap: overlap share of the smaller set above which the overlap counts.
        min_own: share of a set outside the other above which it is "not contained".
    """
    k = m.observation.layer_for_radius(r)
    fo = m.observation.feasible[k].astype(bool)
    h = m.manipulation.resolution
    di = int(round(mpoi_offset[0] / h))
    dj = int(round(mpoi_offset[1] / h))
    # TROI centre p is in R_m(MPOI) iff p + offset is an R_m cell
    fm = _shift(m.manipulation.feasible.astype(bool), di, dj)
    a = h * h
    # R_m's own size does not depend on the offset (cells shifted off the grid still count)
    no, nm, ni = int(fo.sum()), int(m.manipulation.feasible.sum()), int((fo & fm).sum())
    fr_m = ni / nm if nm else 0.0
    fr_o = ni / no if no else 0.0
    res = dict(r=float(m.observation.r[k]), area_o=no * a, area_m=nm * a, area_overlap=ni * a,
               frac_m_in_o=fr_m, frac_o_in_m=fr_o)
    if no == 0 or nm == 0:
        empty = "R_o" if no == 0 else "R_m"
        return ProblemType("disjoint", explanation=f"{empty} is empty", **res)
    smaller = min(no, nm)
    offset_out = float(np.hypot(*mpoi_offset)) > r
    if ni >= min_overlap * smaller:
        if (1 - fr_m) >= min_own and (1 - fr_o) >= min_own:
            return ProblemType("II", explanation=(
                f"R_o and R_m overlap ({100 * fr_m:.0f}% of R_m, {100 * fr_o:.0f}% of R_o) and "
                "neither contains the other"), **res)
        inner = "R_m inside R_o" if fr_m > fr_o else "R_o inside R_m"
        return ProblemType("nested", explanation=f"overlap with {inner}", **res)
    if offset_out:
        return ProblemType("IV", explanation=(
            "the MPOI lies outside the TROI and R_o and R_m do not overlap"), **res)
    from scipy import ndimage  # only here: scipy costs ~0.5 s to import

    holes_o = ndimage.binary_fill_holes(fo) & ~fo
    holes_m = ndimage.binary_fill_holes(fm) & ~fm
    if (fm & ~holes_o).sum() <= min_own * nm:
        return ProblemType("I", explanation="R_m lies inside the inner boundary of R_o", **res)
    if (fo & ~holes_m).sum() <= min_own * no:
        return ProblemType("III", explanation="R_o lies inside the inner boundary of R_m", **res)
    return ProblemType("disjoint", explanation="R_o and R_m do not overlap", **res)
