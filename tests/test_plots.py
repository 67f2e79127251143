"""The figures of reachmap.viz.plots on a small real map: content checks that can fail."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure

from reachmap.analysis.problem_types import classify
from reachmap.errors import InputError
from reachmap.viz import plots

R = 0.20  # a radius of the small_map fixture


def _legend_texts(fig: Figure) -> list[str]:
    out = []
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    for lg in legends:
        out += [t.get_text() for t in lg.get_texts()]
    return out


def _check_map_axes(ax) -> None:
    assert "[m]" in ax.get_xlabel() and "[m]" in ax.get_ylabel()
    assert ax.get_aspect() == 1.0, "a map must have equal aspect"


def _count_color(img: np.ndarray, color: str, alpha: float) -> int:
    c = np.array(to_rgba(color, alpha))
    return int(np.all(np.isclose(img, c), axis=-1).sum())


@pytest.fixture(scope="module")
def regions_fig(small_map, spot):
    return plots.plot_regions(small_map, R, robot=spot, troi_world=(1.0, -0.5), yaw=0.3)


def test_regions_axes_titles_legends(regions_fig, small_map):
    fig = regions_fig
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 4
    for ax in fig.axes:
        _check_map_axes(ax)
        assert ax.get_title()
        assert ax.get_legend() is not None
    title = fig.get_suptitle()
    pt = classify(small_map, R)
    assert small_map.robot in title and f"{R:.2f} m" in title
    assert f"Type {pt.type}" in title
    texts = " ".join(_legend_texts(fig))
    for word in ("R_o", "R_m", "arm mount", "inner boundary", "outer boundary", "TROI"):
        assert word in texts


def test_regions_overlap_is_the_classifiers(regions_fig, small_map):
    """Panel (a) paints exactly the classifier's R_o ∩ R_m cells in the overlap colour."""
    pt = classify(small_map, R)
    h = small_map.manipulation.resolution
    img = regions_fig.axes[0].images[0].get_array()
    n = _count_color(np.asarray(img), plots.OVERLAP_FILL, 0.85)
    assert n == round(pt.area_overlap / h**2)
    assert n > 0, "the default robot is a Type II problem: the overlap must show"


def test_regions_world_panel_transform(small_map):
    """The world panel puts the body where the TROI lands on a feasible cell of B."""
    tw, yaw = np.array([1.0, -0.5]), 0.7
    o = small_map.observation
    k = o.layer_for_radius(R)
    i, j = np.argwhere(o.feasible[k])[0]
    pb = np.array([[o.x[i], o.y[j]]])
    xb = plots.body_positions_world(pb, tw, yaw)[0]
    from reachmap.maps import world_to_body

    back = world_to_body(np.array([xb[0], xb[1], yaw]), tw)
    assert np.allclose(back, pb[0])
    # the image transform is the same map
    t = plots._world_image_transform(tw, yaw)
    assert np.allclose(t.transform(pb)[0], xb)


def test_side_view_uses_pinocchio_fk(spot, small_map):
    m = small_map.manipulation
    i, j = np.argwhere(m.feasible)[0]
    q = m.q[i, j]
    pts = plots.arm_points(spot, q)
    assert np.allclose(pts["tool"], spot.frame_pose(q, spot.tool)[:3, 3], atol=1e-9)
    assert np.allclose(pts["camera"], spot.frame_pose(q, spot.camera), atol=1e-9)
    assert np.allclose(pts["chain"][0], spot.frame_pose(q, spot.mount)[:3, 3], atol=1e-9)
    # the witness satisfies EPMC: tip within [eps_min, eps_max] of its cell centre
    d = np.linalg.norm(pts["tool"] - np.array([m.x[i], m.y[j], 0.0]))
    task = spot.config.task
    assert task.eps_min - 1e-6 <= d <= task.eps_max + 1e-6


def test_regions_bad_radius(small_map):
    with pytest.raises(InputError):
        plots.plot_regions(small_map, 0.9)


def test_boundaries_inner_and_outer():
    x = y = np.arange(-10, 11) * 0.1
    px, py = np.meshgrid(x, y, indexing="ij")
    rho = np.hypot(px, py)
    ring = (rho >= 0.3) & (rho <= 0.8)
    outer, inner = plots.boundaries(x, y, ring)
    assert len(outer) == 1 and len(inner) == 1
    ro = np.hypot(*outer[0].T)
    ri = np.hypot(*inner[0].T)
    assert ro.min() > 0.75 and ri.max() < 0.40
    # a disc has no inner boundary
    outer, inner = plots.boundaries(x, y, rho <= 0.5)
    assert len(outer) == 1 and inner == []


def test_offset_grids_match_classifier(small_map):
    """The shifted R_m of the type panels has the classifier's overlap (small shift)."""
    off = (0.2, -0.12)
    h = small_map.manipulation.resolution
    di, dj = round(off[0] / h), round(off[1] / h)
    k = small_map.observation.layer_for_radius(R)
    _, _, fo, fm = plots._offset_grids(small_map.manipulation.x, small_map.manipulation.y,
                                       small_map.observation.feasible[k],
                                       small_map.manipulation.feasible, di, dj)
    pt = classify(small_map, R, off)
    assert (fo & fm).sum() == round(pt.area_overlap / h**2)
    assert fm.sum() == small_map.manipulation.feasible.sum()  # nothing cut off


