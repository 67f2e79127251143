"""The signed-distance second opinion of ``reachmap validate``: sampled, skipped, on convex
hulls, in worker processes, the clearance distribution and the ``min_clearance`` check."""

from __future__ import annotations

import dataclasses
import io
import json
import re
import struct

import numpy as np
import pinocchio as pin
import pytest

from reachmap.analysis import validate as V
from reachmap.cli._main import main
from reachmap.cli.validate import _Progress
from reachmap.errors import InputError
from reachmap.io.hdf5 import robot_sha256, save_map
from reachmap.maps import ReachMap

# ------------------------------------------------------------------------- helpers


def subset(m: ReachMap, n_m: int, n_o: int) -> ReachMap:
    """``m`` with only its first ``n_m`` R_m and ``n_o`` R_o (first layer) witnesses."""
    mf = np.zeros_like(m.manipulation.feasible)
    for c in np.argwhere(m.manipulation.feasible)[:n_m]:
        mf[tuple(c)] = True
    of = np.zeros_like(m.observation.feasible)
    for c in np.argwhere(m.observation.feasible[0])[:n_o]:
        of[(0,) + tuple(c)] = True
    def layer(lay, f):
        q, qual = lay.q.copy(), lay.quality.copy()
        q[~f], qual[~f] = np.nan, np.nan
        return dataclasses.replace(lay, feasible=f, q=q, quality=qual)

    return dataclasses.replace(m, manipulation=layer(m.manipulation, mf),
                               observation=layer(m.observation, of))


def with_task_key(m: ReachMap, key: str, value: float) -> ReachMap:
    """A copy of ``m`` whose stored TOML has ``key = value`` in [task] (hash and the
    ``config_json`` task record updated, as a build with that TOML would have them)."""
    t, n = re.subn(r"(?m)^\[task\]\s*$", f"[task]\n{key} = {value!r}", m.toml_text)
    assert n == 1
    cfg = json.loads(json.dumps(m.config))
    cfg.setdefault("task", {})[key] = value
    return dataclasses.replace(m, toml_text=t, robot_sha256=robot_sha256(m.urdf_text, t),
                               config=cfg)


def _box_triangles(c: np.ndarray, h: float) -> list[np.ndarray]:
    v = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)]) + c
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return [v[list(f)] for f in faces]


def write_two_cube_stl(path) -> None:
    """A binary STL of two 4 cm cubes 0.3 m apart (one mesh, far from convex)."""
    tris = (_box_triangles(np.array([0.05, -0.15, 0.0]), 0.02)
            + _box_triangles(np.array([0.05, 0.15, 0.0]), 0.02))
    with open(path, "wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", len(tris)))
        for t in tris:
            f.write(struct.pack("<3f", 0.0, 0.0, 0.0) + t.astype("<f4").tobytes() + b"\0\0")


def with_mesh(m: ReachMap, stl) -> ReachMap:
    """``m`` with the two-cube mesh as a second collision shape of ``link06``."""
    anchor = '<link name="link06">'
    assert m.urdf_text.count(anchor) == 1
    col = (f'\n    <collision>\n      <origin rpy="0 0 0" xyz="0 0 0" />\n      <geometry>\n'
           f'        <mesh filename="{stl}" scale="1 1 1" />\n      </geometry>\n'
           f'    </collision>')
    u = m.urdf_text.replace(anchor, anchor + col)
    return dataclasses.replace(m, urdf_text=u, robot_sha256=robot_sha256(u, m.toml_text))


@pytest.fixture(scope="module")
def tiny(small_map):
    """40 R_m and 120 R_o witnesses of the small spot_z1 map."""
    return subset(small_map, 40, 120)


@pytest.fixture(scope="module")
def mesh_map(tiny, tmp_path_factory):
    stl = tmp_path_factory.mktemp("mesh") / "two_cubes.stl"
    write_two_cube_stl(stl)
    return with_mesh(tiny, stl)


def witnesses(m: ReachMap) -> np.ndarray:
    """Every witness of both maps, (n, nq)."""
    return np.concatenate([m.manipulation.q[m.manipulation.feasible.astype(bool)],
                           m.observation.q[m.observation.feasible.astype(bool)]])


# ------------------------------------------------------------------------ summaries


