"""Shared views on a real map: the per-member view test (reachmap.analysis.reach.view_checker)
and the field planner's use of it, on the session's small spot_z1 map (4 cm, r = 0.2, 0.3)."""

from __future__ import annotations

import numpy as np
import pytest

from reachmap.analysis.reach import view_checker
from reachmap.field import Field, FieldConfig, FieldPlanner
from reachmap.planning import MapRegions
from reachmap.planning.regions import in_ro


def _cells(m, k, n, rng):
    o = m.observation
    ii, jj = np.nonzero(o.feasible[k])
    pick = rng.choice(len(ii), size=min(n, len(ii)), replace=False)
    return [(o.x[ii[s]], o.y[jj[s]], o.q[k, ii[s], jj[s]]) for s in pick]


def test_view_checker_accepts_witnesses_and_rejects_what_they_cannot_see(small_map):
    check = view_checker(small_map)
    rng = np.random.default_rng(0)
    o = small_map.observation
    k = len(o.r) - 1  # the 0.3 m layer
    for x, y, q in _cells(small_map, k, 12, rng):
        assert check(q, np.array([x, y]), float(o.r[k]))
        # a member inside the witnessed disc, of a smaller radius: seen whole, but its
        # image can be below delta (the enclosing-disc test would be optimistic there)
        assert not check(q, np.array([x, y]), 3.0)  # far larger than the image
        assert not check(q, np.array([x + 5.0, y]), 0.2)  # out of view


@pytest.mark.parametrize("r, gap", [(0.27, 0.04), (0.2, 0.08)])
def test_a_group_shares_a_view_only_if_each_member_passes_on_a_real_map(small_map, r, gap):
    """Two overlapping TROIs whose enclosing disc fits the 0.3 m layer: from every stance
    in R_o(enclosing disc), the planner claims one image exactly when the disc's witness
    passes the single-TROI view test for each member (recomputed here). Members nearly as
    large as the disc share views; members of 0.2 m are often too small in the disc's
    image: the enclosing-disc test alone would have accepted those views."""
    from reachmap.planning.regions import candidates_ro

    regions = MapRegions(small_map)
    fld = Field.from_arrays([[1.2, 0.0], [1.2 + gap, 0.0]], [r, r])
    fp = FieldPlanner(regions, config=FieldConfig(route_method="exact"))
    plan = fp.plan(fld, (0.0, -1.0, 0.0), (2.0, -1.0, 0.0), baseline=False)
    assert len(plan.groups) == 1 and plan.info["shared_views"] == "checked per member"
    g = plan.groups[0]
    assert g.disc[2] <= 0.3
    check = view_checker(small_map)
    cand = candidates_ro(regions, g.disc, np.radians(np.arange(-180, 180, 30)))
    cand = cand[np.all([in_ro(regions, cand, np.array([t.x, t.y, t.r]))
                        for t in fld.trois], axis=0)]
    assert len(cand) > 0
    shared = rejected = 0
    for k1 in cand[:: max(1, len(cand) // 40)]:
        views, qs = fp._views(g, k1)
        q = regions.ro_witness(k1, g.disc)
        c, s = np.cos(k1[2]), np.sin(k1[2])
        ok = all(check(q, np.array([c * (t.x - k1[0]) + s * (t.y - k1[1]),
                                    -s * (t.x - k1[0]) + c * (t.y - k1[1])]), t.r)
                 for t in fld.trois)
        assert (len(views) == 1) == ok
        shared += len(views) == 1
        rejected += len(views) != 1
    if r > 0.25:
        assert shared > 0  # near-disc members share views
    else:
        assert rejected > 0  # small members: the per-member test refuses some views


@pytest.mark.parametrize("flag", [False])
def test_no_view_check_is_stated(small_map, flag):
    fp = FieldPlanner(MapRegions(small_map), config=FieldConfig(shared_views=flag))
    plan = fp.plan(Field.from_arrays([[1.2, 0.0]], [0.2]), (0, -1, 0), (2, -1, 0),
                   baseline=False)
    assert plan.info["shared_views"] == "off"
