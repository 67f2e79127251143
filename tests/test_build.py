"""The map builder: witnesses re-checked independently, determinism, completeness."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from reachmap.analysis.problem_types import classify
from reachmap.builder import BuildConfig, build_maps
from reachmap.config import GridConfig
from reachmap.constraints import epmc, nsv, occlusion
from reachmap.ik import solve_pointat_batch
from reachmap.model.kinematics import fk_batch


def _pin_pose(robot, q, frame):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    fid = [i for i, f in enumerate(robot.model.frames) if f.name == frame.name][-1]
    return (robot.T_B_root() * data.oMf[fid]).homogeneous


def test_manipulation_witnesses_hold_at_cell_centres(small_map, spot):
    mm = small_map.manipulation
    cells = np.argwhere(mm.feasible)
    assert len(cells) > 50
    task = spot.config.task
    for i, j in cells:
        q = mm.q[i, j]
        assert spot.in_limits(q)[0]
        T = _pin_pose(spot, q, spot.tool)
        tip, axis = T[:3, 3], T[:3, :3] @ spot.tool_axis
        assert epmc.epmc(tip, axis, np.array([mm.x[i], mm.y[j], 0.0]), task)
    assert not spot.collides(mm.q[mm.feasible]).any()
    assert np.isnan(mm.q[~mm.feasible]).all()


def test_observation_witnesses_hold_at_cell_centres(small_map, spot):
    om = small_map.observation
    cam = spot.config.camera
    delta = spot.config.task.delta
    bb = spot.body_boxes
    n = 0
    for k, r in enumerate(om.r):
        for i, j in np.argwhere(om.feasible[k]):
            q = om.q[k, i, j]
            assert spot.in_limits(q)[0]
            T = _pin_pose(spot, q, spot.camera)
            c = np.array([om.x[i], om.y[j]])
            assert nsv.coverage_margin(T, cam, c, r) >= 0
            assert nsv.area_ratio(T, cam, c, r) >= delta
            assert not occlusion.view_blocked(T[:3, 3], c, r, bb.T, bb.half)
            n += 1
    assert n > 100
    assert not spot.collides(om.q[om.feasible]).any()


@pytest.mark.slow
def test_build_is_deterministic(spot, spot_source, small_map):
    cfg = small_map.config["build"]
    g = cfg["grid"]
    again = build_maps(spot, spot_source.urdf_text, spot_source.toml_text, spot_source.sha256,
                       BuildConfig(grid=GridConfig(resolution=g["resolution"], r_min=g["r_min"],
                                                   r_max=g["r_max"], r_step=g["r_step"]),
                                   n_samples=cfg["n_samples"], seed=cfg["seed"]))
    assert np.array_equal(again.manipulation.feasible, small_map.manipulation.feasible)
    assert np.array_equal(again.observation.q, small_map.observation.q, equal_nan=True)


def test_grid_covers_the_reach(small_map):
    assert small_map.extra["feasible_touches_grid_border"] is False


def test_default_spot_problem_is_type_ii(small_map):
    pt = classify(small_map, 0.25)
    assert pt.type == "II", pt
    assert 0.2 < pt.frac_m_in_o < 0.95


def test_manipulation_border_completeness(small_map, spot, rng):
    """Independent restarts (random seeds only, no map witnesses) on infeasible cells next
    to feasible ones rarely find an EPMC solution the builder missed."""
    mm = small_map.manipulation
    f = mm.feasible
    pad = np.pad(f, 1)
    nb = np.zeros_like(f)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            nb |= pad[1 + di:1 + di + f.shape[0], 1 + dj:1 + dj + f.shape[1]]
    border = np.argwhere(nb & ~f)
    pick = border[rng.choice(len(border), size=min(60, len(border)), replace=False)]
    tg = np.stack([mm.x[pick[:, 0]], mm.y[pick[:, 1]], np.zeros(len(pick))], 1)
    seeds = rng.uniform(spot.chain.lower, spot.chain.upper, size=(len(pick), 64, spot.nq))
    res = solve_pointat_batch(spot, tg, seeds, max_iter=150)
    found = 0
    for i in range(len(pick)):
        ok = np.nonzero(res.ok[i])[0]
        if len(ok) and not spot.collides(res.q[i, ok]).all():
            found += 1
    assert found <= math.ceil(0.05 * len(pick)), f"{found} of {len(pick)} border cells solvable"


@pytest.mark.parametrize("bad", [dict(resolution=-1), dict(r_step=0)])
def test_bad_grid(bad):
    from reachmap.errors import ConfigError

    with pytest.raises(ConfigError):
        GridConfig(**bad)


@pytest.mark.parametrize("record, field, bad", [
    ("", "n_samples", 0), ("", "n_samples", -5), ("", "seed", -1), ("", "mirror", 1),
    ("", "collision", "yes"), ("", "grid_margin", float("nan")), ("", "floods", 0),
    ("", "grid", {"resolution": 0.01}), ("continuation", "max_seeds", 2.5),
    ("manip", "closure_sigma", -0.1), ("obs", "view_good", True),
    ("manip", "cone_margins", (0.25,)), ("manip", "cone_margins", (0.25, 1.0)),
    ("backward", "enabled", "no"), ("turn", "joint", -1), ("cascade", "window", 1.5),
])
def test_bad_build_config_names_the_field(record, field, bad):
    import dataclasses

    from reachmap.errors import ConfigError

    name = f"{record}.{field}" if record else field
    with pytest.raises(ConfigError, match=f"build: {name} must"):
        if record:
            rec = getattr(BuildConfig(), record)
            BuildConfig(**{record: dataclasses.replace(rec, **{field: bad})})
        else:
            BuildConfig(**{field: bad})
    with pytest.raises(ConfigError, match="build: manip must be a ManipConfig"):
        BuildConfig(manip={"restarts": 3})


def test_build_config_accepts_its_defaults_and_their_json():
    import dataclasses
    import json

    cfg = BuildConfig()
    d = json.loads(json.dumps(cfg.to_dict()))
    again = BuildConfig.from_dict(d)  # the JSON of a map's config builds again
    assert again == cfg and again.to_dict() == cfg.to_dict()
    assert dataclasses.replace(cfg, n_samples=7).n_samples == 7
    from reachmap.builder import ManipConfig, ObsConfig

    BuildConfig(n_samples=np.int64(10), manip=ManipConfig(closure_sigma=1),
                obs=ObsConfig(view_good=0.0))


@pytest.mark.slow
def test_b1_builds_with_the_same_code(b1):
    """The second robot builds with no code change: only its TOML and URDF differ."""
    from reachmap.model.registry import read_robot

    src = read_robot("b1_z1")
    m = build_maps(b1, src.urdf_text, src.toml_text, src.sha256,
                   BuildConfig(grid=GridConfig(resolution=0.06, r_min=0.25, r_max=0.25),
                               n_samples=20_000))
    assert m.manipulation.feasible.sum() > 20
    assert m.observation.feasible.sum() > 20
    mm = m.manipulation
    task = b1.config.task
    for i, j in np.argwhere(mm.feasible)[:40]:
        T = _pin_pose(b1, mm.q[i, j], b1.tool)
        assert epmc.epmc(T[:3, 3], T[:3, :3] @ b1.tool_axis, np.array([mm.x[i], mm.y[j], 0.0]),
                         task)


def test_distinct_seeds_are_greedy_by_score(rng):
    """_distinct keeps, best score first, every seed farther than tol (max over joints)
    from all kept before it: kept seeds are pairwise apart, each dropped one is within tol
    of a kept one scored at least as high, NaN rows never count, at most n are returned."""
    from reachmap.builder._layers import _distinct

    m, k, nq, tol = 50, 9, 6, 0.05
    base = rng.normal(size=(m, 3, nq))
    Q = base[:, rng.integers(0, 3, k)] + rng.uniform(-0.04, 0.04, (m, k, nq))
    S = rng.normal(size=(m, k))
    Q[rng.random((m, k)) < 0.2] = np.nan
    S[np.isnan(Q[:, :, 0])] = -np.inf
    for n in (1, 2, 9):
        out = _distinct(Q, S, n, tol)
        assert out.shape == (m, n, nq)
        for i in range(m):
            kept = out[i][np.isfinite(out[i, :, 0])]
            valid = np.isfinite(Q[i, :, 0])
            order = np.argsort(-S[i], kind="stable")
            ref = []
            for t in order:  # the greedy rule, written out
                if valid[t] and all(np.max(np.abs(Q[i, t] - p)) > tol for p in ref):
                    ref.append(Q[i, t])
            np.testing.assert_array_equal(kept, np.array(ref[:n]).reshape(-1, nq))
            for a in range(len(kept)):
                for b in range(a):
                    assert np.max(np.abs(kept[a] - kept[b])) > tol


@pytest.mark.parametrize("n_lead, edge", [(0, 0.2), (5, 0.2), (40, 0.2), (400, 0.2),
                                           (200, -0.6)])
def test_free_samples_keep_what_checking_every_sample_keeps(rng, n_lead, edge):
    """_free_samples checks only the used samples and enough leading ones, each once (with
    80 % colliding the lead grows twice), yet the used collision-free samples and the first
    n_lead collision-free ones are those a check of every sample gives, in the same order;
    nothing else is called collision-free."""
    from reachmap.builder._sampling import _free_samples

    n = 1000
    Q = rng.uniform(-1.0, 1.0, (n, 3))
    hit = Q[:, 0] > edge  # a collision: any function of the configuration
    used = rng.random(n) < 0.1
    calls = []
    seen = []

    def collides(X):
        calls.append(len(X))
        seen.extend(row.tobytes() for row in X)
        return X[:, 0] > edge

    free = _free_samples(collides, Q, used, n_lead)
    np.testing.assert_array_equal(free & used, ~hit & used)
    full_lead = np.nonzero(~hit)[0][:n_lead]
    np.testing.assert_array_equal(np.nonzero(free)[0][:n_lead], full_lead)
    assert not (free & hit).any()
    assert sum(calls) < n or n_lead >= 200  # not every sample, unless the lead needs them
    assert len(set(seen)) == len(seen)  # none twice
    if edge < 0:
        assert len(calls) == 3
    # collisions off: every used sample and the first n_lead are kept
    free0 = _free_samples(None, Q, used, n_lead)
    assert free0[used].all() and free0[:n_lead].all()


def test_flood_retries_misses_from_their_best_end_points():
    """A cell without any valid solution is solved once more from perturbed copies of the
    end point its miss score ranks best; solved cells are not retried, and the retry's own
    misses are not retried again."""
    from reachmap.builder._flood import _Flood
    from reachmap.ik import IKResult

    nq, calls = 3, []
    goal = np.array([0.5, -0.2, 0.1])

    def solve(cells, seeds):
        calls.append((cells.copy(), seeds.copy()))
        n, s, _ = seeds.shape
        q = seeds.copy()
        q[:, :, 0] += 0.01  # the "solver" moves every seed a little
        dist = np.abs(q - goal).max(axis=2)
        ok = (dist < 0.3) & (cells[:, 0] == 0)[:, None]  # only cell (0, *) can be solved
        qual = np.where(ok, 1.0 - dist, -np.inf)
        aux = np.stack([-dist, np.zeros((n, s))], axis=2)
        return IKResult(q, ok, qual, aux)

    fl = _Flood((2, 1), nq, solve, None, max_seeds=4, limits=(-np.ones(nq), np.ones(nq)),
                retry_sigma=0.05, miss_copies=3,
                miss_score=lambda cells, res: res.aux[..., 0], miss_points=1)
    cells = np.array([[0, 0], [1, 0]])
    seeds = np.array([[goal + 0.1, goal + 0.9], [goal + 0.8, goal - 0.4]])
    new = fl.attempt(cells, seeds, retries=1)
    assert new.tolist() == [True, False]
    assert len(calls) == 2  # one retry round, not a retry of the retry
    rc, rs = calls[1]
    assert rc.tolist() == [[1, 0]]  # only the unsolved cell
    best_end = (goal - 0.4) + np.array([0.01, 0, 0])  # cell 1's end point nearest the goal
    assert rs.shape == (1, 3, nq)
    assert np.all(np.abs(rs[0] - best_end) < 0.3) and not np.allclose(rs[0], best_end)


def test_flood_solves_colliding_cells_again_with_the_early_solver():
    """A cell whose every valid solution collides is solved again from its own seeds by
    the early solver (before any perturbed retry); a cell with a free solution is not."""
    from reachmap.builder._flood import _Flood
    from reachmap.ik import IKResult

    nq, calls = 2, []

    def solver(name, step):
        def solve(cells, seeds):
            calls.append((name, cells.copy(), seeds.copy()))
            q = seeds + step  # the converged solver moves far, the early one a little
            ok = np.isfinite(q[:, :, 0])
            return IKResult(q, ok, np.where(ok, 1.0, -np.inf), np.zeros(q.shape[:2] + (2,)))
        return solve

    def collide(Q):  # the body: every configuration with q0 > 0.5
        return Q[:, 0] > 0.5

    fl = _Flood((2, 1), nq, solver("full", 0.6), collide, max_seeds=2,
                limits=(-np.ones(nq), np.ones(nq)), collision_retries=1,
                early=solver("early", 0.1))
    cells = np.array([[0, 0], [1, 0]])
    seeds = np.array([[[0.0, 0.0]], [[-0.5, 0.0]]])  # cell 0 collides when converged
    new = fl.attempt(cells, seeds, retries=1)
    assert new.tolist() == [True, True]
    assert [c[0] for c in calls] == ["full", "early"]
    assert calls[1][1].tolist() == [[0, 0]]  # only the stuck cell, from its own seeds
    np.testing.assert_array_equal(calls[1][2], seeds[:1])
    np.testing.assert_allclose(fl.layer.q[0, 0], [0.1, 0.1])  # the early, free solution


@pytest.fixture(scope="module")
def no_mirror(spot, spot_source, small_map, tmp_path_factory):
    """The small map's build without the mirror passes, checkpointed: the R_o layers after
    each stage are read back from its checkpoints (``stages[name]``: (nr, nx, ny) feasible
    and (nr, nx, ny, nq) q), so one build serves the tests of the backward, turn and
    mirror passes (the branch pass is off by default, the cascade comes last)."""
    b = small_map.config["build"]
    ck = tmp_path_factory.mktemp("no_mirror")
    cfg = BuildConfig(grid=GridConfig(resolution=0.04, r_min=0.20, r_max=0.30, r_step=0.10),
                      n_samples=b["n_samples"], seed=b["seed"], mirror=False)
    m = build_maps(spot, spot_source.urdf_text, spot_source.toml_text, spot_source.sha256, cfg,
                   checkpoint_dir=ck)
    o = m.observation
    stages = {}
    for name in ("observation", "observation_back", "observation_last"):
        z = [np.load(ck / f"{name}_{k:02d}.npz") for k in range(len(o.r))]
        stages[name] = SimpleNamespace(x=o.x, y=o.y, r=o.r,
                                       feasible=np.stack([v["feasible"] for v in z]),
                                       q=np.stack([v["q"] for v in z]))
    return m, stages


@pytest.mark.slow
def test_backward_pass_only_adds_valid_cells(small_map, spot, no_mirror):
    """The R_o backward pass (retries from the adjacent radii's witnesses) keeps every
    cell of the forward pass and adds some on the small map (a build without the mirror
    passes, which would fill the same gaps); the witnesses of the default build are
    re-checked by test_observation_witnesses_hold_at_cell_centres, and the backward pass's
    own ones here."""
    assert small_map.config["build"]["backward"]["enabled"] is True
    _, st = no_mirror
    _assert_only_adds_valid_views(spot, st["observation"], st["observation_back"])


@pytest.mark.slow
def test_mirror_pass_makes_the_maps_of_a_symmetric_robot_symmetric(small_map, no_mirror):
    """spot_z1 is symmetric about B's x-z plane: its grid is, and so is every layer of
    both maps after the mirror pass; without the pass they are not, and the pass only
    adds cells (their witnesses are re-checked by the tests above)."""
    from reachmap.model.symmetry import mirror_index

    y = small_map.observation.y
    np.testing.assert_array_equal(mirror_index(y), np.arange(len(y))[::-1])
    assert small_map.extra["mirror_signs"] == [-1, 1, 1, 1, -1, -1]
    fm = small_map.manipulation.feasible.astype(bool)
    fo = small_map.observation.feasible.astype(bool)
    assert np.array_equal(fm, fm[:, ::-1])
    assert np.array_equal(fo, fo[:, :, ::-1])
    m, _ = no_mirror
    assert m.extra["mirror_signs"] == [-1, 1, 1, 1, -1, -1]  # found, not used
    assert np.array_equal(m.observation.y, y)
    for full, one in [(fm, m.manipulation.feasible), (fo, m.observation.feasible)]:
        one = one.astype(bool)
        assert np.all(full >= one)
    one = m.observation.feasible.astype(bool)
    assert (one != one[:, :, ::-1]).any()  # the two halves' searches differ


def test_branch_seeds_pick_another_branch_nearby():
    """Border-cell seeds from another IK branch: the best witness within the window that
    differs by more than min_rad from every 8-neighbour witness, then the best one more
    than 0.3 rad from that one; none where every witness nearby is of the local branch."""
    from reachmap.builder._layers import _Layer
    from reachmap.builder._seeds import _branch_seeds

    nq, shape = 2, (9, 9)
    lay = _Layer(np.zeros(shape, bool), np.full(shape + (nq,), np.nan), np.full(shape, -np.inf))

    def put(i, j, q, s):
        lay.feasible[i, j], lay.q[i, j], lay.quality[i, j] = True, q, s

    put(4, 3, [0.0, 0.0], 0.9)  # the cell's neighbour: the local branch
    put(4, 1, [0.5, 0.0], 0.95)  # 2 cells away, same branch (0.5 rad): not offered
    put(1, 4, [3.0, 0.0], 0.2)  # another branch, 3 cells away
    put(7, 7, [3.1, 0.1], 0.5)  # the same other branch, better, 3 cells away
    put(0, 0, [3.0, 1.0], 0.1)  # other branch, 1 rad from the best one: the second seed
    put(8, 8, [3.0, 0.0], 0.99)  # 4 cells away... also within the window of 5
    cells = np.array([[4, 4]])
    s = _branch_seeds(lay, cells, window=5, min_rad=1.0, n=2)
    np.testing.assert_allclose(s[0, 0], [3.0, 0.0])  # best quality of the other branch
    np.testing.assert_allclose(s[0, 1], [3.0, 1.0])  # best one > 0.3 rad from it
    s = _branch_seeds(lay, cells, window=2, min_rad=1.0, n=2)  # none within 2 cells
    assert np.isnan(s).all()
    s = _branch_seeds(lay, cells, window=5, min_rad=3.5, n=1)  # nothing that different
    assert np.isnan(s).all()


def test_turn_offsets_learn_the_branch_switches_of_a_layer(rng):
    """Two branches of a layer, the second with the base turned half a turn and the next
    two joints moved (as the Z1's shoulder does at the border), meet along a line; a third
    switch, rarer, mostly turns the base. The learnt offsets are the two switches, most
    frequent first, oriented (the first other joint that differs positive, else the
    turn; the turn as a magnitude), as medians of the noisy differences; no switch, no offset."""
    from reachmap.builder._layers import _Layer
    from reachmap.builder._seeds import _turn_offsets

    nq, shape = 4, (20, 20)
    lay = _Layer(np.ones(shape, bool), np.zeros(shape + (nq,)), np.zeros(shape))
    a = np.array([-2.0, 2.9, -2.2, 0.3])
    b = a + np.array([3.1, -2.9, -0.6, 0.0])
    c = b + np.array([-2.5, 0.0, 0.2, 0.0])
    lay.q[:, :10] = a
    lay.q[:, 10:] = b  # switch along a column: 20 * 3 adjacent pairs
    lay.q[:3, 14:] = c  # a corner of the third branch: fewer pairs
    lay.q += rng.normal(0.0, 0.01, lay.q.shape)
    offs = _turn_offsets([lay], joint=0, min_turn=2.0, min_rad=1.0, n=3)
    assert offs.shape[1] == nq and len(offs) >= 2
    np.testing.assert_allclose(offs[0], [3.1, 2.9, 0.6, 0.0], atol=0.03)  # b - a, oriented
    np.testing.assert_allclose(offs[1], [2.5, 0.0, -0.2, 0.0], atol=0.03)  # b - c
    # nothing turned by more than the threshold: no offsets
    assert len(_turn_offsets([lay], joint=0, min_turn=6.0, min_rad=1.0, n=3)) == 0
    assert len(_turn_offsets([lay], joint=0, min_turn=2.0, min_rad=1.0, n=0)) == 0


def test_turn_seeds_turn_the_way_that_stays_within_the_limits():
    from reachmap.builder._seeds import _turn_seeds

    lo, hi = np.array([-2.6, 0.0, -2.9]), np.array([2.6, 3.0, 0.0])
    off = np.array([[3.1, -2.9, -0.6]])
    base = np.array([[[-2.0, 2.9, -2.2], [2.0, 0.1, -0.1], [0.1, 1.0, -1.0],
                      [np.nan, np.nan, np.nan]]])
    s = _turn_seeds(base, off, 0, lo, hi)
    assert s.shape == (1, 8, 3)  # 4 witnesses x 1 offset x 2 directions
    s = s.reshape(4, 2, 3)
    np.testing.assert_allclose(s[0, 0], [1.1, 0.0, -2.8])  # turned up, joint 1 clipped at 0
    np.testing.assert_allclose(s[0, 1], [1.1, 3.0, -1.6])  # the other way: clipped at 3
    np.testing.assert_allclose(s[1, 0, 0], 2.0 - 3.1)  # from 2.0 only down stays within
    np.testing.assert_allclose(s[1, 1], [2.0 - 3.1, 3.0, 0.0])
    # neither turn of 0.1 stays within +-2.6: the one that leaves them less, clipped
    np.testing.assert_allclose(s[2, :, 0], [-2.6, -2.6])
    assert np.isnan(s[3]).all()
    assert np.all((s[:3] >= lo - 1e-12) & (s[:3] <= hi + 1e-12))


@pytest.mark.slow
def test_turn_pass_only_adds_valid_cells(small_map, spot, no_mirror):
    """The last pass's seeds on the turned branch (learnt offsets) keep every cell and
    add some on the small map (a build without the mirror passes, which would fill the
    same gaps: its last stage is the turn pass alone); the witnesses it adds hold NSV at
    their cell centres and are collision-free."""
    assert small_map.config["build"]["turn"]["offsets"] > 0
    _, st = no_mirror
    after = st["observation_last"]
    added = _assert_only_adds_valid_views(spot, st["observation_back"], after)
    assert not spot.collides(after.q[tuple(added.T)]).any()


def _assert_only_adds_valid_views(spot, before, after) -> np.ndarray:
    """``after`` keeps every cell of ``before`` and adds some, whose witnesses hold NSV at
    their cell centres (FK); returns the added cells (k, i, j)."""
    f, g = before.feasible.astype(bool), after.feasible.astype(bool)
    assert np.all(g >= f)
    added = np.argwhere(g & ~f)
    assert len(added) > 0
    cam, delta = spot.config.camera, spot.config.task.delta
    for k, i, j in added:
        T = fk_batch(spot.chain, spot.camera, after.q[k, i, j][None])[0]
        c, r = np.array([after.x[i], after.y[j]]), float(after.r[k])
        assert nsv.coverage_margin(T, cam, c, r) >= 0.0
        assert nsv.area_ratio(T, cam, c, r) >= delta
    return added


def test_dilate_is_the_square_window_dilation(rng):
    """_dilate(mask, w) marks every cell within w cells (max norm) of a marked one, with
    no wrap-around at the grid's edges: brute force over the marked cells."""
    from reachmap.builder._layers import _dilate

    for w in (0, 1, 3):
        mask = rng.random((13, 9)) < 0.05
        mask[0, 0] = mask[12, 8] = True  # corners: nothing may wrap to the other side
        want = np.zeros_like(mask)
        for i, j in np.argwhere(mask):
            want[max(i - w, 0): i + w + 1, max(j - w, 0): j + w + 1] = True
        assert np.array_equal(_dilate(mask, w), want), w


def test_window_seeds_are_the_nearest_distinct_witnesses(rng):
    """_window_seeds returns, per cell, witnesses of the layer within the window, nearest
    first, pairwise apart by more than tol, and only witnesses of feasible cells."""
    from reachmap.builder._layers import _Layer, _new_witnesses
    from reachmap.builder._seeds import _window_seeds

    nx, ny, nq, w, n, tol = 15, 12, 3, 3, 4, 0.05
    feas = rng.random((nx, ny)) < 0.3
    q = np.where(feas[..., None], rng.uniform(-3, 3, (nx, ny, nq)), np.nan)
    lay = _Layer(feas, q, np.where(feas, rng.random((nx, ny)), -np.inf))
    cells = np.argwhere(np.ones((nx, ny), bool))
    out = _window_seeds(lay, cells, w, n, tol)
    assert out.shape == (len(cells), n, nq)
    for (i, j), seeds in zip(cells, out, strict=True):
        near = sorted((math.hypot(a - i, b - j), -lay.quality[a, b], a, b)
                      for a, b in np.argwhere(feas) if abs(a - i) <= w and abs(b - j) <= w)
        want = np.array([q[a, b] for _, _, a, b in near[:n]]).reshape(-1, nq)
        got = seeds[np.isfinite(seeds[:, 0])]  # random witnesses: all pairwise distinct
        assert np.array_equal(got, want), (i, j)
    # _new_witnesses: newly feasible or replaced cells, never an unchanged or infeasible one
    after = _Layer(feas.copy(), q.copy(), lay.quality.copy())
    a, b = np.argwhere(feas)[0], np.argwhere(~feas)[0]
    after.q[tuple(a)] += 0.1
    after.feasible[tuple(b)] = True
    after.q[tuple(b)] = 0.0
    new = _new_witnesses(after, lay)
    assert new.sum() == 2 and new[tuple(a)] and new[tuple(b)]