def test_problem_types_panels(small_map):
    cases = [plots.ProblemCase(small_map, R, label="default robot", expected="II"),
             plots.ProblemCase(small_map, R, (2.5, 0.0), label="MPOI 2.5 m ahead",
                               expected="IV")]
    fig = plots.plot_problem_types(cases)
    axs = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axs) == 2
    for ax, c in zip(axs, cases, strict=True):
        _check_map_axes(ax)
        pt = classify(c.reach_map, c.r, c.mpoi_offset)
        assert f"classifier: Type {pt.type}" in ax.get_title()
        assert c.label in ax.get_title()
    assert fig.legends and "MPOI" in _legend_texts(fig)
    assert "problem types" in fig.get_suptitle()
    with pytest.raises(InputError):
        plots.plot_problem_types([])


def test_variant_toml_edit():
    from reachmap.model.registry import parse_toml, read_robot

    src = read_robot("spot_z1")
    t = plots._toml_with(src.toml_text, {("camera", "fx"): 3000.0, ("task", "delta"): 0.1})
    cfg = parse_toml(t, "test")
    assert cfg.camera.fx == 3000.0 and cfg.task.delta == 0.1
    assert cfg.camera.fy == src.config.camera.fy
    with pytest.raises(InputError):
        plots._toml_with(src.toml_text, {("camera", "no_such_key"): 1.0})


@pytest.fixture(scope="module")
def plan_args():
    return dict(start=(-1.2, -0.4, 0.0), troi=(1.0, 0.1, R), end=(2.8, 0.8, 0.0))


def test_plan_figure(small_map, spot, plan_args):
    fig = plots.plot_plan(small_map, robot=spot, mpoi=(1.05, 0.0), n_samples=50, **plan_args)
    assert len(fig.axes) == 3
    _check_map_axes(fig.axes[0])
    for ax, name in zip(fig.axes, ("a: deterministic", "b: decoupled", "c: CAPM"),
                        strict=True):
        assert ax.get_aspect() == 1.0 and "[m]" in ax.get_xlabel()
        assert name in ax.get_title()
        labels = {t.get_text() for t in ax.texts}
        assert {"x0", "k1", "kmax"} <= labels
        if name != "a: deterministic":
            assert "k3" in labels and "p(k1)" in ax.get_title()
    texts = " ".join(_legend_texts(fig))
    assert "act in place" in texts and "reposition" in texts and "MPOI samples" in texts
    assert small_map.robot in fig.get_suptitle() and "TROI" in fig.get_suptitle()


def test_plan_figure_rings_and_errors(small_map, plan_args):
    from reachmap.planning.study import default_rings

    fig = plots.plot_plan(default_rings(), n_samples=20, algorithms=("b", "c"), **plan_args)
    assert len(fig.axes) == 2 and "rings" in fig.get_suptitle()
    with pytest.raises(InputError):
        plots.plot_plan(small_map, plan_args["start"], (1.0, 0.1, 0.9), plan_args["end"])
    with pytest.raises(InputError):
        plots.plot_plan(small_map, algorithms=("z",), **plan_args)


def test_study_figure():
    from reachmap.planning.study import StudyConfig, default_rings, run_study

    res = run_study(default_rings(), StudyConfig(n=3, seed=2))
    fig = plots.plot_study(res)
    ax_t, ax, ax_e = fig.axes
    cells = [c.get_text().get_text() for t in ax_t.tables for c in t.get_celld().values()]
    assert f"{100 * res.success_rate('a'):.1f}" in cells
    assert f"{res.eta_bc()[0]:.3f}" in cells
    assert f"{res.avg_cost('c')[-1]:.2f}" in cells
    assert ax.get_ylabel() and "[m]" in ax_e.get_xlabel() and "η_bc" in ax_e.get_ylabel()
    for a, line in zip("abc", ax.lines[::2], strict=True):  # this run's curves
        assert np.allclose(line.get_ydata(), res.avg_cost(a))
    assert np.allclose([b.get_height() for b in ax_e.patches], res.eta_bc())
    assert any("c: CAPM" in t for t in _legend_texts(fig))
    assert "N = 3" in fig.get_suptitle() and "rings" in fig.get_suptitle()


@pytest.mark.parametrize("suffix", [".png", ".pdf", ".svg"])
def test_save_formats(tmp_path, suffix):
    fig = Figure()
    fig.add_subplot().plot([0, 1], [0, 1])
    p = plots.save_figure(fig, tmp_path / "sub" / f"f{suffix}")
    assert p.is_file() and p.stat().st_size > 100


def test_save_bad_suffix(tmp_path):
    with pytest.raises(InputError):
        plots.save_figure(Figure(), tmp_path / "f.txt")


def test_cli_plot(small_map_file, tmp_path, capsys):
    from reachmap.cli._main import main

    out = tmp_path / "regions.png"
    assert main(["plot", "regions", "--map", str(small_map_file), "--r", str(R), "--out",
                 str(out)]) == 0
    assert out.is_file() and out.read_bytes()[:4] == b"\x89PNG"
    out2 = tmp_path / "plan.svg"
    assert main(["plot", "plan", "--map", str(small_map_file), "--start", "-1.2,-0.4,0",
                 "--troi", f"1.0,0.1,{R}", "--end", "2.8,0.8,0", "--n", "20", "--out",
                 str(out2)]) == 0
    assert out2.is_file()
    capsys.readouterr()
    assert main(["plot", "regions", "--map", str(small_map_file), "--r", "0.9", "--out",
                 str(tmp_path / "x.png")]) == 2
    assert main(["plot", "regions", "--map", str(small_map_file), "--out",
                 str(tmp_path / "x.gif")]) == 2
    assert main(["plot", "plan", "--map", str(small_map_file), "--start", "1,2", "--out",
                 str(tmp_path / "y.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(e.startswith("reachmap: error:") for e in err)