def test_clearance_summary():
    s = V.clearance_summary(np.array([0.003, np.nan, 0.001, 0.002, np.inf]))
    assert s == {"n": 3, "min": 0.001, "p01": pytest.approx(0.00102), "median": 0.002}
    assert V.clearance_summary([]) == {"n": 0, "min": None, "p01": None, "median": None}
    d = np.random.default_rng(0).uniform(0, 1, 1001)
    s = V.clearance_summary(d)
    assert s["p01"] == pytest.approx(np.sort(d)[10]) and s["median"] == np.sort(d)[500]
    json.dumps(s)


# ---------------------------------------------------------------------- sampling


def test_sample_size_is_honoured_and_reported(tiny):
    rep = V.recheck_witnesses(tiny, distance_samples=25, seed=3, workers=1)
    for s, n in ((rep.manipulation, 40), (rep.observation, 120)):
        assert s.checked == s.distance_candidates == n
        assert s.distance_measured == s.clearance["n"] == 25
    line = rep.describe_distance()
    assert "25 of 40 R_m and 25 of 120 R_o witnesses (random, seed 3)" in line, line
    assert "convex hulls: no" in line
    assert rep.distance["samples"] == 25 and rep.distance["seed"] == 3
    again = V.recheck_witnesses(tiny, distance_samples=25, seed=3, workers=1)
    assert again.observation.clearance == rep.observation.clearance  # same sample
    other = V.recheck_witnesses(tiny, distance_samples=25, seed=4, workers=1)
    assert other.observation.clearance != rep.observation.clearance
    full = V.recheck_witnesses(tiny, distance_samples=None, workers=1)
    assert full.manipulation.distance_measured == 40 and "(all)" in full.describe_distance()
    assert V.recheck_witnesses(tiny, distance_samples=1000, workers=1
                               ).observation.distance_measured == 120  # capped
    json.dumps(rep.to_dict())


def test_zero_skips_the_distance_not_the_collision_query(tiny, spot):
    mm = tiny.manipulation
    cell = tuple(np.argwhere(mm.feasible)[0])
    rng = np.random.default_rng(0)
    Q = rng.uniform(spot.chain.lower, spot.chain.upper, size=(400, spot.nq))
    mq = mm.q.copy()
    mq[cell] = Q[np.argmax(spot.collides(Q))]  # an arm in collision
    bad = dataclasses.replace(tiny, manipulation=dataclasses.replace(mm, q=mq))
    rep = V.recheck_witnesses(bad, distance_samples=0, workers=1)
    assert rep.manipulation.distance_measured == rep.observation.distance_measured == 0
    assert rep.manipulation.clearance["n"] == 0 and "clearance" not in rep.manipulation.worst
    assert "skipped" in rep.describe_distance()
    assert [f.cell for f in rep.manipulation.failures] == [cell]
    assert "collision" in rep.manipulation.failures[0].checks
    assert "penetration" not in rep.manipulation.failures[0].detail  # the query's verdict


def test_bad_sample_sizes(tiny):
    for bad in (-1, 1.5, "some", True):
        with pytest.raises(InputError, match="distance_samples"):
            V.recheck_witnesses(tiny, distance_samples=bad)
    with pytest.raises(InputError, match="workers"):
        V.recheck_witnesses(tiny, workers=0)


# ------------------------------------------------------------ hulls and processes


