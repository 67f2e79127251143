"""The CLI starts fast (issue 21, item 4) and its code stays in reachmap/cli (item 2).

Timings are measured by ``benchmarks/bench_startup.py``; here the causes are checked, which
do not depend on the machine's load: what building the parser and ``--version`` import,
and where argparse and the CLI are imported from.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

import reachmap

PKG = Path(reachmap.__file__).resolve().parent
CLI = PKG / "cli"

HEAVY = ("numpy", "numba", "llvmlite", "scipy", "matplotlib", "h5py", "pinocchio", "coal",
         "tqdm")

_MODULES_AFTER = r"""
import json, sys
from reachmap.cli import get_argument_parser, main
p = get_argument_parser()
if sys.argv[1] == "help":
    p.format_help()
elif sys.argv[1] == "version":
    try:
        main(["--version"])
    except SystemExit:
        pass
else:
    from reachmap.cli._args import subcommands
    subcommands(p)  # every command's options: reads the config records
print(json.dumps(sorted(sys.modules)), file=sys.stderr)
"""


def _modules_after(what: str) -> list[str]:
    r = subprocess.run([sys.executable, "-c", _MODULES_AFTER, what], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stderr.strip().splitlines()[-1])


def _heavy(mods: list[str]) -> list[str]:
    return sorted({m.split(".")[0] for m in mods if m.split(".")[0] in HEAVY})


@pytest.mark.subprocess
@pytest.mark.parametrize("what", ["help", "version"])
def test_parser_and_version_import_nothing_heavy(what):
    mods = _modules_after(what)
    assert _heavy(mods) == []
    # of the package: the CLI modules and the errors only
    ours = sorted(m for m in mods if m.startswith("reachmap."))
    assert all(m.startswith("reachmap.cli") or m == "reachmap.errors" for m in ours), ours


@pytest.mark.subprocess
def test_every_command_still_gets_its_options():
    """The probe above can fail: adding every command's options reads the config records,
    which import numpy (and the planner, numba)."""
    mods = _modules_after("all")
    assert {"numpy", "numba"} <= set(_heavy(mods))


def test_every_command_is_registered_with_its_handler():
    from reachmap.cli import get_argument_parser
    from reachmap.cli._args import subcommands

    subs = subcommands(get_argument_parser())
    assert set(subs) == {"build", "demo", "info", "classify", "validate", "plan", "prob",
                         "robot", "simulate", "plot", "sweep", "field"}
    for name, sp in subs.items():
        assert callable(sp.get_default("func")), name
        assert sp.format_help().startswith(f"usage: reachmap {name}")


def test_build_defaults_come_from_the_config_records():
    from reachmap.builder import BuildConfig
    from reachmap.cli import get_argument_parser
    from reachmap.config import GridConfig

    a = get_argument_parser().parse_args(["build"])
    g, b = GridConfig(), BuildConfig()
    assert (a.resolution, a.r_min, a.r_max, a.r_step) == (g.resolution, g.r_min, g.r_max,
                                                          g.r_step)
    assert (a.seed, a.samples, a.floods) == (b.seed, b.n_samples, b.floods)


def test_model_defaults_come_from_the_config_records():
    from reachmap.cli import get_argument_parser
    from reachmap.planning import CostModel, MPOIModel

    a = get_argument_parser().parse_args(["prob", "--body=0,0,0", "--troi=1,0,0.25"])
    c, m = CostModel(), MPOIModel()
    assert (a.gamma, a.beta, a.metric) == (c.gamma, c.beta, c.metric)
    assert (a.sigma2, a.truncation) == (m.sigma2, m.truncation)


def _imports(path: Path) -> set[str]:
    """Every module named in an import statement of ``path`` (at any depth)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


def test_nothing_below_the_cli_imports_it_or_argparse():
    """Dependencies point one way: only reachmap/cli (and the entry points that call it)
    import the CLI or argparse."""
    entry = {PKG / "__main__.py"}
    bad = []
    for p in sorted(PKG.rglob("*.py")):
        if CLI in p.parents or p in entry:
            continue
        for m in _imports(p):
            if m == "argparse" or m == "reachmap.cli" or m.startswith("reachmap.cli."):
                bad.append(f"{p.relative_to(PKG)}: {m}")
    assert bad == []


def test_cli_modules_import_nothing_heavy_at_module_level():
    """The module-level imports of reachmap/cli: the standard library, reachmap.cli and
    reachmap.errors (a command imports the rest when it runs)."""
    bad = []
    for p in sorted(CLI.glob("*.py")):
        tree = ast.parse(p.read_text(encoding="utf-8"))
        for node in tree.body:  # module level only (not in functions, not TYPE_CHECKING)
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for m in names:
                top = m.split(".")[0]
                ok = (top != "reachmap" and top in sys.stdlib_module_names) or \
                    m == "__future__" or m.startswith("reachmap.cli") or m == "reachmap.errors"
                if not ok:
                    bad.append(f"cli/{p.name}: {m}")
    assert bad == []


def test_no_stand_alone_main_left_in_the_command_modules():
    """One entry point, reachmap.cli.main (cli/plan.py had its own ``main`` once)."""
    for p in sorted(CLI.glob("*.py")):
        if p.name in ("_main.py", "_args.py", "__init__.py"):
            continue
        tree = ast.parse(p.read_text(encoding="utf-8"))
        defs = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        assert "main" not in defs, p.name
        assert "add_subparsers" in defs, p.name
