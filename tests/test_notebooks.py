"""Execute the notebooks headless (nbclient, kernel python3); a cell that raises fails.

The notebooks are pointed at the session's small map through ``REACHMAP_MAP`` so that
the suite builds it once (the notebooks' own fallback, building a small map, is the same
``build_maps`` call as the ``small_map`` fixture); problem_types.ipynb still builds the
variant robots' maps, and asserts that the classifier labels them I, II, III, IV.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ("regions", "problem_types", "planner", "simulation")
CELL_TIMEOUT = 300  # [s]


def _run(name: str, env: dict[str, str]) -> nbformat.NotebookNode:
    nb = nbformat.read(ROOT / "notebooks" / f"{name}.ipynb", as_version=4)
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        client = nbclient.NotebookClient(
            nb, timeout=CELL_TIMEOUT, kernel_name="python3",
            resources={"metadata": {"path": str(ROOT / "notebooks")}})
        client.execute()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return nb


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs(name, small_map_file):
    env = {"PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT),
                                                      os.environ.get("PYTHONPATH")])),
           "REACHMAP_STUDY_N": "20", "REACHMAP_STUDY_N_MAP": "3",
           "REACHMAP_MAP": str(small_map_file)}
    nb = _run(name, env)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    pngs = [o for o in outputs if "image/png" in o.get("data", {})]
    assert pngs, f"{name}.ipynb shows no figure"


def test_notebooks_use_public_api_only():
    import json

    for name in NOTEBOOKS:
        nb = json.loads((ROOT / "notebooks" / f"{name}.ipynb").read_text())
        src = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
        assert "import _" not in src and "._" not in src.replace("__", ""), name
        assert not any(c.get("outputs") for c in nb["cells"] if c["cell_type"] == "code"), \
            f"{name}.ipynb is committed with outputs"
