"""Fuzzing the command-line parsers: every malformed number, tuple and path gives exit code
2 and a final stderr line that names the problem -- never a traceback, never a run.

The numeric options are discovered from the real parser (``get_argument_parser``), so an
option added later is fuzzed too (an option of unknown kind fails the inventory test until
it is classified in ``KINDS``). Each option is fed inputs that its contract rejects: text
that is not a number, NaN, infinities, empty strings, ``--``, ``0x10``, ``1e``, values out
of range (negative where positive is needed), tuples of the wrong arity or with bad
members. Counts are printed at the end of the module and written as JSON to
``$REACHMAP_FUZZ_SUMMARY`` when that is set; ``docs/validation.md`` quotes them.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import json
import math
import os
import shutil
import tempfile
from collections import Counter
from pathlib import Path

import pytest
from helpers import report_line
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reachmap.cli._args import subcommands
from reachmap.cli._main import get_argument_parser, main
from reachmap.errors import ReachmapError

TRIED: Counter = Counter()  # (command, option) -> bad inputs fed
REJECTED: Counter = Counter()  # ... of which rejected properly (exit 2, clear last line)


@pytest.fixture(scope="module", autouse=True)
def _summary(pytestconfig):
    yield
    total, ok = sum(TRIED.values()), sum(REJECTED.values())
    by_cmd: Counter = Counter()
    for (cmd, _), n in TRIED.items():
        by_cmd[cmd] += n
    bad = sorted(f"{c} {o}" for (c, o), n in TRIED.items() if REJECTED[(c, o)] < n)
    line = (f"CLI fuzz: {total} bad inputs tried, {ok} rejected with exit code 2 and a clear "
            f"message, {total - ok} not ({', '.join(bad) or '-'}); by command: "
            f"{', '.join(f'{c} {n}' for c, n in sorted(by_cmd.items()))}")
    report_line(pytestconfig, line)
    path = os.environ.get("REACHMAP_FUZZ_SUMMARY")
    if path:
        Path(path).write_text(json.dumps({"total": total, "rejected": ok,
                                          "not_rejected": bad, "by_command": dict(by_cmd),
                                          "by_option": {f"{c} {o}": n
                                                        for (c, o), n in TRIED.items()}},
                                         indent=2, sort_keys=True))


class _RunStarted(ReachmapError):
    pass


@pytest.fixture(scope="module", autouse=True)
def _no_real_work():
    """If a bad value were accepted, the command must not start a build."""
    mp = pytest.MonkeyPatch()

    def sentinel(*a, **k):
        raise _RunStarted("RUN STARTED: a bad value was accepted")

    import reachmap.builder
    import reachmap.cli._main
    import reachmap.model.registry

    mp.setattr(reachmap.builder, "build_maps", sentinel)
    mp.setattr(reachmap.model.registry, "load_robot", sentinel)
    parser = get_argument_parser()  # parsing does not change it: build it once
    mp.setattr(reachmap.cli._main, "get_argument_parser", lambda: parser)
    yield
    mp.undo()
    leftovers = sorted(p.name for p in OUT_DIR.iterdir())
    shutil.rmtree(OUT_DIR, ignore_errors=True)
    assert not leftovers, leftovers


# ----------------------------------------------------------------- the contracts

NO_MAP = "/nonexistent/reachmap-fuzz.h5"
OUT_DIR = Path(tempfile.mkdtemp(prefix="reachmap-fuzz-"))  # a valid --out; never written
# removed by _no_real_work; also at exit, for a process that imports this module without
# running it (a pytest -n worker given other tests, a -m selection without them)
atexit.register(shutil.rmtree, OUT_DIR, True)
# Arguments that make a command valid apart from the option under test. A bad value that
# slips through then fails on the missing map file, whose message does not name the option.
BASE: dict[str, list[str]] = {
    "build": ["--out", str(OUT_DIR / "never-written.h5")],
    "info": [NO_MAP],
    "classify": [NO_MAP],
    "validate": [NO_MAP],
    "plan": ["--map", NO_MAP, "--start=0,0,0", "--end=1,0,0", "--troi=1,1,0.25"],
    "prob": ["--map", NO_MAP, "--body=0,0,0", "--troi=1,1,0.25"],
    "simulate": ["--regions", "maps", "--map", NO_MAP, "--n", "3"],
}
# (command, option) -> kind. pos_float: finite > 0; float: finite; nonneg_float: finite >= 0;
# nonneg_int / pos_int; tupleK[...]: K comma-separated finite numbers (+ constraints).
KINDS: dict[tuple[str, str], str] = {
    ("build", "--resolution"): "pos_float",
    ("build", "--r-min"): "pos_float",
    ("build", "--r-max"): "pos_float",
    ("build", "--r-step"): "pos_float",
    ("build", "--seed"): "nonneg_int",
    ("build", "--samples"): "pos_int",
    ("build", "--floods"): "pos_int",
    ("build", "--target-heights"): "heights",
    ("build", "--workers"): "pos_int",
    ("build", "--threads-per-worker"): "pos_int",
    ("classify", "--height"): "float",
    ("plan", "--height"): "float",
    ("prob", "--height"): "float",
    ("simulate", "--height"): "float",
    ("classify", "--r"): "pos_float",
    ("classify", "--offset"): "tuple2",
    ("validate", "--samples"): "nonneg_int",
    ("validate", "--seed"): "nonneg_int",
    ("validate", "--restarts"): "pos_int",
    ("validate", "--power"): "nonneg_int",
    ("validate", "--dense-ring"): "nonneg_int",
    ("validate", "--distance-samples"): "nonneg_int_or_all",
    ("plan", "--start"): "tuple3",
    ("plan", "--end"): "tuple3",
    ("plan", "--troi"): "troi",
    ("plan", "--gamma"): "nonneg_float",
    ("plan", "--beta"): "nonneg_float",
    ("plan", "--sigma2"): "pos_float",
    ("prob", "--body"): "tuple3",
    ("prob", "--troi"): "troi",
    ("prob", "--gamma"): "nonneg_float",
    ("prob", "--beta"): "nonneg_float",
    ("prob", "--sigma2"): "pos_float",
    ("simulate", "--n"): "pos_int",
    ("simulate", "--seed"): "nonneg_int",
    ("simulate", "--workers"): "nonneg_int",  # 0: one per core
    ("simulate", "--gamma"): "nonneg_float",
    ("simulate", "--beta"): "nonneg_float",
    ("simulate", "--sigma2"): "pos_float",
}
# options whose value is a tuple or number but parsed by the command (type None in argparse)
TUPLE_OPTIONS = {"--start", "--end", "--troi", "--body", "--offset", "--rings"}
# --rings: four radii >= 0; fuzzed without --map (both together is an error by itself)
RINGS_BASE = {"plan": ["--start=0,0,0", "--end=1,0,0", "--troi=1,1,0.25"],
              "prob": ["--body=0,0,0", "--troi=1,1,0.25"],
              "simulate": ["--regions", "rings", "--n", "3"]}
for _c in RINGS_BASE:
    KINDS[(_c, "--rings")] = "tuple4_nonneg"


def _subparsers() -> dict:
    """Every command's parser with its options added (they are added on first use)."""
    return subcommands(get_argument_parser())


