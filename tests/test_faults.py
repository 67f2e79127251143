"""Fault injection, end to end: killed builds resume identically, corrupted or mismatched
maps are refused with a clear message, a full disk or an unwritable output never costs a
good map.

Every injected fault is tallied (injected / refused with a clear error / harmless /
lost-or-wrong map) and the totals are printed at the end of the module (and written as
JSON to ``$REACHMAP_FAULT_SUMMARY`` when that is set); ``docs/validation.md`` quotes them.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from collections import Counter
from pathlib import Path

import h5py
import numpy as np
import pytest
from helpers import report_line

from reachmap.cli._main import main
from reachmap.errors import MapFormatError, MapMismatchError, ReachmapError
from reachmap.io import hdf5 as mapio
from reachmap.io.hdf5 import load_map, robot_sha256
from reachmap.maps import SCHEMA_VERSION, ReachMap

REPO = Path(__file__).resolve().parents[1]
# The small map of conftest.small_map, built through the CLI (same grid, samples and seed).
BUILD = ["--robot", "spot_z1", "--resolution", "0.04", "--r-min", "0.2", "--r-max", "0.3",
         "--r-step", "0.1", "--samples", "30000", "--seed", "1", "--no-progress"]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(
    [str(REPO)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else []))}
TALLY: Counter = Counter()
OUTCOMES = ("refused", "harmless", "lost_or_wrong")


@pytest.fixture(scope="module", autouse=True)
def _summary(pytestconfig):
    yield
    line = (f"fault injection: {TALLY['injected']} faults injected, "
            f"{TALLY['refused']} refused with a clear error, {TALLY['harmless']} harmless "
            f"(map intact / identical), {TALLY['lost_or_wrong']} lost or wrong maps")
    report_line(pytestconfig, line)
    path = os.environ.get("REACHMAP_FAULT_SUMMARY")
    if path:
        Path(path).write_text(json.dumps(dict(TALLY), indent=2, sort_keys=True))


def tally(outcome: str, n: int = 1) -> None:
    assert outcome in OUTCOMES
    TALLY["injected"] += n
    TALLY[outcome] += n


def build_cmd(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "reachmap", "build", *BUILD, "--out", str(out), *extra]


def one_line(err: str) -> str:
    """The one line of an error, after the robot check's warnings (``reachmap build``
    prints those first: the built-in spot_z1's feet are 3.4 mm above the ground)."""
    lines = [ln for ln in err.strip().splitlines()
             if ln.strip() and not ln.startswith("reachmap: warning:")]
    assert len(lines) == 1, err
    return lines[0]


def same_arrays(a: ReachMap, b: ReachMap) -> bool:
    """feasible, q, quality (and the grids) of both maps are array-equal."""
    for g in ("manipulation", "observation"):
        ga, gb = getattr(a, g), getattr(b, g)
        for k in ("x", "y", "feasible", "q", "quality") + (("r",) if g == "observation" else ()):
            xa, xb = np.asarray(getattr(ga, k)), np.asarray(getattr(gb, k))
            if xa.shape != xb.shape or not np.array_equal(xa, xb, equal_nan=True):
                return False
    return True


def same_map(a: ReachMap, b: ReachMap) -> bool:
    """Everything a reader gets from the file is equal."""
    if not same_arrays(a, b):
        return False
    return all(getattr(a, f.name) == getattr(b, f.name) for f in dataclasses.fields(ReachMap)
               if f.name not in ("manipulation", "observation"))


def listing(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir())


# --------------------------------------------------------------- kill and resume


