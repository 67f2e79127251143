"""The figure of a planned field (reachmap.viz.field) and ``reachmap plot field``: drawn from a
hand-written plan of the ``field plan --json`` contract; content checks that can fail."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
from matplotlib.patches import Circle
from matplotlib.quiver import Quiver

from reachmap.errors import InputError
from reachmap.field._input import Field
from reachmap.viz import field as vf

TROIS = {"t1": (1.0, 1.0, 0.25), "t2": (1.5, 1.2, 0.22), "t3": (3.0, 0.5, 0.20),
         "t4": (0.5, 3.0, 0.25), "t5": (2.0, 3.5, 0.30)}
DISC = (1.27, 1.10, 0.52)  # encloses t1 and t2: |c - c_i| + r_i <= R


def _pose(x: float, y: float, yaw: float = 0.0) -> dict[str, float]:
    return {"x": x, "y": y, "yaw": yaw}


def _group_steps(gid, members, k1, repos, p):
    steps = [{"kind": "move", "body": _pose(*k1), "trois": list(members), "p": 1.0,
              "group": gid},
             {"kind": "view", "body": _pose(*k1), "trois": list(members), "p": 1.0,
              "group": gid},
             {"kind": "act", "body": _pose(*k1), "trois": list(members), "p": p,
              "group": gid, "branch": "in_place"}]
    if repos is not None:
        steps.append({"kind": "act", "body": _pose(*repos), "trois": list(members),
                      "p": 1 - p, "group": gid, "branch": "repositioned"})
    return steps


def make_plan() -> dict:
    """Two robots; robot 0: the shared-view group g1 (t1, t2), then g2 (t3) with a
    repositioning stance; robot 1: g3 (t4), g4 (t5) with a repositioning stance."""
    groups = [
        {"id": "g1", "trois": ["t1", "t2"], "shared_view": True,
         "view_disc": {"x": DISC[0], "y": DISC[1], "r": DISC[2]}, "p": 0.8},
        {"id": "g2", "trois": ["t3"], "shared_view": False, "view_disc": None, "p": 0.6},
        {"id": "g3", "trois": ["t4"], "shared_view": False, "view_disc": None, "p": 1.0},
        {"id": "g4", "trois": ["t5"], "shared_view": False, "view_disc": None, "p": 0.7},
    ]
    r0 = {"robot": 0, "start": _pose(0, 0, 0), "end": _pose(4, 0, 0), "order": ["t1", "t2", "t3"],
          "groups": ["g1", "g2"], "expected_energy": 5.5,
          "steps": _group_steps("g1", ["t1", "t2"], (0.6, 0.4, 0.8), None, 1.0)
          + _group_steps("g2", ["t3"], (2.4, 0.2, 0.3), (3.3, 0.0, 1.9), 0.6)}
    r1 = {"robot": 1, "start": _pose(0, 0.5, 1.57), "end": _pose(0, 4.5, 0),
          "order": ["t4", "t5"], "groups": ["g3", "g4"], "expected_energy": 4.25,
          "steps": _group_steps("g3", ["t4"], (0.2, 2.5, 1.2), None, 1.0)
          + _group_steps("g4", ["t5"], (1.5, 3.0, 0.7), (2.6, 3.1, 2.6), 0.7)}
    return {"expected_energy": 9.75, "energy_unit": "energy units",
            "cost_model": {"gamma": 1.0}, "mpoi_model": {"sigma2": 0.01},
            "trois": [{"id": k, "x": x, "y": y, "r": r, "h": 0.0}
                      for k, (x, y, r) in TROIS.items()],
            "groups": groups, "routes": [r0, r1],
            "baseline": {"name": "one_at_a_time_nearest_neighbour", "expected_energy": 13.0},
            "robots": 2}


@pytest.fixture(scope="module")
def fig():
    return vf.field_figure(make_plan())


def _legend(fig) -> list[str]:
    return [t.get_text() for lg in fig.legends for t in lg.get_texts()]


def test_geometry_and_conventions(fig):
    ax = fig.axes[0]
    assert ax.get_aspect() == 1.0
    assert "[m]" in ax.get_xlabel() and "[m]" in ax.get_ylabel()
    circles = [p for p in ax.patches if isinstance(p, Circle)]
    filled = [c for c in circles if (c.get_gid() or "").startswith("troi:")]
    assert all(c.get_facecolor()[3] < 0.5 for c in filled)  # filled light
    assert sorted((round(c.center[0], 6), round(c.center[1], 6), round(c.radius, 6))
                  for c in filled) == sorted(TROIS.values())
    discs = [c for c in circles if (c.get_gid() or "").startswith("view_disc:")]
    assert len(discs) == 1 and discs[0].get_gid() == "view_disc:g1"
    assert np.allclose([*discs[0].center, discs[0].radius], DISC)
    assert discs[0].get_linestyle() not in ("-", "solid")
    # the shared disc is in robot 0's colour (it visits g1)
    assert np.allclose(discs[0].get_edgecolor()[:3],
                       [int(vf.route_color(0)[i:i + 2], 16) / 255 for i in (1, 3, 5)])
    # everything drawn is inside the axes limits
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    for x, y, r in TROIS.values():
        assert x0 <= x - r and x + r <= x1 and y0 <= y - r and y + r <= y1


def test_routes_through_the_move_stances(fig):
    ax = fig.axes[0]
    routes = {ln.get_gid(): ln for ln in ax.lines if (ln.get_gid() or "").startswith("route:")}
    assert set(routes) == {"route:0", "route:1"}
    xy0 = np.column_stack(routes["route:0"].get_data())
    assert np.allclose(xy0, [(0, 0), (0.6, 0.4), (2.4, 0.2), (4, 0)])
    xy1 = np.column_stack(routes["route:1"].get_data())
    assert np.allclose(xy1, [(0, 0.5), (0.2, 2.5), (1.5, 3.0), (0, 4.5)])
    assert routes["route:0"].get_color() != routes["route:1"].get_color()
    # the repositioned stances: a dotted line from k1 and a hollow marker each
    dotted = [ln for ln in ax.lines if ln.get_linestyle() == ":"]
    ends = sorted(tuple(np.round(np.column_stack(ln.get_data())[1], 6)) for ln in dotted)
    assert ends == [(2.6, 3.1), (3.3, 0.0)]
    starts = sorted(tuple(np.round(np.column_stack(ln.get_data())[0], 6)) for ln in dotted)
    assert starts == [(1.5, 3.0), (2.4, 0.2)]
    hollow = [ln for ln in ax.lines if ln.get_marker() == "o" and ln.get_mfc() == "none"]
    assert len(hollow) == 2
    # the view stances as arrows along the yaw: one quiver per robot
    qs = [c for c in ax.collections if isinstance(c, Quiver)]
    assert len(qs) == 2
    q0 = next(q for q in qs if np.allclose(q.X, [0.6, 2.4]))
    ang = np.arctan2(q0.V, q0.U)
    assert np.allclose(ang, [0.8, 0.3])
    # start squares and end stars
    assert sum(ln.get_marker() == "s" for ln in ax.lines) == 2
    assert sum(ln.get_marker() == "*" for ln in ax.lines) == 2


def test_labels_legend_title(fig):
    ax = fig.axes[0]
    texts = {t.get_text() for t in ax.texts}
    assert set(TROIS) <= texts and "g1" in texts
    leg = _legend(fig)
    assert any(t.startswith("robot 0") and "E = 5.50" in t for t in leg)
    assert any(t.startswith("robot 1") for t in leg)
    assert any("shared view" in t for t in leg) and any("repositioning" in t for t in leg)
    assert "start" in leg and "end" in leg
    title = ax.get_title()
    assert "5 TROIs" in title and "4 groups (1 shared view)" in title and "2 robots" in title
    assert "9.75" in title and "13.00" in title and "25.0 %" in title
    assert vf.field_figure(make_plan(), title="My field").axes[0].get_title() == "My field"


def test_shared_depot_is_grey():
    plan = make_plan()
    plan["routes"][1]["start"] = dict(plan["routes"][0]["start"])
    fig = vf.field_figure(plan)
    squares = [ln for ln in fig.axes[0].lines if ln.get_marker() == "s"]
    assert [ln.get_color() for ln in squares] == [vf.SHARED_DEPOT_COLOR] * 2
    stars = [ln for ln in fig.axes[0].lines if ln.get_marker() == "*"]
    assert [ln.get_color() for ln in stars] == [vf.route_color(0), vf.route_color(1)]
    assert any(t.startswith("start (grey") for t in _legend(fig))
    assert "end" in _legend(fig)  # the ends are not shared


def test_many_trois_no_labels():
    plan = make_plan()
    plan["trois"] += [{"id": f"x{k}", "x": 5 + (k % 10) * 0.7, "y": (k // 10) * 0.7,
                       "r": 0.2} for k in range(60)]
    ax = vf.field_figure(plan).axes[0]
    assert not ax.texts  # 65 TROIs > MAX_LABELS


def test_minimal_plan_and_field_argument():
    """Only routes with move steps (no trois, groups, start, end, energies, yaw)."""
    plan = {"routes": [{"steps": [{"kind": "move", "body": {"x": 1.0, "y": 2.0}},
                                  {"kind": "move", "body": {"x": 2.0, "y": 2.5}}]}]}
    ax = vf.field_figure(plan).axes[0]
    assert not [c for c in ax.collections if isinstance(c, Quiver)]
    assert any(ln.get_gid() == "route:0" for ln in ax.lines)
    assert "0 TROIs, 0 groups (0 shared views), 1 robot" in ax.get_title()
    # the field's TROIs replace the plan's
    fld = Field.from_arrays([(1, 1), (1.5, 1.2), (3, 0.5), (0.5, 3), (2, 3.5), (9, 9)],
                            [0.2] * 6, ids=["t1", "t2", "t3", "t4", "t5", "t6"])
    ax = vf.field_figure(make_plan(), field=fld).axes[0]
    filled = [c for c in ax.patches if (c.get_gid() or "").startswith("troi:")]
    assert len(filled) == 6 and ax.get_xlim()[1] >= 9.2


def test_plot_field_writes_png(tmp_path):
    out = vf.plot_field(make_plan(), tmp_path / "sub" / "field.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    assert sorted(p.name for p in out.parent.iterdir()) == ["field.png"]  # no temporary left
    svg = vf.plot_field(make_plan(), tmp_path / "field.svg")
    assert b"<svg" in svg.read_bytes()[:2000]


def _broken(path: str, value) -> dict:
    """make_plan() with the entry at ``path`` (dotted, ints are indices) set to value
    (``...`` deletes it)."""
    plan = copy.deepcopy(make_plan())
    keys = [int(k) if k.isdigit() else k for k in path.split(".")]
    d = plan
    for k in keys[:-1]:
        d = d[k]
    if value is ...:
        del d[keys[-1]]
    else:
        d[keys[-1]] = value
    return plan


BAD = [
    ("routes", ..., r"no \"routes\" key"),
    ("routes", {"a": 1}, r"plan routes: expected an array"),
    ("routes.0", [1, 2], r"plan routes\[0\]: expected an object"),
    ("routes.0.robot", -1, r"routes\[0\]\.robot"),
    ("routes.0.start", {"x": 1.0}, r"routes\[0\]\.start: missing key 'y'"),
    ("routes.0.steps.1.kind", "fly", r"routes\[0\]\.steps\[1\]\.kind: 'fly' is not a step"),
    ("routes.0.steps.1.body", ..., r"steps\[1\]: missing key 'body'"),
    ("routes.0.steps.0.body.x", "1.0", r"steps\[0\]\.body\.x: must be a finite number"),
    ("routes.0.steps.0.body.yaw", math.nan, r"steps\[0\]\.body\.yaw: must be a finite"),
    ("routes.0.steps.2.branch", "maybe", r"steps\[2\]\.branch: 'maybe' is not a branch"),
    ("routes.0.steps.0.trois", ["t1", "zz"], r"TROI 'zz' is not in the plan's \"trois\""),
    ("routes.1.order", ["t9"], r"routes\[1\]\.order: TROI 't9'"),
    ("trois.2.r", -0.1, r"plan trois\[2\]\.r: must be > 0"),
    ("trois.2.x", ..., r"plan trois\[2\]: missing key 'x'"),
    ("trois.1.id", "t1", r"duplicate TROI id 't1'"),
    ("groups.0.view_disc", {"x": 1.0, "y": 1.0}, r"groups\[0\]\.view_disc: missing key 'r'"),
    ("groups.0.shared_view", "yes", r"groups\[0\]\.shared_view"),
    ("expected_energy", math.inf, r"plan expected_energy: must be a finite"),
    ("baseline.expected_energy", "x", r"baseline\.expected_energy"),
]


@pytest.mark.parametrize("path, value, match", BAD, ids=[b[0] for b in BAD])
def test_bad_plans(tmp_path, path, value, match):
    out = tmp_path / "f.png"
    out.write_bytes(b"old")
    with pytest.raises(InputError, match=match) as err:
        vf.plot_field(_broken(path, value), out)
    assert "\n" not in str(err.value)
    assert out.read_bytes() == b"old"  # not overwritten
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]


def test_bad_plan_types_and_field_mismatch(tmp_path):
    for bad in ([], "plan", None, 3):
        with pytest.raises(InputError, match=r"^plan: expected a JSON object"):
            vf.field_figure(bad)  # type: ignore[arg-type]
    fld = Field.from_arrays([(1, 1)], [0.2], ids=["t1"])
    with pytest.raises(InputError, match=r"TROI 't2' is not in the field given"):
        vf.field_figure(make_plan(), field=fld)
    with pytest.raises(InputError, match="must end in"):
        vf.plot_field(make_plan(), tmp_path / "f.gif")


def test_read_plan(tmp_path):
    p = tmp_path / "plan.json"
    p.write_text(json.dumps(make_plan()))
    assert vf.read_plan(p) == make_plan()
    cases = {"[1, 2]": r"expected a JSON object .* got an array", "{\"trois\": []}":
             r"no \"routes\" key", "{\"routes\": [": r"not valid JSON", "": "not valid JSON"}
    for text, match in cases.items():
        p.write_text(text)
        with pytest.raises(InputError, match=match):
            vf.read_plan(p)
    p.write_bytes(b"\xff\xfe{}")
    with pytest.raises(InputError, match="not UTF-8"):
        vf.read_plan(p)
    with pytest.raises(InputError, match="cannot read it"):
        vf.read_plan(tmp_path / "missing.json")


def test_cli_plot_field(tmp_path, capsys):
    from reachmap.cli._main import main

    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(make_plan()))
    fld = tmp_path / "field.csv"
    fld.write_text("id,x,y,r\n" + "".join(f"{k},{x},{y},{r}\n" for k, (x, y, r) in
                                          TROIS.items()))
    out = tmp_path / "fig.png"
    assert main(["plot", "field", "--plan", str(plan), "--out", str(out), "--field",
                 str(fld), "--title", "Field A"]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG" and out.stat().st_size > 20_000
    assert f"wrote {out}" in capsys.readouterr().out
    before = out.read_bytes()
    bad = tmp_path / "bad.json"
    for text in ("[1, 2]", "{\"expected_energy\": 1.0}", "{\"routes\": 5}", "not json"):
        bad.write_text(text)
        assert main(["plot", "field", "--plan", str(bad), "--out", str(out)]) == 2
    assert out.read_bytes() == before  # never overwritten on failure
    assert main(["plot", "field", "--out", str(tmp_path / "x.png")]) == 2  # no --plan
    assert main(["plot", "regions", "--plan", str(plan), "--out",
                 str(tmp_path / "y.png")]) == 2  # --plan is only for `plot field`
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 6 and all(e.startswith("reachmap: error:") for e in err), err
    assert "--plan" in err[4] and "plot field" in err[5]
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "y.png").exists()


def test_failed_save_leaves_the_target(tmp_path, monkeypatch):
    """A write that fails half-way (disk full) leaves the old figure and no temporary."""
    from matplotlib.figure import Figure

    out = tmp_path / "f.png"
    out.write_bytes(b"old")

    def broken(self, fname, **kw):
        with open(fname, "wb") as f:
            f.write(b"\x89PNG partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", broken)
    with pytest.raises(InputError, match="cannot write .*No space left"):
        vf.plot_field(make_plan(), out)
    assert out.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]