def _numeric_options() -> list[tuple[str, str]]:
    """(command, option) of every option with a numeric argparse type or a tuple value."""
    out = []
    for cmd, sub in _subparsers().items():
        for a in sub._actions:
            if not a.option_strings or a.nargs == 0:
                continue
            opt = max(a.option_strings, key=len)
            if a.type in (float, int) or getattr(a.type, "__module__", "").startswith(
                    "reachmap") or opt in TUPLE_OPTIONS:
                out.append((cmd, opt))
    return out


def _floats(s: str) -> list[float] | None:
    parts = s.split(",")
    try:
        return [float(p) for p in parts]
    except ValueError:
        return None


def must_reject(kind: str, s: str) -> bool:
    """The contract: True when ``s`` is not a valid value of this kind."""
    if kind == "nonneg_int_or_all":
        return s.strip().lower() != "all" and must_reject("nonneg_int", s)
    if kind == "troi":  # x,y,r or x,y,r,h: finite, r > 0
        v = _floats(s)
        return v is None or len(v) not in (3, 4) or not all(math.isfinite(x) for x in v) \
            or v[2] <= 0
    if kind == "heights":  # comma-separated, finite, within +-2 m, 0.01 m apart
        v = _floats(s) if s.strip() else None
        if v is None or not all(math.isfinite(x) and abs(x) <= 2.0 for x in v):
            return True
        v.sort()
        return any(b - a < 0.01 for a, b in zip(v, v[1:], strict=False))
    if kind.startswith("tuple"):
        k = int(kind[5])
        v = _floats(s)
        if v is None or len(v) != k or not all(math.isfinite(x) for x in v):
            return True
        if kind.endswith("pos_last"):
            return v[-1] <= 0
        if kind.endswith("nonneg"):
            return min(v) < 0
        return False
    if kind.endswith("int"):
        try:
            v = int(s)
        except ValueError:
            return True
        return v < (1 if kind == "pos_int" else 0)
    try:
        x = float(s)
    except ValueError:
        return True
    if not math.isfinite(x):
        return True
    return {"pos_float": x <= 0, "nonneg_float": x < 0, "float": False}[kind]