def interrupt_after_checkpoint(out: Path, sig: int, timeout: float = 240.0
                               ) -> tuple[int, str, list[str]]:
    """Start a CLI build, send ``sig`` as soon as its first layer checkpoint exists."""
    ckpt = out.with_name(out.name + ".partial")
    # A child inherits an ignored SIGINT from a backgrounded parent (CI runners, `cmd &`),
    # and Python then installs no KeyboardInterrupt handler: restore the default.
    p = subprocess.Popen(build_cmd(out), cwd=REPO, env=ENV, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    try:
        while True:
            if p.poll() is not None:
                pytest.fail(f"build ended (rc {p.returncode}) before its first checkpoint: "
                            f"{p.stderr.read()}")
            have = sorted(f.name for f in ckpt.glob("*.npz") if not f.name.startswith("."))
            if have:
                break
            if time.monotonic() - t0 > timeout:
                pytest.fail("no checkpoint appeared")
            time.sleep(0.01)
        p.send_signal(sig)
        _, err = p.communicate(timeout=timeout)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    return p.returncode, err, have


@pytest.mark.slow
@pytest.mark.subprocess
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_killed_build_resumes_to_the_same_map(sig, tmp_path, small_map):
    out = tmp_path / "m.h5"
    ckpt = tmp_path / "m.h5.partial"
    rc, err, have = interrupt_after_checkpoint(out, sig)
    if sig == signal.SIGINT:
        assert rc == 130, err
        assert one_line(err.split("\r")[-1]) == "reachmap: interrupted"
    else:
        assert rc == -signal.SIGKILL
    assert not out.exists()  # no partial map, ever
    assert listing(tmp_path) == ["m.h5.partial"]
    assert "manipulation.npz" in have
    with np.load(ckpt / "manipulation.npz") as z:
        stats = z["stats"].copy()
    r = subprocess.run(build_cmd(out), cwd=REPO, env=ENV, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    m = load_map(out)
    ok = same_arrays(m, small_map)  # small_map: uninterrupted in-process build, same seed
    tally("harmless" if ok else "lost_or_wrong")
    assert ok, "resumed map differs from an uninterrupted build with the same seed"
    # the resumed build really used the checkpoint (its statistics come from it)
    assert m.extra["seconds_manipulation"] == float(stats[1])
    assert m.extra["solves_manipulation"] == int(stats[0])
    assert listing(tmp_path) == ["m.h5"]  # checkpoints removed after success


# --------------------------------------------------------------- corrupted files


def corruptions(size: int, rng: np.random.Generator) -> list[tuple[str, int, int]]:
    """(kind, offset, length): byte flips spread over the file, random blocks, zeroed
    blocks and truncations."""
    out = [("flip", int(o), n) for o, n in zip(np.linspace(0, size - 64, 48).astype(int),
                                               [1, 8, 64] * 16, strict=True)]
    out += [("random", int(o), 32) for o in rng.integers(0, size - 32, 16)]
    out += [("zero", int(o), 512) for o in rng.integers(0, size - 512, 8)]
    out += [("truncate", n, 0) for n in (0, 7, 512, 4096, size // 3, size // 2, size - 1)]
    return out


def apply(data: bytes, kind: str, off: int, n: int, rng: np.random.Generator) -> bytes:
    b = bytearray(data)
    if kind == "truncate":
        return bytes(b[:off])
    if kind == "flip":
        b[off:off + n] = bytes(v ^ 0xFF for v in b[off:off + n])
    elif kind == "random":
        b[off:off + n] = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
    else:
        b[off:off + n] = bytes(n)
    return bytes(b)


def test_corrupted_map_is_refused_never_silently_wrong(small_map_file, tmp_path):
    data = small_map_file.read_bytes()
    ref = load_map(small_map_file)
    rng = np.random.default_rng(7)
    counts: Counter = Counter()
    bad: list[str] = []
    p = tmp_path / "c.h5"
    for kind, off, n in corruptions(len(data), rng):
        new = apply(data, kind, off, n, rng)
        if new == data:  # e.g. random bytes equal to the old ones
            continue
        p.write_bytes(new)
        try:
            m = load_map(p)
        except (MapFormatError, MapMismatchError) as e:
            msg = str(e)
            if str(p) not in msg or "\n" in msg:
                bad.append(f"{kind}@{off}: unclear message {msg!r}")
            counts["refused"] += 1
        except Exception as e:  # noqa: BLE001 - anything else is a leak from h5py/numpy
            bad.append(f"{kind}@{off}+{n}: {type(e).__name__}: {e}")
            counts["lost_or_wrong"] += 1
        else:
            if same_map(m, ref):
                counts["harmless"] += 1  # the bytes were unused (padding, free space)
            else:
                bad.append(f"{kind}@{off}+{n}: loaded a different map")
                counts["lost_or_wrong"] += 1
    for k, v in counts.items():
        tally(k, v)
    print(f"byte-range corruptions: {dict(counts)}")
    assert not bad, bad
    assert counts["refused"] >= 60


@pytest.mark.subprocess
def test_cli_info_on_corrupted_chunk_and_truncated_file(small_map_file, tmp_path):
    with h5py.File(small_map_file, "r") as f:
        off = f["/observation/q"].id.get_chunk_info(0).byte_offset
    data = small_map_file.read_bytes()
    p1 = tmp_path / "chunk.h5"
    p1.write_bytes(apply(data, "flip", off + 100, 64, np.random.default_rng(0)))
    p2 = tmp_path / "short.h5"
    p2.write_bytes(data[: len(data) // 2])
    r = subprocess.run([sys.executable, "-m", "reachmap", "info", str(p1)], cwd=REPO, env=ENV,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    msg = one_line(r.stderr)
    assert str(p1) in msg and "/observation/q" in msg, msg
    tally("refused")
    for p in (p2,):
        assert main(["info", str(p)]) == 2
        tally("refused")


# ----------------------------------------------------------- mismatched robot / schema


def test_map_of_a_changed_urdf_is_refused_unless_forced(small_map_file, spot_source, tmp_path):
    ref = load_map(small_map_file)
    urdf2 = spot_source.urdf_text.replace("</robot>", "<!-- torch 2 cm longer --></robot>")
    sha2 = robot_sha256(urdf2, spot_source.toml_text)
    with pytest.raises(MapMismatchError) as ei:
        load_map(small_map_file, expected_sha256=sha2)
    msg = str(ei.value)
    assert "reachmap build --robot spot_z1" in msg and str(small_map_file) in msg
    assert "\n" not in msg
    assert same_map(load_map(small_map_file, expected_sha256=sha2, force=True), ref)
    tally("refused")
    # the URDF text inside the file edited (valid HDF5, hash not updated): refused even
    # with force, since the map no longer says what it was built from
    p = tmp_path / "edited.h5"
    p.write_bytes(small_map_file.read_bytes())
    with h5py.File(p, "r+") as f:
        del f["/robot/urdf"]
        f.create_dataset("/robot/urdf", data=urdf2, dtype=h5py.string_dtype("utf-8"))
    for force in (False, True):
        with pytest.raises(MapFormatError, match="robot_sha256|urdf"):
            load_map(p, force=force)
    tally("refused")


def test_other_schema_version_refused_by_cli_force_works(small_map_file, tmp_path, capsys):
    p = tmp_path / "v2.h5"
    p.write_bytes(small_map_file.read_bytes())
    with h5py.File(p, "r+") as f:
        f.attrs["schema_version"] = np.int64(SCHEMA_VERSION + 1)
        if hasattr(mapio, "attrs_sha256") and "attrs_sha256" in f.attrs:
            attrs = {k: f.attrs[k] for k in mapio.ATTRS_COVERED}
            f.attrs["attrs_sha256"] = mapio.attrs_sha256(attrs, f["/build"].attrs["stats_json"])
    assert main(["info", str(p)]) == 2
    msg = one_line(capsys.readouterr().err)
    assert "schema" in msg and "reachmap build" in msg and str(p) in msg
    assert main(["info", str(p), "--force"]) == 0
    assert "R_m (EPMC) feasible area" in capsys.readouterr().out
    tally("refused")


# --------------------------------------------------------------------- disk full


SAVE_UNDER_LIMIT = textwrap.dedent("""
    import dataclasses, resource, signal, sys
    from reachmap.io.hdf5 import MapWriteError, load_map, save_map
    src, dest, limit, ignore = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4] == "1"
    m = load_map(src)
    m = dataclasses.replace(m, extra={**m.extra, "note": "a different map"})
    # ignored (Python's default): write() fails with EFBIG; default action: killed
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN if ignore else signal.SIG_DFL)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    try:
        save_map(m, dest)
    except MapWriteError as e:
        print(e, file=sys.stderr)
        sys.exit(3)
    sys.exit(0)
""")


def _save_under_limit(src, tmp_path, ignore_sigxfsz: bool):
    """Overwrite a good copy of ``src`` by saving it under a file-size limit of a third of
    its size (in a child process). Returns (path, its bytes before, the CompletedProcess)."""
    good = tmp_path / "good.h5"
    good.write_bytes(src.read_bytes())
    before = good.read_bytes()
    r = subprocess.run([sys.executable, "-c", SAVE_UNDER_LIMIT, str(src), str(good),
                        str(len(before) // 3), "1" if ignore_sigxfsz else "0"], cwd=REPO,
                       env=ENV, capture_output=True, text=True, timeout=120)
    return good, before, r


@pytest.mark.subprocess
def test_disk_full_while_saving_keeps_the_good_map(small_map_file, tmp_path):
    good, before, r = _save_under_limit(small_map_file, tmp_path, ignore_sigxfsz=True)
    assert r.returncode == 3, r.stderr
    msg = one_line(r.stderr)
    assert str(good) in msg and "too large" in msg.lower(), msg
    ok = good.read_bytes() == before and listing(tmp_path) == ["good.h5"]
    tally("refused" if ok else "lost_or_wrong")
    assert ok, listing(tmp_path)


@pytest.mark.subprocess
def test_crash_while_saving_keeps_the_good_map(small_map_file, tmp_path):
    """SIGXFSZ not ignored: the writer is killed in the middle of the write."""
    good, before, r = _save_under_limit(small_map_file, tmp_path, ignore_sigxfsz=False)
    assert r.returncode == -signal.SIGXFSZ, (r.returncode, r.stderr)
    ok = good.read_bytes() == before
    tally("harmless" if ok else "lost_or_wrong")
    assert ok
    assert same_map(load_map(good), load_map(small_map_file))
    left = [n for n in listing(tmp_path) if n != "good.h5"]
    # a killed process cannot clean up: at most its hidden temporary file remains
    assert all(n.startswith(".good.h5.") and n.endswith(".tmp") for n in left), left


CLI_BUILD_UNDER_LIMIT = textwrap.dedent("""
    import resource, signal, sys
    import reachmap.builder
    from reachmap.cli._main import main
    from reachmap.io.hdf5 import load_map
    src, limit = sys.argv[1], int(sys.argv[2])
    m = load_map(src)
    reachmap.builder.build_maps = lambda *a, **k: m  # the build itself is not under test
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    sys.exit(main(sys.argv[3:]))
""")


@pytest.mark.subprocess
def test_cli_build_with_full_disk_at_save(small_map_file, tmp_path):
    good = tmp_path / "good.h5"
    good.write_bytes(small_map_file.read_bytes())
    before = good.read_bytes()
    r = subprocess.run([sys.executable, "-c", CLI_BUILD_UNDER_LIMIT, str(small_map_file),
                        str(len(before) // 3), "build", *BUILD, "--out", str(good)], cwd=REPO,
                       env=ENV, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    msg = one_line(r.stderr)
    assert str(good) in msg, msg
    ok = good.read_bytes() == before
    tally("refused" if ok else "lost_or_wrong")
    assert ok
    assert [n for n in listing(tmp_path) if not n.endswith(".partial")] == ["good.h5"]


def _limited_build(out: Path, limit: int) -> subprocess.CompletedProcess:
    def pre() -> None:
        import resource

        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run(build_cmd(out), cwd=REPO, env=ENV, capture_output=True, text=True,
                          timeout=600, preexec_fn=pre)


@pytest.fixture(scope="module")
def full_disk_build(small_map_file, tmp_path_factory):
    """A real CLI build whose checkpoint writes hit a 200 kB file-size limit."""
    d = tmp_path_factory.mktemp("fulldisk")
    good = d / "good.h5"
    good.write_bytes(small_map_file.read_bytes())
    before = good.read_bytes()
    return good, before, _limited_build(good, 200_000)


@pytest.mark.slow
@pytest.mark.subprocess
def test_full_disk_during_build_keeps_the_good_map(full_disk_build):
    good, before, r = full_disk_build
    assert r.returncode != 0
    ok = good.read_bytes() == before
    tally("harmless" if ok else "lost_or_wrong")
    assert ok and same_map(load_map(good), load_map(good))


@pytest.mark.slow
@pytest.mark.subprocess
def test_full_disk_during_build_is_a_clean_error(full_disk_build):
    """A failed checkpoint write is a one-line error (exit 2), no temp file left."""
    good, _, r = full_disk_build
    assert r.returncode == 2, r.stderr[-500:]
    one_line(r.stderr)
    ckpt = good.with_name(good.name + ".partial")
    assert not any(f.name.endswith(".tmp.npz") for f in ckpt.glob(".*"))


# ------------------------------------------------------------ unwritable output path


class _BuildStarted(ReachmapError):
    pass


@pytest.fixture
def no_build(monkeypatch):
    """Fail loudly if the CLI gets as far as loading the robot or building."""
    calls = []

    def sentinel(*a, **k):
        calls.append(a)
        raise _BuildStarted("BUILD STARTED")

    import reachmap.builder
    import reachmap.model.registry

    monkeypatch.setattr(reachmap.builder, "build_maps", sentinel)
    monkeypatch.setattr(reachmap.model.registry, "load_robot", sentinel)
    return calls


def _unwritable(tmp_path: Path, case: str) -> Path:
    if case == "parent is a file":
        (tmp_path / "file").write_text("x")
        return tmp_path / "file" / "m.h5"
    if case == "output is a directory":
        (tmp_path / "d.h5").mkdir()
        return tmp_path / "d.h5"
    if case == "wrong suffix":
        return tmp_path / "m.txt"
    if case == "parent cannot be created":
        return Path("/proc/reachmap-no-such-dir/m.h5")
    if case == "read-only directory":
        d = tmp_path / "ro"
        d.mkdir()
        d.chmod(0o555)
        return d / "m.h5"
    raise AssertionError(case)


@pytest.mark.parametrize("case", ["parent is a file", "output is a directory", "wrong suffix",
                                  "parent cannot be created", "read-only directory"])
def test_unwritable_output_fails_before_any_build_work(case, tmp_path, no_build, capsys):
    if case == "read-only directory" and os.geteuid() == 0:
        pytest.skip("root may write into a 0555 directory")
    out = _unwritable(tmp_path, case)
    before = sorted(tmp_path.rglob("*"))
    assert main(["build", "--out", str(out), "--no-progress"]) == 2
    msg = one_line(capsys.readouterr().err)
    assert msg.startswith("reachmap: error: ") and "BUILD STARTED" not in msg, msg
    assert not no_build
    assert sorted(tmp_path.rglob("*")) == before  # no partial map, no checkpoint folder
    tally("refused")


@pytest.mark.parametrize("out", ["/proc/reachmap-test.h5", "/sys/reachmap-test.h5"])
def test_unwritable_special_fs_fails_before_build(out, no_build, capsys):
    rc = main(["build", "--out", out, "--no-progress"])
    capsys.readouterr()
    assert rc == 2 and not no_build


@pytest.mark.subprocess
def test_unwritable_output_real_process(tmp_path):
    (tmp_path / "file").write_text("x")
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "reachmap", "build", "--out",
                        str(tmp_path / "file" / "m.h5")], cwd=REPO, env=ENV,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    msg = one_line(r.stderr)
    assert "not a directory" in msg and str(tmp_path / "file") in msg
    assert time.monotonic() - t0 < 60
    assert listing(tmp_path) == ["file"]
    tally("refused")