def test_hull_distance_is_a_lower_bound_and_hull_mode_gives_mesh_values(mesh_map):
    import coal
    import pinocchio as pin

    ck = V._Checker(mesh_map)
    info = ck.hull_model()
    assert info["meshes"] == 1 and info["failed"] == []
    assert info["hull_vertices"] == 8 and info["mesh_vertices"] >= 16  # the hull: one box
    geom, gh = ck.robot.geom, ck._hull["geom"]
    mesh_pairs = ck._hull["pairs"]
    assert len(mesh_pairs) > 5
    assert isinstance(gh.geometryObjects[gh.collisionPairs[int(mesh_pairs[0])].first]
                      .geometry, coal.ConvexBase) or isinstance(
        gh.geometryObjects[gh.collisionPairs[int(mesh_pairs[0])].second].geometry,
        coal.ConvexBase)
    Q = witnesses(mesh_map)[::4]
    gd, gdh = pin.GeometryData(geom), pin.GeometryData(gh)
    gap = []
    for q in Q:
        ck.q_pin[ck.idx] = q
        pin.computeDistances(ck.model, ck.data, geom, gd, ck.q_pin)
        pin.computeDistances(ck.model, ck.data, gh, gdh, ck.q_pin)
        dm = np.array([gd.distanceResults[int(k)].min_distance for k in mesh_pairs])
        dh = np.array([gdh.distanceResults[int(k)].min_distance for k in mesh_pairs])
        gap.append(dm - dh)
    gap = np.concatenate(gap)
    assert gap.min() >= -1e-5  # hull distance <= mesh distance (GJK tolerance ~1e-6 m)
    assert gap.max() > 0.01  # the hull really differs from this mesh
    exact = ck.clearance(witnesses(mesh_map))
    via_hulls = ck.clearance_hulls(witnesses(mesh_map))
    assert np.array_equal(exact, via_hulls)
    a = V.recheck_witnesses(mesh_map, distance_samples=None, hulls=False, workers=1)
    b = V.recheck_witnesses(mesh_map, distance_samples=None, hulls=True, workers=1)
    for s, t in ((a.manipulation, b.manipulation), (a.observation, b.observation)):
        assert s.clearance == t.clearance and s.failed_by_check == t.failed_by_check
    assert (f"convex hulls: yes (1 mesh(es), 8 hull vertices of {info['mesh_vertices']}"
            in b.describe_distance())
    assert b.distance["exact_pairs"] >= 1


def test_parallel_equals_serial(mesh_map):
    ck = V._Checker(mesh_map)
    Q = witnesses(mesh_map)
    serial = {w: ck.measure(w, Q) for w in ("collides", "clearance", "clearance_hulls")}
    runner = V._Runner(ck, 2)
    try:
        seen = []
        for w, ref in serial.items():
            par = runner.run(w, Q, w, lambda p, d, n: seen.append((p, d, n)))
            assert np.array_equal(par, ref), w
        assert runner.pool is not None  # really in worker processes
    finally:
        runner.close()
    assert seen[-1] == ("clearance_hulls", len(Q), len(Q)) and len(seen) > 6
    a = V.recheck_witnesses(mesh_map, workers=1)
    b = V.recheck_witnesses(mesh_map, workers=2)
    assert a.observation.clearance == b.observation.clearance
    assert b.distance["workers"] == 2


# ------------------------------------------------------------------ min_clearance


def test_min_clearance_failures_are_counted(tiny):
    base = V.recheck_witnesses(tiny, workers=1)
    assert base.ok and base.distance["min_clearance"] == 0.0
    d = np.sort([base.manipulation.clearance["median"], base.observation.clearance["median"]])
    margin = float(d[0])
    assert margin > 0
    m = with_task_key(tiny, "min_clearance", margin)
    rep = V.recheck_witnesses(m, workers=1)
    assert rep.distance["min_clearance"] == margin
    ck = V._Checker(m)
    # the oracle: coal's distance of every pair against its margin (the margin, except on
    # pairs already closer at the reference configuration: the builder's rule)
    pm = ck.robot.pair_margins()
    data, gd = ck.model.createData(), pin.GeometryData(ck.robot.geom)

    def near(q):
        ck.q_pin[ck.idx] = q
        pin.computeDistances(ck.model, data, ck.robot.geom, gd, ck.q_pin)
        return any(r.min_distance < mk for r, mk in zip(gd.distanceResults, pm, strict=True))

    for s, w in ((rep.manipulation, tiny.manipulation), (rep.observation, tiny.observation)):
        n_low = sum(near(q) for q in w.q[w.feasible.astype(bool)])
        assert s.below_min_clearance == s.failed_by_check.get("min_clearance", 0) == n_low
        assert all(f.checks == ("min_clearance",) for f in s.failures)
        assert all("than min_clearance" in f.detail for f in s.failures)
    assert rep.manipulation.below_min_clearance >= 1 and not rep.ok and not rep.provenance
    assert "min_clearance" in V.CHECKS
    # every witness is checked, measured (distance sample) or not
    none = V.recheck_witnesses(m, distance_samples=0, workers=1)
    assert none.manipulation.below_min_clearance == rep.manipulation.below_min_clearance
    assert not none.ok


# --------------------------------------------------------------------------- CLI