JUNK = ["", " ", "nan", "NaN", "-nan", "inf", "-inf", "+inf", "Infinity", "1e", "1e+", "--",
        "-", "+", ".", "e5", "0x10", "0b1", "0o7", "1,5", "1.2.3", "abc", "1e999", "-1e999",
        "None", "true", "[1]", "1 2", "½", "1/2", "$1", "1e-400", "-0", "-0.0", "0", "0.0",
        "-1", "-0.5", "-1e-300", "1.5", "2e3", "١٢", "1;2", "1,2,3,4,5", ",", ",,", "1,,2",
        "nan,0", "0,nan", "0,0,nan", "inf,0,0", "0,0,-1", "0,0,0", "0,0", "0,0,0,0",
        "-1,0,0,0", "1,2,3,x", "\t", "\x00", "1\n2"]


def _number_text() -> st.SearchStrategy[str]:
    floats = st.floats(allow_nan=True, allow_infinity=True)
    return st.one_of(
        st.sampled_from(JUNK),
        floats.map(repr), floats.map(lambda v: f"{v:g}"), floats.map(lambda v: f"{v:e}"),
        st.integers(-10**6, 10**6).map(str),
        st.text(max_size=8),
        st.from_regex(r"[-+]?[0-9]{0,3}\.?[0-9]{0,3}(e[-+]?[0-9]{0,3})?", fullmatch=True),
    )


def _value(kind: str) -> st.SearchStrategy[str]:
    if kind in ("troi", "heights"):  # lists of numbers of any length
        return st.one_of(_number_text(),
                         st.lists(_number_text(), min_size=0, max_size=6).map(",".join),
                         st.lists(st.floats(-5, 5).map(repr), min_size=0, max_size=6).map(
                             ",".join))
    if not kind.startswith("tuple"):
        return _number_text()
    k = int(kind[5])
    return st.one_of(
        _number_text(),
        st.lists(_number_text(), min_size=0, max_size=6).map(",".join),
        st.lists(st.floats(-5, 5).map(repr), min_size=k, max_size=k).flatmap(
            lambda parts: st.integers(0, k - 1).flatmap(lambda i: _number_text().map(
                lambda bad: ",".join(parts[:i] + [bad] + parts[i + 1:])))),
        st.lists(st.floats(-5, 5).map(repr), min_size=0, max_size=6).filter(
            lambda p: len(p) != k).map(",".join),
    )


def run_cli(argv: list[str]) -> tuple[int, str]:
    """main(argv) with output captured: (exit code, stderr)."""
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            rc = main(argv)
        except SystemExit as e:
            rc = e.code if isinstance(e.code, int) else 2
    return rc, err.getvalue()


def assert_rejected(cmd: str, opt: str, value: str, argv: list[str]) -> None:
    TRIED[(cmd, opt)] += 1
    rc, err = run_cli(argv)
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert rc == 2, (argv, rc, err)
    assert lines, argv
    last = lines[-1]
    assert "Traceback" not in err and "RUN STARTED" not in err, (argv, err)
    name = opt.lstrip("-")
    assert opt in last or (len(name) > 2 and name in last), (argv, last)
    if not last.startswith(("usage:", f"reachmap {cmd}: error:")):
        assert len(lines) == 1, (argv, err)  # errors after parsing: exactly one line
    REJECTED[(cmd, opt)] += 1


