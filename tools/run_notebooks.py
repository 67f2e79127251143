"""Execute the notebooks against a map and store them with their outputs.

    python tools/run_notebooks.py                      # all four, on maps/spot_z1.h5
    python tools/run_notebooks.py regions planner      # some of them
    python tools/run_notebooks.py --map maps/other.h5 --out /tmp/nb

Each notebook runs in a fresh ``python3`` kernel (nbclient) with its folder as the working
directory and ``REACHMAP_MAP`` pointing at the map, so ``reachmap.examples.notebook_map``
loads that file (it must exist: this script never builds or overwrites a map). Outputs
(text, and figures as inline PNG) are embedded; timing metadata is not recorded, so a
re-run on the same map changes only what the code prints. A notebook that raises is not
written, and the script exits 1.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ("regions", "problem_types", "planner", "simulation", "field")
CELL_TIMEOUT = 1200  # [s] per cell
DPI = 90  # [dots per inch] of the stored figures (reachmap.viz draws at 110): small files


def execute(path: Path, env: dict[str, str], timeout: float = CELL_TIMEOUT,
            dpi: float | None = None):
    """Execute the notebook at ``path`` with ``env`` added to the environment; return it.

    ``dpi`` sets the resolution of the inline figures (None: each figure's own).

    Raises nbclient's CellExecutionError when a cell raises.
    """
    import nbclient
    import nbformat

    nb = nbformat.read(path, as_version=4)
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        extra = [] if dpi is None else [
            f"--InlineBackend.print_figure_kwargs={{'bbox_inches': 'tight', 'dpi': {dpi}}}"]
        client = nbclient.NotebookClient(
            nb, timeout=timeout, kernel_name="python3", record_timing=False,
            extra_arguments=extra, resources={"metadata": {"path": str(path.parent)}})
        client.execute()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return nb


def _png_bytes(nb) -> int:
    import base64

    return sum(len(base64.b64decode(o["data"]["image/png"]))
               for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
               if "image/png" in o.get("data", {}))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", default=list(NOTEBOOKS),
                    help=f"notebooks to run (default: {' '.join(NOTEBOOKS)})")
    ap.add_argument("--map", default=str(ROOT / "maps" / "spot_z1.h5"),
                    help="map file the notebooks load (default maps/spot_z1.h5)")
    ap.add_argument("--out", help="folder to write the executed notebooks to "
                                  "(default: over the notebooks in notebooks/)")
    ap.add_argument("--dpi", type=float, default=DPI,
                    help=f"resolution of the stored figures (default {DPI})")
    a = ap.parse_args(argv)
    unknown = [n for n in a.names if n not in NOTEBOOKS]
    if unknown:
        ap.error(f"unknown notebook(s) {unknown}; valid: {', '.join(NOTEBOOKS)}")
    map_path = Path(a.map).resolve()
    if not map_path.is_file():
        print(f"{map_path}: no map there; build it first with `reachmap build --robot "
              f"spot_z1 --out {a.map}`", file=sys.stderr)
        return 2
    out = Path(a.out) if a.out else ROOT / "notebooks"
    out.mkdir(parents=True, exist_ok=True)
    import nbformat

    env = {"REACHMAP_MAP": str(map_path)}
    failed = 0
    for name in a.names:
        src = ROOT / "notebooks" / f"{name}.ipynb"
        t0 = time.perf_counter()
        try:
            nb = execute(src, env, dpi=a.dpi)
        except Exception as err:  # nbclient's CellExecutionError, a dead kernel, ...
            print(f"{name}: FAILED after {time.perf_counter() - t0:.0f} s: "
                  f"{str(err).strip().splitlines()[-1] if str(err).strip() else err!r}",
                  file=sys.stderr)
            failed += 1
            continue
        dest = out / f"{name}.ipynb"
        nbformat.write(nb, dest)
        print(f"{name}: {time.perf_counter() - t0:.0f} s, {dest.stat().st_size / 1e3:.0f} kB "
              f"({_png_bytes(nb) / 1e3:.0f} kB of PNG) -> {dest}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
