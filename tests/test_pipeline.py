"""The build as a pipeline: the pinned small build, the pipeline edited in one line, the
checkpoints it names, the config records and the old flat layout, the progress report,
and passes on small synthetic layers."""

from __future__ import annotations

import hashlib
import io
import json
from types import SimpleNamespace

import numpy as np
import pytest

from reachmap.builder import (
    DEFAULT_PIPELINE,
    Backward,
    BuildConfig,
    CascadeConfig,
    Pass,
    Seeding,
    Stage,
    Step,
    build_maps,
)
from reachmap.builder._context import OBS, _Open
from reachmap.builder._flood import _Flood
from reachmap.builder._layers import _Layer
from reachmap.builder.progress import _Reporter, progress_bar
from reachmap.config import GridConfig
from reachmap.errors import ConfigError
from reachmap.ik import IKResult


def _sha(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def _digests(m) -> dict[str, str]:
    out = {}
    for name in ("manipulation", "observation"):
        part = getattr(m, name)
        out[f"{name}.feasible"] = _sha(part.feasible.astype(np.uint8))
        out[f"{name}.q"] = _sha(part.q)
        out[f"{name}.quality"] = _sha(part.quality)
    return out


# The small_map fixture (tests/conftest.py: 4 cm, r = 0.20 and 0.30 m, 30,000 samples,
# seed 1) as the single-module builder made it before the pipeline (commit 9a47be3):
# SHA-256 of the uint8 feasible bytes and of the float64 q and quality arrays.
SMALL_PIN = {
    "manipulation.feasible": "d1acafc14c25076513bd33a3520ea0dce30cca824e41888194c65b7c76a72c15",
    "manipulation.q": "b0a7ef662c5bca4826604261de5d3f66007d145038e730e9bc7d2419cb237d36",
    "manipulation.quality": "67e378a7f672b5b1c2b8f4297717d364e16598714279461cd4699576acb8e1af",
    "observation.feasible": "c7ca07bafd2ddb6684ccaf4e39c4d7c288b31f180c0822c2f2ea1e0be7b57c47",
    "observation.q": "004f66f5a46b199bb7a0bedee17c9900185467a9b31d92527ac98190267c2496",
    "observation.quality": "46858e143c49bd9ce9cf56b14f224a2723044e23143cf32f7023d8a73efc43d8",
}
# The same on three radii (0.26, 0.28, 0.30 m), where the cascade adds 46 R_o cells.
THREE_PIN = {
    "manipulation.feasible": "d1acafc14c25076513bd33a3520ea0dce30cca824e41888194c65b7c76a72c15",
    "manipulation.q": "b0a7ef662c5bca4826604261de5d3f66007d145038e730e9bc7d2419cb237d36",
    "manipulation.quality": "67e378a7f672b5b1c2b8f4297717d364e16598714279461cd4699576acb8e1af",
    "observation.feasible": "0c04b64db9a4a9f603baa8490aa0a4277a580096ba657d0676f6806d394b0140",
    "observation.q": "4d3e8a936e1b6a81833a1b6ddf8e87be81e4b9a1c1576e6169229f57a0e88507",
    "observation.quality": "f76effda5a1547c2c77f64e511cf3c0f6b2d752e500d0f2d808ee690be440795",
}
THREE_GRID = GridConfig(resolution=0.04, r_min=0.26, r_max=0.30, r_step=0.02)


def test_small_build_is_pinned(small_map):
    """The pipeline builds exactly the map the single-module builder built."""
    assert small_map.manipulation.feasible.sum() == 1106
    assert small_map.observation.feasible.sum() == 5822
    assert _digests(small_map) == SMALL_PIN


@pytest.mark.slow
def test_three_radius_build_is_pinned_and_its_cascade_only_adds_valid_cells(
        spot, spot_source, tmp_path):
    """Three radii (the cascade works): the map is pinned, the cascade adds 46 cells to
    the layers as the last passes left them (read back from their checkpoints), keeps
    every cell, and what it adds holds NSV at the cell centres."""
    from reachmap.constraints import nsv
    from reachmap.model.kinematics import fk_batch

    m = build_maps(spot, spot_source.urdf_text, spot_source.toml_text, spot_source.sha256,
                   BuildConfig(grid=THREE_GRID, n_samples=30_000, seed=1),
                   checkpoint_dir=tmp_path)
    assert _digests(m) == THREE_PIN
    before = np.stack([np.load(tmp_path / f"observation_last_{k:02d}.npz")["feasible"]
                       for k in range(3)])
    after = m.observation.feasible.astype(bool)
    assert np.all(after >= before)
    assert m.extra["cascade_observation"]["gained"] == int(after.sum() - before.sum()) == 46
    o, cam = m.observation, spot.config.camera
    for k, i, j in np.argwhere(after & ~before):
        T = fk_batch(spot.chain, spot.camera, o.q[k, i, j][None])[0]
        c, r = np.array([o.x[i], o.y[j]]), float(o.r[k])
        assert nsv.coverage_margin(T, cam, c, r) >= 0.0
        assert nsv.area_ratio(T, cam, c, r) >= spot.config.task.delta - 1e-9


# ----- the pipeline, edited in one line
TINY = dict(grid=GridConfig(resolution=0.08, r_min=0.26, r_max=0.30, r_step=0.02),
            n_samples=6_000, seed=3)


def _build(spot, spot_source, cfg, **kw):
    return build_maps(spot, spot_source.urdf_text, spot_source.toml_text, spot_source.sha256,
                      cfg, **kw)


def _same(a, b) -> bool:
    return all(np.array_equal(getattr(a, n).feasible, getattr(b, n).feasible)
               and np.array_equal(getattr(a, n).q, getattr(b, n).q, equal_nan=True)
               for n in ("manipulation", "observation"))


@pytest.mark.slow
def test_a_pipeline_without_the_cascade_is_the_build_with_the_cascade_off(spot, spot_source):
    no_cascade = [s for s in DEFAULT_PIPELINE if s.name != "observation_cascade"]
    a = _build(spot, spot_source, BuildConfig(**TINY), pipeline=no_cascade)
    b = _build(spot, spot_source, BuildConfig(**TINY, cascade=CascadeConfig(enabled=False)))
    assert _same(a, b)
    assert b.extra["cascade_observation"] == {"seconds": 0.0, "gained": 0}
    assert a.extra["pipeline"] == [s.describe() for s in no_cascade]
    assert [s["stage"] for s in a.extra["stages"]] == [s.name for s in no_cascade]
    assert b.extra["stages"][-1]["passes"] == []  # the stage is there, its pass is off


@pytest.mark.slow
def test_a_reordered_pipeline_names_its_checkpoints_and_resumes(spot, spot_source, tmp_path):
    """Moving a stage is one line; its checkpoints follow the stage names, a rerun in the
    same folder resumes to the same map, and another pipeline in that folder starts over
    (its meta.json names the pipeline)."""
    p = list(DEFAULT_PIPELINE)
    p[2], p[3] = p[3], p[2]  # the last passes before the backward pass
    a = _build(spot, spot_source, BuildConfig(**TINY), pipeline=p, checkpoint_dir=tmp_path)
    names = sorted(f.name for f in tmp_path.glob("*.npz"))
    want = sorted(["manipulation.npz"] + [f"{s}_{k:02d}.npz" for k in range(3) for s in (
        "observation", "observation_back", "observation_last")] + [
        f"observation_cascade_{k:02d}.npz" for k in range(4)])
    assert names == want
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["pipeline"] == [s.describe() for s in p]
    again = _build(spot, spot_source, BuildConfig(**TINY), pipeline=p, checkpoint_dir=tmp_path)
    assert _same(a, again)
    assert again.extra["seconds_manipulation"] == a.extra["seconds_manipulation"]  # loaded
    default = _build(spot, spot_source, BuildConfig(**TINY), checkpoint_dir=tmp_path)
    assert default.extra["seconds_manipulation"] != a.extra["seconds_manipulation"]
    assert json.loads((tmp_path / "meta.json").read_text())["pipeline"] == [
        s.describe() for s in DEFAULT_PIPELINE]


def test_a_pipeline_needs_unique_stage_names_and_both_forward_stages(spot, spot_source):
    with pytest.raises(ConfigError, match="unique"):
        _build(spot, spot_source, BuildConfig(**TINY),
               pipeline=list(DEFAULT_PIPELINE) + [DEFAULT_PIPELINE[2]])
    with pytest.raises(ConfigError, match="forward"):
        _build(spot, spot_source, BuildConfig(**TINY), pipeline=DEFAULT_PIPELINE[1:])


def test_the_default_pipeline_runs_in_the_documented_order():
    assert [s.describe() for s in DEFAULT_PIPELINE] == [
        "manipulation: forward, mirror", "observation: forward",
        "observation_back: backward", "observation_last: branch, turn, mirror",
        "observation_cascade: cascade"]


# ----- the config records
# BuildConfig().to_dict() of the single-module builder (commit 9a47be3): the flat layout
# that every map built before 2026-12-21 stores in config_json["build"]
OLD_DEFAULTS = json.loads("""{"grid": {"resolution": 0.01, "r_min": 0.2, "r_max": 0.3,
"r_step": 0.01, "extent": null}, "collision": true, "seed": 0, "n_samples": 200000,
"max_seeds": 8, "sample_seeds": 16, "sample_seeds_next_o": 4, "restarts_next_o": 0,
"roll_variants": 12, "restarts_m": 16, "restarts_o": 8, "closure_restarts_m": 128,
"closure_iters_m": 150, "closure_restarts_o": 0, "closure_iters_o": 0,
"closure_refine_o": 30, "closure_refine_seeds_o": 6, "closure_occlusion_seeds_o": 6,
"closure_stop_m": 0.1, "closure_perturb_m": 16, "closure_sigma_m": 0.4,
"collision_retries": 2, "collision_early_o": false, "closure_perturb_o": 0,
"closure_sigma_o": 0.15, "miss_points_o": 1, "miss_window_o": 0.02, "miss_copies_o": 8,
"clear_iters_o": 30, "clear_seeds_o": 4, "clear_iters_m": 0, "clear_seeds_m": 4,
"margin": 0.15, "pointat_iters": 60, "cone_m": true, "closure_cone_m": true,
"cone_margins_m": [0.25, 0.02], "view_iters": 10, "view_good": 0.05,
"occlusion_ring": 128, "backward_pass": true, "cross_layer_seeds": 4,
"backward_close": true, "backward_same_layer": 0, "backward_occlusion_seeds_o": 6,
"seed_distinct": 0.02, "view_refine_iters": 30, "view_refine_seeds": 2,
"branch_seeds_o": 0, "branch_window": 5, "branch_min_rad": 1.0, "turn_offsets": 2,
"turn_seeds": 2, "turn_joint": 0, "turn_min_rad": 2.0, "mirror": true, "cascade_o": true,
"cascade_window": 4, "floods": 1}""")


def test_old_flat_config_of_todays_defaults_is_the_new_default():
    assert BuildConfig.from_dict(OLD_DEFAULTS) == BuildConfig()
    old = dict(OLD_DEFAULTS, closure_sigma_m=0.3, sample_seeds=5, cascade_o=False)
    cfg = BuildConfig.from_dict(old)
    assert cfg.manip.closure_sigma == 0.3 and cfg.obs.closure_sigma == 0.15
    assert cfg.manip.sample_seeds == cfg.obs.sample_seeds == 5
    assert cfg.cascade.enabled is False


def test_new_config_round_trips_through_json():
    import dataclasses

    cfg = BuildConfig(grid=GridConfig(resolution=0.05, extent=(-1.0, 1.0, -1.0, 1.0)),
                      seed=4, manip=dataclasses.replace(BuildConfig().manip, restarts=3))
    d = json.loads(json.dumps(cfg.to_dict()))
    assert BuildConfig.from_dict(d) == cfg
    assert d["manip"]["restarts"] == 3 and d["seed"] == 4 and d["mirror"] is True
    assert BuildConfig.from_dict({}) == BuildConfig()


@pytest.mark.parametrize("bad, match", [
    ({"closure_sigma_m": 0.4, "manip": {}}, "mixes"),
    ({"restarts": 3}, "unknown field 'restarts'"),
    ({"manip": {"restarts_m": 3}}, "unknown field"),
    ({"manip": {"closure_sigma": -1.0}}, "build: manip.closure_sigma must"),
    ({"obs": 3}, "build: obs must be a JSON object"),
    ({"grid": {"resolution": -1}}, "grid"),
])
def test_bad_config_dicts_name_the_field(bad, match):
    with pytest.raises(ConfigError, match=match):
        BuildConfig.from_dict(bad)


# ----- progress
def _fake_build(costs: list[float], seconds: list[float], floods: int = 1):
    """Feed a reporter and the line display as a build whose units have these estimated
    costs and take these seconds on a fake clock; returns the (done, total) calls and the
    lines written."""
    now = [0.0]
    out = io.StringIO()
    cb, close = progress_bar(stream=out, tty=False, clock=lambda: now[0])
    calls = []

    def spy(stage, done, total, info):
        calls.append((now[0], done, total))
        cb(stage, done, total, info)

    rep = _Reporter(spy)
    rep.floods = floods
    for f in range(floods):
        rep.flood = f
        rep.start(costs)
        for k, s in enumerate(seconds):
            for t in range(3):  # progress within the unit
                now[0] += s / 4
                rep.note(f"unit {k}", f"{t} cells")
            now[0] += s / 4
            rep.done(f"unit {k}", "done")
    rep.finish("maps", "done")
    close()
    return calls, out.getvalue().splitlines()


def test_progress_never_shows_100_percent_before_the_end_and_writes_a_line_per_unit():
    costs = [9.0, 40.0, 75.0] + [5.0] * 10 + [2.0] * 11 + [0.01]
    calls, lines = _fake_build(costs, costs)
    assert [c[1] for c in calls] == sorted(c[1] for c in calls)  # never backwards
    total = calls[0][2]
    assert all(done < total for _, done, _ in calls[:-1]) and calls[-1][1] == total
    assert len(lines) == len(costs) + 1  # one per unit and one at the end
    assert all("100%" not in line for line in lines[:-1]) and "100%" in lines[-1]
    # two floods: one total for both, still one line per unit
    calls, lines = _fake_build(costs, costs, floods=2)
    assert len({c[2] for c in calls}) == 1 and len(lines) == 2 * len(costs) + 1
    assert all("100%" not in line for line in lines[:-1])


def test_progress_eta_is_within_a_factor_2_from_a_quarter_of_the_way():
    """Units that take 0.5 .. 1.6 times their estimated cost: from 25 % of the work on,
    elapsed * (total - done) / done is within a factor of 2 of the time really left."""
    rng = np.random.default_rng(0)
    costs = [9.0, 40.0, 75.0] + [5.0] * 10 + [2.0] * 11 + [1.5] * 11 + [0.5] * 20
    seconds = [c * rng.uniform(0.5, 1.6) for c in costs]
    calls, _ = _fake_build(costs, seconds)
    end = calls[-1][0]
    for t, done, total in calls[:-1]:
        if done >= total / 4 and end - t > 1.0:
            eta = t * (total - done) / done
            assert 0.5 <= eta / (end - t) <= 2.0, (t, done, total)


def _default_build_units(compile_s=None):
    """The progress weights of the default build (its grid, every pass on) and its layers'
    real seconds: the weights scaled to REFERENCE_SECONDS."""
    import types

    from reachmap.builder._pipeline import (
        DEFAULT_PIPELINE,
        REFERENCE_CELLS,
        REFERENCE_SECONDS,
        _stage_steps,
    )

    cfg = BuildConfig()
    b = types.SimpleNamespace(cfg=cfg, radii=cfg.grid.radii, shape=(464, REFERENCE_CELLS // 464),
                              jm=np.arange(3), turn_joint=lambda: 0)
    warm = _stage_steps(b, DEFAULT_PIPELINE)
    return _stage_steps(b, DEFAULT_PIPELINE, compile_s), warm, REFERENCE_SECONDS / sum(warm)


@pytest.mark.parametrize("background", [True, False])
def test_progress_eta_of_a_cold_build_is_within_a_factor_2_from_a_quarter_of_the_way(
        background):
    """A first build compiles the kernels: the sampling's, R_m's and R_o's before their first
    layers (R_o's in a second process: no wait). With the compile times in the weights the
    estimate holds; without them (weights of a warm build) it would be off by more."""
    from reachmap.builder._warmup import COMPILE_SECONDS, Warmup

    w = Warmup(object() if background else None, dict.fromkeys(COMPILE_SECONDS, True))
    cold, warm, s_per_unit = _default_build_units(w.compile_seconds())
    rng = np.random.default_rng(1)
    seconds = [c * s_per_unit * rng.uniform(0.7, 1.4) for c in warm]
    first_o = 1 + 1  # the sampling, R_m's one layer, then R_o's first
    seconds[0] += COMPILE_SECONDS["sampling"]
    seconds[1] += COMPILE_SECONDS["manipulation"]
    if not background:  # else compiled in the second process, ready in time
        seconds[first_o] += COMPILE_SECONDS["observation"]

    def worst(costs):
        calls, _ = _fake_build(costs, seconds)
        end, out = calls[-1][0], 1.0
        for t, done, total in calls[:-1]:
            if done >= total / 4 and end - t > 1.0:
                r = t * (total - done) / done / (end - t)
                out = max(out, r, 1 / r)
        return out

    assert worst(cold) <= 2.0
    assert worst(warm) > worst(cold)  # the compile weights are what makes it hold


def test_progress_bar_on_a_terminal_rounds_down():
    out = io.StringIO()
    cb, close = progress_bar(stream=out, tty=True)
    cb("R_o r=0.30: cascade", 999, 1000, "12 cells")
    close()
    text = out.getvalue()
    assert " 99%" in text and "100%" not in text and "R_o r=0.30: cascade" in text


# ----- passes on small synthetic layers
NQ = 2


def _target(cells: np.ndarray) -> np.ndarray:
    """The toy problem's one solution of each cell (m, 2) -> (m, NQ) [rad]."""
    return 0.1 * cells.astype(float)


def _toy_solver(region: np.ndarray, calls: list, name: str):
    """Solves a cell of ``region`` (bool (nx, ny)) from a seed within 0.35 rad of its
    solution, exactly."""
    def solve(cells, seeds):
        calls.append((name, cells.copy()))
        t = _target(cells)[:, None, :]
        with np.errstate(invalid="ignore"):
            near = np.abs(seeds - t).max(axis=2) < 0.35
        ok = near & region[cells[:, 0], cells[:, 1]][:, None]
        q = np.where(ok[..., None], np.broadcast_to(t, seeds.shape), seeds)
        qual = np.where(ok, 1.0 - np.abs(seeds - t).max(axis=2), -np.inf)
        return IKResult(q, ok, qual, np.zeros(seeds.shape[:2] + (2,)))
    return solve


def _toy_layer(feasible: np.ndarray) -> _Layer:
    cells = np.argwhere(np.ones(feasible.shape, bool))
    q = _target(cells).reshape(feasible.shape + (NQ,))
    return _Layer(feasible.copy(), np.where(feasible[..., None], q, np.nan),
                  np.where(feasible, 1.0, -np.inf))


def test_backward_pass_reaches_an_island_from_the_next_radius():
    """Layer 0's feasible set has two parts, of which its flood found one; layer 1's is
    one strip. The backward pass on layer 0 tries the border of its part from the
    witnesses of layer 1 (with the adjacent solver, which fails there: the gap), then the
    cells feasible at layer 1 with no feasible neighbour at layer 0 from that witness
    (with the layer's own solver), finds the island and grows it; the gap stays empty."""
    shape = (12, 3)
    region0 = np.zeros(shape, bool)
    region0[:4] = region0[6:9] = True
    f0 = np.zeros(shape, bool)
    f0[:4] = True
    f1 = np.zeros(shape, bool)
    f1[:10] = True
    layers = [_toy_layer(f0), _toy_layer(f1)]
    calls = []
    b = SimpleNamespace(
        radii=np.array([0.2, 0.3]), cfg=BuildConfig(),
        layer=lambda which, k: layers[k],
        solvers=SimpleNamespace(view_adjacent=lambda r: _toy_solver(region0, calls,
                                                                    "adjacent")),
        mirror=lambda w: 0)
    fl = _Flood(shape, NQ, _toy_solver(region0, calls, "own"), None, max_seeds=4,
                limits=(-np.ones(NQ) * 5, np.ones(NQ) * 5))
    fl.resume(layers[0])
    w = _Open(fl, (None, np.zeros((0, NQ))))
    Backward().apply(b, w, Step(0, 0))
    assert [c[0] for c in calls[:2]] == ["adjacent", "own"]
    assert {tuple(c) for c in calls[0][1]} == {(4, j) for j in range(3)}  # the border
    assert {tuple(c) for c in calls[1][1]} == {(i, j) for i in range(5, 10) for j in range(3)}
    np.testing.assert_array_equal(fl.layer.feasible, region0)
    np.testing.assert_allclose(fl.layer.q[7, 1], [0.7, 0.1])


class _OneBatch(Pass):
    name = "one batch"

    def __init__(self, cells, seeds):
        self.batch = Seeding(cells, seeds)

    def seeds(self, b, w, step):
        yield self.batch


def test_a_pass_grows_and_closes_only_where_it_gained_and_skips_cells_without_seeds():
    shape = (6, 1)
    region = np.ones(shape, bool)
    calls: list = []
    fl = _Flood(shape, NQ, _toy_solver(region, calls, "own"), None, max_seeds=4)
    grown = []
    w = _Open(fl, (None, np.zeros((0, NQ))))
    w.grow = lambda: grown.append("grow")  # type: ignore[method-assign]
    w.close = lambda: grown.append("close")  # type: ignore[method-assign]
    b = SimpleNamespace(mirror=lambda w: grown.append("mirror"))
    cells = np.array([[0, 0], [3, 0]])
    nan = np.full((1, NQ), np.nan)
    far = np.array([[9.0, 9.0]])  # a seed the solver cannot use
    _OneBatch(cells, np.stack([far, nan])).apply(b, w, Step(0, 0))
    assert grown == [] and calls[0][1].tolist() == [[0, 0]]  # (3, 0) had no seed
    _OneBatch(cells, np.stack([_target(cells[:1]), nan])).apply(b, w, Step(0, 0))
    assert grown == ["grow", "close"] and fl.layer.feasible[0, 0]


def test_every_default_pass_says_what_it_is():
    for stage in DEFAULT_PIPELINE:
        assert isinstance(stage, Stage) and stage.passes
        assert stage.map in ("manipulation", OBS)
        for p in stage.passes:
            assert p.name and (type(p).__doc__ or "").strip()


def _two_branch_solver(region: np.ndarray, calls: list):
    """Like :func:`_toy_solver`, with a second branch: the solution moved by 3 rad in the
    first joint; a seed converges to the branch it is within 0.35 rad of."""
    off = np.array([3.0, 0.0])

    def solve(cells, seeds):
        calls.append(cells.copy())
        t = _target(cells)[:, None, :]
        with np.errstate(invalid="ignore"):
            d0 = np.abs(seeds - t).max(axis=2)
            d1 = np.abs(seeds - t - off).max(axis=2)
        on1 = d1 < d0
        d = np.where(on1, d1, d0)
        ok = (d < 0.35) & region[cells[:, 0], cells[:, 1]][:, None]
        sol = np.where(on1[..., None], t + off, t)
        q = np.where(ok[..., None], sol, seeds)
        return IKResult(q, ok, np.where(ok, 1.0 - d, -np.inf), np.zeros(seeds.shape[:2] + (2,)))
    return solve


@pytest.mark.parametrize("other_branch", [True, False])
def test_cascade_carries_new_witnesses_of_another_branch_to_the_next_radius(other_branch):
    """Layer 1 gained cells (i = 5, 6) in the last passes. If their witnesses are of
    another branch than layer 0's own nearby, they seed layer 0's border cells near them
    (with the adjacent solver) and layer 0 grows on that branch as far as it is feasible;
    if they are of the layer's own branch (the backward pass tried those), nothing is
    solved."""
    from reachmap.builder import Cascade

    shape = (10, 3)
    region0 = np.zeros(shape, bool)
    region0[:7] = True
    f0 = np.zeros(shape, bool)
    f0[:4] = True
    f1 = np.zeros(shape, bool)
    f1[:7] = True
    lay0, lay1 = _toy_layer(f0), _toy_layer(f1)
    if other_branch:
        lay1.q[5:7, :, 0] += 3.0
    fresh = np.zeros(shape, bool)
    fresh[5:7] = True
    layers = [lay0, lay1]
    calls: list = []
    b = SimpleNamespace(
        radii=np.array([0.2, 0.3]), cfg=BuildConfig(), layer=lambda which, k: layers[k],
        scratch={"cascade": [np.zeros(shape, bool), fresh]},
        solvers=SimpleNamespace(view_adjacent=lambda r: _two_branch_solver(region0, calls)),
        mirror=lambda w: 0)
    fl = _Flood(shape, NQ, _two_branch_solver(region0, calls), None, max_seeds=4)
    fl.resume(lay0)
    Cascade().apply(b, _Open(fl, (None, np.zeros((0, NQ)))), Step(0, 0, src=1))
    if not other_branch:
        assert calls == [] and np.array_equal(fl.layer.feasible, f0)
        return
    assert {tuple(c) for c in calls[0]} == {(4, j) for j in range(3)}  # border near them
    np.testing.assert_array_equal(fl.layer.feasible, region0)
    np.testing.assert_allclose(fl.layer.q[6, 2], [3.6, 0.2])  # grown on the other branch
    np.testing.assert_allclose(fl.layer.q[2, 2], [0.2, 0.2])  # its own cells unchanged


def test_progress_lines_give_no_estimate_before_five_percent():
    """The first unit (forward sampling, and on a first build the compilation) says
    nothing about the rest: no "left" estimate before 5 % of the work."""
    from reachmap.builder.progress import ETA_FROM

    costs = [1.0] + [10.0] * 10
    _, lines = _fake_build(costs, [30.0] + [10.0] * 10)
    first = lines[0]
    assert "elapsed" in first and "left" not in first, first
    assert all("left" in ln for ln in lines[1:-1])
    assert ETA_FROM == 0.05