def _argv(cmd: str, opt: str, value: str, sep: bool = False) -> list[str]:
    base = RINGS_BASE[cmd] if opt == "--rings" else BASE[cmd]
    return [cmd, *base, *( [opt, value] if sep else [f"{opt}={value}"])]


# -------------------------------------------------------------------------- tests


def test_inventory_every_numeric_option_is_classified():
    found = set(_numeric_options())
    subs = _subparsers()
    for cmd in ("build", "classify", "validate"):
        assert cmd in subs
    missing = {o for o in found if o not in KINDS and o[0] in BASE}
    assert not missing, f"classify these options in KINDS: {sorted(missing)}"
    for cmd, opt in KINDS:
        if cmd in subs:
            assert (cmd, opt) in found, (cmd, opt)


def _fuzz_targets() -> list[tuple[str, str]]:
    subs = _subparsers()
    return [(c, o) for (c, o) in sorted(KINDS) if c in subs]


@pytest.mark.parametrize(("cmd", "opt"), _fuzz_targets())
def test_curated_bad_values(cmd, opt):
    kind = KINDS[(cmd, opt)]
    n = 0
    for v in JUNK:
        if not must_reject(kind, v) or _known(cmd, opt, v):
            continue
        assert_rejected(cmd, opt, v, _argv(cmd, opt, v))
        n += 1
    assert n >= 20
    # the separate form, where argparse itself must notice a missing or option-like value
    for v in ("--", "--json", "-x"):
        assert_rejected(cmd, opt, v, _argv(cmd, opt, v, sep=True))
    assert_rejected(cmd, opt, "", [cmd, *(RINGS_BASE[cmd] if opt == "--rings"
                                          else BASE[cmd]), opt])


@pytest.mark.parametrize(("cmd", "opt"), _fuzz_targets())
@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(data=st.data())
def test_fuzzed_bad_values(cmd, opt, data):
    kind = KINDS[(cmd, opt)]
    v = data.draw(_value(kind).filter(lambda s: must_reject(kind, s)
                                      and not _known(cmd, opt, s)), label="value")
    assert_rejected(cmd, opt, v, _argv(cmd, opt, v))


def _type(cmd: str, opt: str):
    sub = _subparsers()[cmd]
    return next(a.type for a in sub._actions if opt in a.option_strings)


def _known(cmd: str, opt: str, v: str) -> bool:
    """Values tested on their own below (they were bugs once), not in the generic tests."""
    return v == "--" or (cmd, opt, v) == ("simulate", "--rings", "")


@pytest.mark.parametrize(("cmd", "opt"), _fuzz_targets())
def test_double_dash_value(cmd, opt):
    """Python 3.11's argparse turns '--opt=--' into [] without calling the option's type;
    reachmap's parser refuses it (this was a bug, fixed in cli.ReachmapParser)."""
    assert_rejected(cmd, opt, "--", _argv(cmd, opt, "--"))


def test_empty_rings_for_simulate():
    """An empty --rings was once silently replaced by the default rings."""
    assert_rejected("simulate", "--rings", "", _argv("simulate", "--rings", ""))


def test_empty_out_for_build():
    """--out '' once silently meant maps/ROBOT.h5, which would overwrite the default map."""
    TRIED[("build", "--out")] += 1
    rc, err = run_cli(["build", "--out", "", "--no-progress"])
    assert rc == 2 and "RUN STARTED" not in err, err
    REJECTED[("build", "--out")] += 1


def test_valid_values_still_parse():
    """The baselines are valid: the rejections above are due to the fuzzed value."""
    p = get_argument_parser()
    good = {"pos_float": "0.25", "nonneg_float": "0", "float": "-1", "nonneg_int": "0",
            "pos_int": "3", "tuple2": "0.1,-0.2", "tuple3": "1,-2,0.5",
            "tuple3_pos_last": "1,1,0.25", "tuple4_nonneg": "0.3,1,0.5,1.2",
            "nonneg_int_or_all": "all", "troi": "1,1,0.25,0.1", "heights": "-0.1,0,0.15"}
    for cmd, opt in _fuzz_targets():
        v = good[KINDS[(cmd, opt)]]
        assert not must_reject(KINDS[(cmd, opt)], v)
        p.parse_args(_argv(cmd, opt, v))  # no SystemExit


