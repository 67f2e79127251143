"""Render the README figures from the real maps into docs/figures/*.png.

    python tools/make_figures.py                       # all figures from maps/spot_z1.h5
    python tools/make_figures.py --only regions plan   # a subset
    python tools/make_figures.py --map other.h5 --out-dir /tmp/figs

Figures (all drawn by :mod:`reachmap.viz.plots` from maps and planners, nothing by hand):

* ``regions.png``: paper Fig. 4 for the default robot, TROI radius 0.25 m.
* ``problem_types.png``: paper Fig. 5; Types II and IV from the map file, Types I and III
  from maps of the variant robots of :data:`reachmap.viz.plots.PROBLEM_TYPE_VARIANTS` built
  here (``--types-resolution``, default 3 cm). The script fails if the classifier does not
  label the four cases I, II, III, IV.
* ``plan.png``: the three planners on one TROI, with an observed MPOI.
* ``study.png``: Table II on the paper's rings (N = ``--n``, default 1000, as the paper).
* ``study_maps.png``: Table II on the map (N = ``--n-map``, default 100).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from reachmap.analysis.problem_types import classify  # noqa: E402
from reachmap.io.hdf5 import load_map  # noqa: E402
from reachmap.viz import plots  # noqa: E402

FIGURES = ("regions", "types", "plan", "study", "study_maps")
R = 0.25  # TROI radius of the region and type figures [m]
PLAN = dict(start=(-1.5, -0.5, 0.0), troi=(1.5, 0.2, 0.25), end=(3.5, 1.0, 0.0),
            mpoi=(1.6, 0.05))


def _shrink(path: Path) -> None:
    """Re-encode a PNG with a 256-colour palette (about 3x smaller, same look; the octree
    method keeps small saturated markers such as the MPOI star)."""
    from PIL import Image

    with Image.open(path) as im:
        q = im.convert("RGB").quantize(colors=256, method=Image.Quantize.FASTOCTREE,
                                       dither=Image.Dither.NONE)
    q.save(path, optimize=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--map", default=str(ROOT / "maps" / "spot_z1.h5"))
    ap.add_argument("--out-dir", default=str(ROOT / "docs" / "figures"))
    ap.add_argument("--only", nargs="+", choices=FIGURES, default=list(FIGURES))
    ap.add_argument("--dpi", type=float, default=110.0)
    ap.add_argument("--types-resolution", type=float, default=0.03,
                    help="cell size of the variant maps of the type figure [m]")
    ap.add_argument("--n", type=int, default=1000, help="TROIs of the ring study")
    ap.add_argument("--n-map", type=int, default=100, help="TROIs of the map study")
    a = ap.parse_args(argv)
    out = Path(a.out_dir)
    m = load_map(a.map)
    print(f"map {a.map}: {m.robot}, {100 * m.manipulation.resolution:g} cm cells, built "
          f"{m.created_utc}")

    def save(fig, name: str) -> None:
        p = plots.save_figure(fig, out / f"{name}.png", dpi=a.dpi)
        _shrink(p)
        print(f"  wrote {p} ({p.stat().st_size / 1024:.0f} kB)")

    t0 = time.perf_counter()
    if "regions" in a.only:
        pt = classify(m, R)
        print(f"regions: r = {R} m, classifier Type {pt.type} (overlap {pt.area_overlap:.2f} m²)")
        if pt.type != "II":
            print("  WARNING: the default robot is not Type II on this map", file=sys.stderr)
        save(plots.plot_regions(m, R), "regions")
    if "types" in a.only:
        print(f"types: building the variant maps ({100 * a.types_resolution:g} cm cells)")
        cases = plots.problem_type_cases(R, a.types_resolution, default_map=m,
                                         progress=lambda n: print(f"  building Type {n}"))
        got = [classify(c.reach_map, c.r, c.mpoi_offset).type for c in cases]
        print(f"  classifier: {got}")
        if got != ["I", "II", "III", "IV"]:
            print("error: the variants are not labelled I, II, III, IV", file=sys.stderr)
            return 1
        save(plots.plot_problem_types(cases), "problem_types")
    if "plan" in a.only:
        save(plots.plot_plan(m, PLAN["start"], PLAN["troi"], PLAN["end"], mpoi=PLAN["mpoi"]),
             "plan")
    if "study" in a.only or "study_maps" in a.only:
        from reachmap.planning import MapRegions
        from reachmap.planning.study import StudyConfig, default_rings, run_study

        if "study" in a.only:
            print(f"study on rings, N = {a.n}")
            res = run_study(default_rings(), StudyConfig(n=a.n, seed=0))
            print(res.table())
            save(plots.plot_study(res), "study")
        if "study_maps" in a.only:
            print(f"study on the map, N = {a.n_map}")
            res = run_study(MapRegions(m), StudyConfig(n=a.n_map, seed=0))
            print(res.table())
            save(plots.plot_study(res), "study_maps")
    print(f"done in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