@pytest.fixture(scope="module")
def tiny_file(tiny, tmp_path_factory):
    return save_map(tiny, tmp_path_factory.mktemp("tiny") / "tiny.h5")


def test_cli_reports_what_was_done(tiny_file, capsys):
    assert main(["validate", str(tiny_file), "--samples", "0", "--distance-samples", "7",
                 "--seed", "2"]) == 0
    cap = capsys.readouterr()
    assert "signed distance on 7 of 40 R_m and 7 of 120 R_o witnesses (random, seed 2), " \
           "convex hulls: none needed (no mesh in the collision model)" in cap.out
    assert re.search(r"clearance of 7 measured witnesses \[mm\]: min [\d.]+, 1st "
                     r"percentile [\d.]+, median [\d.]+", cap.out)
    # not a terminal: one line per finished phase
    for phase in ("R_m constraints", "R_o constraints", "R_m collisions", "R_m distances",
                  "R_o collisions", "R_o distances"):
        assert len(re.findall(rf"^validate: {phase}: [\d,]+ done in", cap.err, re.M)) == 1
    assert main(["validate", str(tiny_file), "--samples", "0", "--distance-samples", "0",
                 "--no-hulls", "--no-progress", "--json"]) == 0
    cap = capsys.readouterr()
    rep = json.loads(cap.out)["witnesses"]
    assert rep["manipulation"]["distance_measured"] == 0 and rep["distance"]["hulls"] is False
    assert cap.err == ""
    assert main(["validate", str(tiny_file), "--samples", "0", "--distance-samples", "all",
                 "--no-progress"]) == 0
    assert "40 of 40 R_m and 120 of 120 R_o witnesses (all)" in capsys.readouterr().out


@pytest.mark.parametrize("bad", ["-1", "x", "", "1.5", "alll", "nan"])
def test_cli_bad_distance_samples(bad, capsys):
    with pytest.raises(SystemExit) as ex:
        main(["validate", "m.h5", "--distance-samples", bad])
    assert ex.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--distance-samples" in err[0]


def test_progress_lines_and_estimate():
    t = [0.0]
    out = io.StringIO()
    p = _Progress(out, tty=False, clock=lambda: t[0])
    p("R_o distances", 0, 100)
    t[0] = 61.0
    p("R_o distances", 10, 100)  # a minute in: one estimate
    t[0] = 62.0
    p("R_o distances", 11, 100)  # no second one before 10 more minutes
    t[0] = 70.0
    p("R_o distances", 100, 100)
    p("R_m collisions", 0, 5)
    p("R_m collisions", 5, 5)
    p("R_m distances", 0, 0)  # an empty phase: one line
    p("R_m distances", 0, 0)
    lines = out.getvalue().splitlines()
    assert lines == ["validate: R_o distances: 10 of 100 in 61 s, about 549 s left",
                     "validate: R_o distances: 100 done in 70.0 s",
                     "validate: R_m collisions: 5 done in 0.0 s",
                     "validate: R_m distances: 0 done in 0.0 s"]


def test_search_gives_the_same_cells_in_worker_processes(small_map):
    """Every searched cell has its own random stream: 1 or 2 processes, same answers."""
    seen: list[tuple[str, int, int]] = []
    a = V.estimate_search_power(small_map, samples=4, seed=5, restarts=4, workers=1)
    b = V.estimate_search_power(small_map, samples=4, seed=5, restarts=4, workers=2,
                                progress=lambda p, d, n: seen.append((p, d, n)))
    for x, y in ((a.manipulation, b.manipulation), (a.observation, b.observation)):
        assert x.sampled == y.sampled == 4
        assert x.sampled_cells == y.sampled_cells and x.found_cells == y.found_cells
    assert a.manipulation.found + a.observation.found >= 1  # the comparison has content
    assert ("search power R_m", 4, 4) in seen and ("search power R_o", 4, 4) in seen


def test_progress_bar_on_a_terminal():
    out = io.StringIO()
    p = _Progress(out, tty=True)
    for phase, n in (("R_m constraints", 30), ("R_o distances", 7)):
        for d in range(n + 1):
            p(phase, d, n)
    p.close()
    text = out.getvalue()
    assert "validate: R_m constraints" in text and "validate: R_o distances" in text
    assert "7/7" in text and p.bar is None