# ---------------------------------------------------------------------- bad paths


def _bad_files(tmp: Path) -> dict[str, Path]:
    import h5py
    import numpy as np

    d = tmp / "a_dir.h5"
    d.mkdir()
    (tmp / "empty.h5").write_bytes(b"")
    (tmp / "text.h5").write_text("not a map\n")
    with h5py.File(tmp / "other.h5", "w") as f:
        f["x"] = [1, 2, 3]
        f.attrs["schema_version"] = 1
        f["/manipulation/q"] = np.zeros((50, 50, 6))
    data = (tmp / "other.h5").read_bytes()
    (tmp / "short.h5").write_bytes(data[: len(data) // 2])
    return {"missing": tmp / "missing.h5", "directory": d, "empty": tmp / "empty.h5",
            "text": tmp / "text.h5", "truncated": tmp / "short.h5",
            "foreign hdf5": tmp / "other.h5"}


def test_bad_map_paths(tmp_path):
    files = _bad_files(tmp_path)
    subs = _subparsers()
    for what, p in files.items():
        cases = [["info", str(p)], ["classify", str(p)], ["validate", str(p)]]
        if what != "missing":  # demo builds the default map when its file is missing
            cases.append(["demo", "--map", str(p)])
        if "plan" in subs:
            cases.append(["plan", "--map", str(p), "--start=0,0,0", "--end=1,0,0",
                          "--troi=1,1,0.25"])
        if "prob" in subs:
            cases.append(["prob", "--map", str(p), "--body=0,0,0", "--troi=1,1,0.25"])
        if "simulate" in subs:
            cases.append(["simulate", "--regions", "maps", "--map", str(p), "--n", "3"])
        for argv in cases:
            TRIED[(argv[0], f"path:{what}")] += 1
            rc, err = run_cli(argv)
            lines = err.strip().splitlines()
            assert rc == 2 and len(lines) == 1, (what, argv, rc, err)
            assert p.name in lines[0], (what, argv, lines[0])
            REJECTED[(argv[0], f"path:{what}")] += 1


def test_bad_robot_and_output_paths(tmp_path):
    (tmp_path / "bad.toml").write_text("name = [\n")
    (tmp_path / "dir.toml").mkdir()
    (tmp_path / "nourdf.toml").write_text('name = "x"\nurdf = "missing.urdf"\n')
    (tmp_path / "file").write_text("x")
    out = str(tmp_path / "out.h5")
    cases = {
        "unknown robot": (["--robot", "nosuchrobot", "--out", out], "nosuchrobot"),
        "missing toml": (["--robot", str(tmp_path / "nope.toml"), "--out", out], "nope.toml"),
        "toml is a directory": (["--robot", str(tmp_path / "dir.toml"), "--out", out],
                                "dir.toml"),
        "toml does not parse": (["--robot", str(tmp_path / "bad.toml"), "--out", out],
                                "bad.toml"),
        "toml incomplete": (["--robot", str(tmp_path / "nourdf.toml"), "--out", out],
                            "nourdf.toml"),
        "out parent is a file": (["--out", str(tmp_path / "file" / "m.h5")], "file"),
        "out is a directory": (["--out", str(tmp_path)], tmp_path.name),
        "out wrong suffix": (["--out", str(tmp_path / "m.csv")], "m.csv"),
    }
    for what, (args, needle) in cases.items():
        TRIED[("build", f"path:{what}")] += 1
        rc, err = run_cli(["build", *args, "--no-progress"])
        lines = err.strip().splitlines()
        assert rc == 2 and len(lines) == 1, (what, rc, err)
        assert needle in lines[0] and "RUN STARTED" not in lines[0], (what, lines[0])
        REJECTED[("build", f"path:{what}")] += 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "dir.toml", "file",
                                                           "nourdf.toml"]
