"""The map validator (reachmap.analysis.validate) must be able to fail: corrupted witnesses, edited
thresholds and planted false negatives are detected, and nothing is invented."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest
from helpers import TORCH_IN_LEG, near_contact_configs

from reachmap.analysis import validate as V
from reachmap.cli._main import main
from reachmap.constraints import nsv
from reachmap.errors import MapFormatError
from reachmap.io.hdf5 import robot_sha256, save_map
from reachmap.maps import ReachMap

# ------------------------------------------------------------------------- helpers


def with_layers(m: ReachMap, *, mf=None, mq=None, mqual=None, of=None, oq=None,
                oqual=None, **kw) -> ReachMap:
    """A copy of ``m`` with replaced arrays (and other ReachMap fields in ``kw``)."""
    mm = dataclasses.replace(
        m.manipulation,
        feasible=m.manipulation.feasible if mf is None else mf,
        q=m.manipulation.q if mq is None else mq,
        quality=m.manipulation.quality if mqual is None else mqual)
    om = dataclasses.replace(
        m.observation,
        feasible=m.observation.feasible if of is None else of,
        q=m.observation.q if oq is None else oq,
        quality=m.observation.quality if oqual is None else oqual)
    return dataclasses.replace(m, manipulation=mm, observation=om, **kw)


def with_toml(m: ReachMap, **task: float) -> ReachMap:
    """A copy of ``m`` whose stored TOML has other [task] values (hash updated)."""
    t = m.toml_text
    for k, v in task.items():
        t, n = re.subn(rf"(?m)^{k}\s*=.*$", f"{k} = {v!r}", t)
        assert n == 1, k
    return dataclasses.replace(m, toml_text=t, robot_sha256=robot_sha256(m.urdf_text, t))


def interior(feasible: np.ndarray) -> np.ndarray:
    """Feasible cells whose 8 neighbours are all feasible, (n, 2) sorted."""
    f = np.pad(feasible, 1)
    nx, ny = feasible.shape
    ok = feasible.copy()
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            ok &= f[1 + di:1 + di + nx, 1 + dj:1 + dj + ny]
    return np.argwhere(ok)


def ring(feasible: np.ndarray) -> np.ndarray:
    """Feasible cells with an infeasible 8-neighbour, bool like ``feasible``."""
    f = np.pad(feasible, 1)
    nx, ny = feasible.shape
    allf = np.ones_like(feasible)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            allf &= f[1 + di:1 + di + nx, 1 + dj:1 + dj + ny]
    return feasible & ~allf


def failed_cells(rep: V.WitnessReport) -> dict[tuple, tuple[str, ...]]:
    return {(f.map, tuple(f.cell)): f.checks
            for f in rep.manipulation.failures + rep.observation.failures}


@pytest.fixture(scope="module")
def clean_report(small_map):
    return V.recheck_witnesses(small_map, dense_ring=128)


@pytest.fixture(scope="module")
def clean_map(small_map, clean_report):
    """small_map without any witness that fails the re-check (none, since the collision
    fix; kept so that the exact-count tests below stay about what they plant)."""
    mf, mq, mqual = (a.copy() for a in (small_map.manipulation.feasible,
                                        small_map.manipulation.q,
                                        small_map.manipulation.quality))
    of, oq, oqual = (a.copy() for a in (small_map.observation.feasible,
                                        small_map.observation.q,
                                        small_map.observation.quality))
    for f in clean_report.manipulation.failures:
        mf[f.cell], mq[f.cell], mqual[f.cell] = False, np.nan, np.nan
    for f in clean_report.observation.failures:
        of[f.cell], oq[f.cell], oqual[f.cell] = False, np.nan, np.nan
    return with_layers(small_map, mf=mf, mq=mq, mqual=mqual, of=of, oq=oq, oqual=oqual)


@pytest.fixture(scope="module")
def clean_map_file(clean_map, tmp_path_factory):
    return save_map(clean_map, tmp_path_factory.mktemp("clean") / "clean.h5")


# ------------------------------------------------------------------ witness re-check


def test_wilson_interval_known_values():
    lo, hi = V.wilson_interval(0, 400)
    assert lo == 0.0 and hi == pytest.approx(3.8415 / 403.8415, rel=1e-4)  # < 1 %
    lo, hi = V.wilson_interval(5, 100)
    assert (lo, hi) == pytest.approx((0.02154, 0.11175), abs=1e-4)
    assert V.wilson_interval(7, 7)[1] == 1.0 and V.wilson_interval(0, 0) == (0.0, 1.0)


def test_every_witness_of_a_real_map_passes_the_kinematic_checks(small_map, clean_report):
    rep = clean_report
    fails = rep.manipulation.failures + rep.observation.failures
    assert all(f.checks == ("collision",) for f in fails), [f.describe() for f in fails]
    assert not rep.provenance
    assert rep.manipulation.checked == int(small_map.manipulation.feasible.sum()) > 100
    assert rep.observation.checked == int(small_map.observation.feasible.sum()) > 100
    assert rep.collision_checked is small_map.collision_checked is True
    w = rep.manipulation.worst
    assert w["joint_limit"]["value"] >= 0 and w["distance_band"]["value"] >= 0
    assert w["pointing"]["value"] >= 0
    w = rep.observation.worst
    assert w["coverage"]["value"] >= 0 and w["area_ratio"]["value"] >= 0
    assert w["xcheck_area_rel"]["value"] < 5e-3  # sampled projection agrees with eq. 3
    assert 0 <= rep.observation.occluded_dense <= rep.observation.passed
    json.dumps(rep.to_dict())


def test_every_witness_of_a_real_map_is_collision_free(clean_report):
    """Failed before commit 2912a4b: RobotModel.collides reused GeometryData with coal's GJK
    warm start and the builder kept witnesses in collision (docs/validation.md, bug 1)."""
    fails = clean_report.manipulation.failures + clean_report.observation.failures
    assert clean_report.ok, [f.describe() for f in fails]


def test_collision_check_matches_fresh_geometry_data(small_map, spot):
    """The validator's coal check equals a fresh GeometryData per configuration (no warm
    start at all) on near-contact configurations around the map's witnesses."""
    import pinocchio as pin

    ck = V._Checker(small_map)
    Q = near_contact_configs(small_map, spot, 1500, seed=5)
    data = ck.model.createData()
    truth = []
    for q in Q:
        qp = ck.q_pin.copy()
        qp[ck.idx] = q
        truth.append(pin.computeCollisions(ck.model, data, ck.robot.geom,
                                           pin.GeometryData(ck.robot.geom), qp, True))
    truth = np.array(truth)
    assert 0.05 < truth.mean() < 0.95  # really near contact
    assert np.array_equal(ck.collides(Q), truth)


