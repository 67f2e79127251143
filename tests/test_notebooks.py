"""The notebooks: they run headless on a small map, use only the public API, and are
committed executed against the default map (``python tools/run_notebooks.py``).

The run tests point ``reachmap.examples.notebook_map`` at the session's small map through
``REACHMAP_MAP`` (so nothing is built for the default robot); problem_types.ipynb still
builds the variant robots' maps, and asserts that the classifier labels them I, II, III, IV.
"""

from __future__ import annotations

import base64
import json
import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

from tools.run_notebooks import NOTEBOOKS, execute  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
CELL_TIMEOUT = 300  # [s]
MAX_PNG_BYTES = 600_000  # per committed notebook: figures at a modest dpi


def _code_cells(name: str) -> list[dict]:
    nb = json.loads((ROOT / "notebooks" / f"{name}.ipynb").read_text(encoding="utf-8"))
    return [c for c in nb["cells"] if c["cell_type"] == "code"]


@pytest.mark.notebook
@pytest.mark.subprocess
@pytest.mark.slow
@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs(name, small_map_file):
    env = {"PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT),
                                                      os.environ.get("PYTHONPATH")])),
           "REACHMAP_STUDY_N": "20", "REACHMAP_STUDY_N_MAP": "3",
           "REACHMAP_MAP": str(small_map_file)}
    nb = execute(ROOT / "notebooks" / f"{name}.ipynb", env, timeout=CELL_TIMEOUT)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    pngs = [o for o in outputs if "image/png" in o.get("data", {})]
    assert pngs, f"{name}.ipynb shows no figure"
    text = "".join(o.get("text", "") for o in outputs)
    assert f"map {small_map_file}: spot_z1, 4 cm cells" in text, text[:500]


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_uses_the_public_api_and_the_set_up_helper(name):
    src = "\n".join("".join(c["source"]) for c in _code_cells(name))
    assert "import _" not in src and "._" not in src.replace("__", ""), name
    assert "sys.path" not in src and "build_maps" not in src and "load_map(" not in src
    assert 'notebook_map("spot_z1")' in src


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_committed_notebook_is_executed_against_the_default_map(name):
    cells = _code_cells(name)
    assert all(c.get("execution_count") for c in cells), \
        f"{name}.ipynb has cells that were not run: `python tools/run_notebooks.py {name}`"
    outputs = [o for c in cells for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"], name
    pngs = [base64.b64decode(o["data"]["image/png"]) for o in outputs
            if "image/png" in o.get("data", {})]
    assert pngs, f"{name}.ipynb is committed without its figures"
    assert sum(map(len, pngs)) <= MAX_PNG_BYTES, f"{name}.ipynb: figures too large"
    text = "".join("".join(o.get("text", "")) for o in outputs)
    assert "map ../maps/spot_z1.h5: spot_z1, 1 cm cells" in text, \
        f"{name}.ipynb was not executed against maps/spot_z1.h5"