@pytest.mark.slow  # a whole map re-checked with its collisions
def test_corrupted_witnesses_are_reported(clean_map, spot):
    """Six planted faults, each found, with the right check, and nothing else."""
    small_map = clean_map
    mm, om = small_map.manipulation, small_map.observation
    cm = [tuple(c) for c in interior(mm.feasible)]
    co = [tuple(c) for c in np.argwhere(om.feasible[0])]
    a, b, c, d = cm[0], cm[len(cm) // 3], cm[len(cm) // 2], cm[-1]
    e, f = co[len(co) // 4], co[3 * len(co) // 4]
    mq, oq = mm.q.copy(), om.q.copy()
    mq[a][0] += 0.5  # base yaw: the torch now points 0.2 m beside the weed
    mq[b][1] = spot.chain.upper[1] + 0.01  # joint 2 beyond its limit
    mq[c][:] = np.nan  # not finite
    rng = np.random.default_rng(0)
    Q = rng.uniform(spot.chain.lower, spot.chain.upper, size=(400, spot.nq))
    mq[d] = Q[np.argmax(spot.collides(Q))]  # an arm in collision
    assert spot.collides(mq[d][None])[0]
    oq[(0,) + e][0] += 0.5  # the camera looks away from the TROI
    far = max(co, key=lambda g: (g[0] - f[0]) ** 2 + (g[1] - f[1]) ** 2)
    oq[(0,) + f] = om.q[(0,) + far]  # another cell's view, about 1 m away
    rep = V.recheck_witnesses(with_layers(small_map, mq=mq, oq=oq))
    got = failed_cells(rep)
    assert set(got) == {("R_m", a), ("R_m", b), ("R_m", c), ("R_m", d), ("R_o", (0,) + e),
                        ("R_o", (0,) + f)}, got
    assert {"epmc_distance", "epmc_pointing"} & set(got[("R_m", a)])
    assert "joint_limits" in got[("R_m", b)]
    assert got[("R_m", c)] == ("finite",)
    assert "collision" in got[("R_m", d)]
    assert {"nsv_coverage", "nsv_area_ratio"} & set(got[("R_o", (0,) + e)])
    assert "nsv_coverage" in got[("R_o", (0,) + f)]
    assert not rep.ok and rep.manipulation.failed == 4 and rep.observation.failed == 2
    assert rep.manipulation.failed_by_check["finite"] == 1


def test_torch_inside_a_leg_fails_the_recheck(clean_map, spot, monkeypatch):
    """A witness with the torch 4.7 cm inside a leg box (one that coal's default collision
    requests called free) fails the collision check, through the collision query and,
    with that query blinded, through the signed distance alone."""
    mm, om = clean_map.manipulation, clean_map.observation
    a = tuple(interior(mm.feasible)[0])
    # that witness alone (the others pass: test_corrupted_witnesses_are_reported re-checks
    # a whole map with planted faults): two re-checks of one configuration, not of the map
    mf = np.zeros_like(mm.feasible)
    mf[a] = True
    mq = np.full_like(mm.q, np.nan)
    mq[a] = TORCH_IN_LEG[3][1]
    bad = with_layers(clean_map, mf=mf, mq=mq, mqual=np.where(mf, mm.quality, np.nan),
                      of=np.zeros_like(om.feasible), oq=np.full_like(om.q, np.nan),
                      oqual=np.full_like(om.quality, np.nan))
    rep = V.recheck_witnesses(bad)
    got = failed_cells(rep)
    assert set(got) == {("R_m", a)} and rep.manipulation.checked == 1
    assert "collision" in got[("R_m", a)]
    monkeypatch.setattr(V._Checker, "collides", lambda self, Q: np.zeros(len(Q), bool))
    rep = V.recheck_witnesses(bad)
    assert set(failed_cells(rep)) == {("R_m", a)}
    assert "collision" in failed_cells(rep)[("R_m", a)]
    assert rep.manipulation.worst["clearance"]["value"] < -0.04
    assert any("penetration" in f.detail for f in rep.manipulation.failures)


def _tip_distances_and_angles(spot, m):
    """Reference values through robot.frame_pose (Pinocchio), not through validate."""
    mm = m.manipulation
    cells = np.argwhere(mm.feasible)
    d, a = [], []
    for i, j in cells:
        T = spot.frame_pose(mm.q[i, j], spot.tool)
        ax = T[:3, :3] @ spot.tool_axis
        v = np.array([mm.x[i], mm.y[j], 0.0]) - T[:3, 3]
        d.append(np.linalg.norm(v))
        a.append(math.degrees(math.atan2(np.linalg.norm(np.cross(ax, v)), ax @ v)))
    return [tuple(c) for c in cells], np.array(d), np.array(a)


@pytest.mark.slow  # FK and NSV of every witness, then a re-check
def test_thresholds_come_from_the_maps_own_toml_and_are_sharp(small_map, spot):
    """Tighten eps_max / the pointing tolerance / delta in the *stored* TOML to just below
    the extreme witness: exactly the witnesses beyond the new threshold fail."""
    cells, dist, ang = _tip_distances_and_angles(spot, small_map)
    om = small_map.observation
    ocells = [tuple(c) for c in np.argwhere(om.feasible)]
    ratio = np.array([nsv.area_ratio(spot.frame_pose(om.q[c], spot.camera),
                                     spot.config.camera, (om.x[c[1]], om.y[c[2]]),
                                     float(om.r[c[0]])) for c in ocells])
    eps_max = float(np.sort(dist)[-2]) - 1e-7  # the two farthest tips now too far
    tol = float(np.sort(ang)[-1]) - 1e-5  # the worst-pointing witness now off target
    delta = float(np.sort(ratio)[1]) + 1e-9  # the two smallest images now too small
    m2 = with_toml(small_map, eps_max=eps_max, pointing_tol_deg=tol, delta=delta)
    rep = V.recheck_witnesses(m2, collisions=False)
    got = failed_cells(rep)
    want_d = {c for c, x in zip(cells, dist, strict=True) if x > eps_max}
    want_a = {c for c, x in zip(cells, ang, strict=True) if x > tol}
    want_r = {c for c, x in zip(ocells, ratio, strict=True) if x < delta}
    assert len(want_d) >= 2 and len(want_a) >= 1 and len(want_r) >= 2
    # sharp, not wholesale (witnesses the EPMC solver left at the band's end or the cone's
    # edge share one distance or angle, so those thresholds may fail a few at once)
    assert len(want_d) < 0.1 * len(cells) and len(want_a) < 0.1 * len(cells)
    assert len(want_r) < 5
    assert {c for (mp, c), ch in got.items() if "epmc_distance" in ch} == want_d
    assert {c for (mp, c), ch in got.items() if "epmc_pointing" in ch} == want_a
    assert {c for (mp, c), ch in got.items() if mp == "R_o"} == want_r
    # config_json still records the thresholds used at build time: a provenance problem
    assert any("config_json task.eps_max" in p for p in rep.provenance)


def test_provenance_and_unusable_maps(small_map):
    bad = dataclasses.replace(small_map, robot_sha256="0" * 64)
    rep = V.recheck_witnesses(with_layers(bad, of=np.zeros_like(small_map.observation.feasible),
                                          oq=np.full_like(small_map.observation.q, np.nan)),
                              collisions=False)
    assert not rep.ok and any("robot_sha256" in p for p in rep.provenance)
    names = ("joint1", "joint2", "joint3", "joint4", "joint5", "nope")
    with pytest.raises(MapFormatError, match="nope"):
        V.recheck_witnesses(dataclasses.replace(small_map, joint_names=names))


# ------------------------------------------------------------ false-negative estimate


def _cleared(m: ReachMap) -> tuple[ReachMap, np.ndarray, np.ndarray]:
    """Clear the whole feasible border ring of R_m and of every R_o layer."""
    mm, om = m.manipulation, m.observation
    rm = ring(mm.feasible)
    ro = np.stack([ring(f) for f in om.feasible])
    m2 = with_layers(m, mf=mm.feasible & ~rm, mq=np.where(rm[..., None], np.nan, mm.q),
                     mqual=np.where(rm, np.nan, mm.quality), of=om.feasible & ~ro,
                     oq=np.where(ro[..., None], np.nan, om.q),
                     oqual=np.where(ro, np.nan, om.quality))
    return m2, rm, ro


@pytest.mark.slow  # 40 independent searches
def test_planted_false_negatives_are_found(small_map):
    """After clearing every border cell, every candidate is a planted false negative (its
    builder witness passes the re-check): the estimator must report a high rate."""
    m2, rm, ro = _cleared(small_map)
    rep = V.estimate_false_negatives(m2, samples=20, seed=3, restarts=16)
    for res, planted in ((rep.manipulation, rm), (rep.observation, ro)):
        assert res.sampled == 20
        assert all(planted[c] for c in res.sampled_cells)  # candidates = planted cells
        assert set(res.found_cells) <= set(res.sampled_cells)
        # the builder's border views are thin slivers (often next to the body's shadow):
        # the independent search recovers most, not all (its power, measured too)
        assert res.found >= 15, res.describe()
        assert res.ci95[0] > 0.5
    assert len({c[0] for c in rep.observation.sampled_cells}) == 2  # spread over layers


def test_found_configuration_passes_the_recheck(clean_map):
    m2, rm, _ = _cleared(clean_map)
    cells = np.argwhere(rm)
    for cell in map(tuple, cells[:: max(1, len(cells) // 5)][:5]):  # search power < 100 %
        q = V.find_witness(m2, "R_m", cell, restarts=16, seed=0)
        if q is not None:
            break
    assert q is not None
    mf = m2.manipulation.feasible.copy()
    mq = m2.manipulation.q.copy()
    mqual = m2.manipulation.quality.copy()
    mf[cell], mq[cell], mqual[cell] = True, q, 0.0
    rep = V.recheck_witnesses(with_layers(m2, mf=mf, mq=mq, mqual=mqual,
                                          of=np.zeros_like(m2.observation.feasible),
                                          oq=np.full_like(m2.observation.q, np.nan)))
    assert rep.ok and rep.manipulation.checked == int(mf.sum())


def test_no_false_negative_is_invented(small_map):
    """A fake feasible island in the unreachable grid corner: its neighbours are
    candidates, none is reachable, and the search must find nothing."""
    mm, om = small_map.manipulation, small_map.observation
    mf = np.zeros_like(mm.feasible)
    mf[2:4, 2:4] = True
    some = mm.q[tuple(np.argwhere(mm.feasible)[0])]
    mq = np.where(mf[..., None], some, np.nan)
    of = np.zeros_like(om.feasible)
    of[:, 2:4, 2:4] = True
    osome = om.q[tuple(np.argwhere(om.feasible)[0])]
    oq = np.where(of[..., None], osome, np.nan)
    fake = with_layers(small_map, mf=mf, mq=mq, mqual=np.where(mf, 0.0, np.nan), of=of, oq=oq,
                       oqual=np.where(of, 0.0, np.nan))
    rep = V.estimate_false_negatives(fake, samples=6, seed=1, restarts=4)
    assert rep.manipulation.sampled == 6 and rep.observation.sampled == 6
    assert rep.manipulation.found == 0 and rep.observation.found == 0
    assert rep.manipulation.candidates == 12  # the ring around a 2 x 2 island
    assert not V.recheck_witnesses(fake, collisions=False).ok  # and the island is caught


def test_search_power_on_hidden_border_cells(small_map):
    rep = V.estimate_search_power(small_map, samples=8, seed=0, restarts=8)
    assert rep.manipulation.found >= 6 and rep.observation.found >= 6, rep.to_dict()


def test_bad_arguments(small_map):
    from reachmap.errors import InputError

    with pytest.raises(InputError):
        V.estimate_false_negatives(small_map, samples=-1)
    with pytest.raises(InputError):
        V.estimate_false_negatives(small_map, samples=2, restarts=0)
    with pytest.raises(ValueError):
        V.find_witness(small_map, "R_x", (0, 0))


# --------------------------------------------------------------------------- CLI


def test_cli_validate_good_map(clean_map_file, capsys):
    assert main(["validate", str(clean_map_file), "--samples", "3", "--restarts", "2"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"witnesses R_m: (\d+)/\1 pass", out)
    assert re.search(r"witnesses R_o: (\d+)/\1 pass", out)
    assert out.count("Wilson CI") == 2


def test_cli_validate_fails_on_a_bad_witness(clean_map, tmp_path, capsys):
    small_map = clean_map
    mm = small_map.manipulation
    cell = tuple(int(v) for v in interior(mm.feasible)[0])
    mq = mm.q.copy()
    mq[cell][0] += 0.5
    p = save_map(with_layers(small_map, mq=mq), tmp_path / "bad.h5")
    assert main(["validate", str(p), "--samples", "0", "--json"]) == 1
    cap = capsys.readouterr()
    rep = json.loads(cap.out)
    assert rep["witnesses"]["ok"] is False and rep["false_negatives"] is None
    assert rep["witnesses"]["manipulation"]["failed"] == 1
    lines = cap.err.strip().splitlines()  # progress (not a terminal), then one error line
    assert all(ln.startswith("validate: ") for ln in lines[:-1]), lines
    assert lines[-1].startswith("reachmap: validate: ") and f"R_m cell {cell}" in lines[-1]


def test_cli_validate_bad_input(tmp_path, capsys):
    assert main(["validate", str(tmp_path / "missing.h5")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing.h5" in err[0]
    for bad in (["--samples", "-1"], ["--restarts", "0"], ["--seed", "x"]):
        with pytest.raises(SystemExit) as ex:
            main(["validate", "m.h5", *bad])
        assert ex.value.code == 2
        assert bad[0] in capsys.readouterr().err.strip().splitlines()[-1]


# ------------------------------------------------------------ cross-check of two builds


def _without(m, cells_m, cells_o):
    """A copy of m with the given cells made infeasible."""
    mm, om = m.manipulation, m.observation
    fm, qm, sm = mm.feasible.copy(), mm.q.copy(), mm.quality.copy()
    fo, qo, so = om.feasible.copy(), om.q.copy(), om.quality.copy()
    for c in cells_m:
        fm[c], qm[c], sm[c] = 0, np.nan, np.nan
    for c in cells_o:
        fo[c], qo[c], so[c] = 0, np.nan, np.nan
    return dataclasses.replace(
        m, manipulation=dataclasses.replace(mm, feasible=fm, q=qm, quality=sm),
        observation=dataclasses.replace(om, feasible=fo, q=qo, quality=so))


def test_cross_check_counts_exactly_the_cells_another_build_solved(clean_map, rng):
    """Cells removed from a map's inner boundary are found again, every one, from the
    full map's witnesses; a wrong witness in the other map is not counted; the map
    against itself has no border cell solved."""
    same = V.cross_check_border(clean_map, clean_map)
    assert same.manipulation.found == 0 and same.observation.found == 0
    assert same.observation.sampled == sum(int(V._border(f).sum())
                                           for f in clean_map.observation.feasible)
    im = np.argwhere(V._inner_border(clean_map.manipulation.feasible))
    io = [(k, *c) for k, f in enumerate(clean_map.observation.feasible)
          for c in np.argwhere(V._inner_border(f))]
    cm = [tuple(c) for c in im[rng.choice(len(im), 5, replace=False)]]
    co = [tuple(int(v) for v in io[i]) for i in rng.choice(len(io), 7, replace=False)]
    holed = _without(clean_map, cm, co)
    rep = V.cross_check_border(holed, clean_map)
    assert sorted(rep.manipulation.found_cells) == sorted(cm)
    assert sorted(rep.observation.found_cells) == sorted(co)
    # with the re-checked least normalised margin of each found witness, in the same
    # order: the builder's quality of the same witness (an independent computation)
    np.testing.assert_allclose(
        rep.manipulation.found_quality,
        [clean_map.manipulation.quality[c] for c in rep.manipulation.found_cells], atol=1e-6)
    np.testing.assert_allclose(
        rep.observation.found_quality,
        [clean_map.observation.quality[c] for c in rep.observation.found_cells], atol=1e-6)
    v = np.array(rep.observation.found_quality)
    assert (v >= 0).all()
    line = rep.observation.describe_quality((0.0, float(np.median(v))))
    assert f"{len(v)} found witnesses" in line and f"{len(v)} with margin >= 0 (" in line
    assert f"{int((v >= np.median(v)).sum())} with margin >= {float(np.median(v)):g} " in line
    assert rep.manipulation.beyond == 0 and rep.observation.beyond == 0  # all on the ring
    # a 3 x 3 hole inside R_m: its 8 outer cells are on the ring, the centre is beyond it
    f = clean_map.manipulation.feasible.astype(bool)
    full = np.zeros_like(f)  # cells whose 5 x 5 neighbourhood is feasible
    full[2:-2, 2:-2] = True
    for di in (-2, -1, 0, 1, 2):
        for dj in (-2, -1, 0, 1, 2):
            full[2:-2, 2:-2] &= f[2 + di:f.shape[0] - 2 + di, 2 + dj:f.shape[1] - 2 + dj]
    ci, cj = np.argwhere(full)[0]
    block = [(ci + a, cj + b) for a in (-1, 0, 1) for b in (-1, 0, 1)]
    rep = V.cross_check_border(_without(clean_map, block, []), clean_map)
    assert rep.manipulation.found == 8 and rep.manipulation.beyond == 1
    # another grid extent (another build's sampled reach): aligned by cell centres
    mm, om = clean_map.manipulation, clean_map.observation
    crop = dataclasses.replace(
        clean_map,
        manipulation=dataclasses.replace(mm, x=mm.x[2:], y=mm.y[1:],
                                         feasible=mm.feasible[2:, 1:], q=mm.q[2:, 1:],
                                         quality=mm.quality[2:, 1:]),
        observation=dataclasses.replace(om, x=om.x[2:], y=om.y[1:],
                                        feasible=om.feasible[:, 2:, 1:], q=om.q[:, 2:, 1:],
                                        quality=om.quality[:, 2:, 1:]))
    rep = V.cross_check_border(holed, crop)
    assert sorted(rep.manipulation.found_cells) == sorted(cm)
    assert sorted(rep.observation.found_cells) == sorted(co)
    # plant a wrong witness in the other map at one removed cell of each map
    other = _without(clean_map, [], [])
    other.manipulation.q[cm[0]] += 0.5
    k, i, j = co[0]
    other.observation.q[k, i, j] = other.observation.q[k, i + 3, j + 3] + 0.7
    rep = V.cross_check_border(holed, other)
    assert cm[0] not in rep.manipulation.found_cells and rep.manipulation.found == 4
    assert co[0] not in rep.observation.found_cells and rep.observation.found == 6


def test_cross_check_refuses_another_robot(clean_map):
    other = dataclasses.replace(clean_map, robot_sha256="0" * 64)
    with pytest.raises(MapFormatError, match="different robots"):
        V.cross_check_border(clean_map, other)


@pytest.mark.slow  # a whole map re-checked, then cross-checked
def test_validate_cli_against(clean_map_file, capsys):
    code = main(["validate", str(clean_map_file), "--samples", "0", "--against",
                 str(clean_map_file)])
    out = capsys.readouterr().out
    assert code == 0
    assert f"border cells solved by {clean_map_file}" in out
    assert re.search(r"R_o: 0/\d+ border cells = 0\.00 %", out)
    assert "R_o: no cell found" in out


def test_search_cells_searches_exactly_the_given_cells(clean_map, rng):
    """Removed inner-border cells (known feasible) are searched and most are found, each
    with a configuration; an unreachable grid corner is searched and nothing is found."""
    im = np.argwhere(V._inner_border(clean_map.manipulation.feasible))
    io = [(k, *c) for k, f in enumerate(clean_map.observation.feasible)
          for c in np.argwhere(V._inner_border(f))]
    cm = [tuple(int(v) for v in c) for c in im[rng.choice(len(im), 6, replace=False)]]
    co = [tuple(int(v) for v in io[i]) for i in rng.choice(len(io), 6, replace=False)]
    holed = _without(clean_map, cm, co)
    rep = V.search_cells(holed, cm, co, restarts=8, seed=0)
    for res, cells in ((rep.manipulation, cm), (rep.observation, co)):
        assert res.sampled == 6 and res.candidates == 6
        assert sorted(res.sampled_cells) == sorted(cells)
        assert set(res.found_cells) <= set(cells)
        assert res.found >= 3, res.describe()  # the search power is 75-90 %, not 100 %
    corner = V.search_cells(clean_map, [(0, 0)], [(0, 0, 0)], restarts=4, seed=0)
    assert corner.manipulation.sampled == 1 and corner.observation.sampled == 1
    assert corner.manipulation.found == 0 and corner.observation.found == 0


def test_search_cells_bad_input(clean_map):
    from reachmap.errors import InputError

    nx, ny = clean_map.manipulation.feasible.shape
    with pytest.raises(InputError, match="outside the grid"):
        V.search_cells(clean_map, [(nx, 0)], [])
    with pytest.raises(InputError, match="outside the grid"):
        V.search_cells(clean_map, [], [(len(clean_map.observation.r), 0, 0)])
    with pytest.raises(InputError, match="integer grid indices"):
        V.search_cells(clean_map, [(0.5, 1)], [])
    with pytest.raises(InputError, match="3-index cells"):
        V.search_cells(clean_map, [], [(0, 1)])
    with pytest.raises(InputError, match="3-index cells"):  # 3 pairs are not 2 cells
        V.search_cells(clean_map, [], [(0, 1), (0, 2), (0, 3)])
    with pytest.raises(InputError, match="restarts"):
        V.search_cells(clean_map, [(0, 0)], [], restarts=0)


def test_describe_tells_an_empty_border_from_an_unsearched_one():
    assert "no border cells" in V.FNMapResult("R_m").describe()
    assert "none of the 775 border cells searched" in V.FNMapResult(
        "R_m", candidates=775).describe()
    assert "1/4 border cells = 25.00 %" in V.FNMapResult(
        "R_m", candidates=9, sampled=4, found=1).describe()
