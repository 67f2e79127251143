"""Builds on Dask (reachmap.builder.jobs, reachmap.builder.distributed): the same map bit for
bit as the serial build, a killed worker, a client that starts again, failing jobs.

The cluster tests share one two-worker LocalCluster (processes) and coarse builds (12 cm,
one radius)."""

from __future__ import annotations

import os
import signal
import threading
import time
from dataclasses import replace

import h5py
import numpy as np
import pytest

from reachmap.builder import BuildConfig
from reachmap.builder.jobs import BuildJob, _PartTask, _save_part, check_heights, run_jobs
from reachmap.config import GridConfig
from reachmap.errors import ConfigError, ReachmapError

COARSE = BuildConfig(grid=GridConfig(resolution=0.12, r_min=0.25, r_max=0.25, r_step=0.01),
                     n_samples=6000, seed=3)


def _arrays(path) -> dict[str, np.ndarray]:
    """Every dataset of the map layers (feasible masks, witnesses, qualities, axes)."""
    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and ("manipulation/" in name
                                                  or "observation/" in name):
                out[name] = obj[()]
        f.visititems(visit)
    assert any(k.endswith("feasible") for k in out)
    return out


def _same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert sorted(a) == sorted(b)
    for k in a:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), k


# ------------------------------------------------------------------ no cluster needed


def test_check_heights_sorts_and_refuses_bad_layers():
    assert check_heights([0.15, -0.1, 0]) == (-0.1, 0.0, 0.15)
    with pytest.raises(ConfigError, match="closer than"):
        check_heights([0.0, 0.005])
    with pytest.raises(ConfigError, match="within"):
        check_heights([3.0])
    with pytest.raises(ConfigError, match="at least one"):
        check_heights([])


def test_job_key_changes_with_what_decides_the_map(spot_source):
    job = BuildJob.from_source(spot_source, COARSE)
    assert job.key() == BuildJob.from_source(spot_source, COARSE).key()
    assert job.key() != BuildJob.from_source(spot_source, replace(COARSE, seed=4)).key()
    assert job.key() != BuildJob.from_source(spot_source, COARSE, heights=(0.0, 0.1)).key()
    assert job.sha256 == spot_source.sha256


def test_open_client_refuses_both_or_no_workers():
    from reachmap.builder.distributed import open_client

    with pytest.raises(ConfigError, match="not both"):
        with open_client(workers=2, scheduler="tcp://127.0.0.1:1"):
            pass
    with open_client() as c:
        assert c is None


def test_threads_per_worker_only_with_a_local_cluster(tmp_path, capsys):
    from reachmap.builder.distributed import open_client
    from reachmap.cli import _main

    for kw in ({}, {"scheduler": "tcp://127.0.0.1:1"}):
        with pytest.raises(ConfigError, match="--threads-per-worker .* --workers N"):
            with open_client(threads=1, **kw):
                pass
    out = tmp_path / "m.h5"
    assert _main.main(["build", "--threads-per-worker", "1", "--out", str(out),
                       "--no-progress"]) == 2
    assert "--threads-per-worker" in capsys.readouterr().err and not out.exists()
    with pytest.raises(SystemExit) as e:
        _main.main(["build", "--threads-per-worker", "0", "--workers", "1"])
    assert e.value.code == 2
    sweep = tmp_path / "s.toml"
    sweep.write_text('robot = "spot_z1"\nresolution = 0.2\nr = [0.25]\n[grid]\n'
                     '"tool.length" = [0.2]\n')
    assert _main.main(["sweep", str(sweep), "--out", str(tmp_path / "o"),
                       "--threads-per-worker", "1", "--no-progress"]) == 2
    err = capsys.readouterr()
    assert "--threads-per-worker" in err.err and "sweep" not in err.out  # before the file
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_threads_per_worker_reach_the_local_workers():
    pytest.importorskip("distributed")
    from reachmap.builder.distributed import local_cluster_threads, open_client
    from reachmap.builder.jobs import _worker_threads

    with open_client(workers=1, threads=1) as c:
        assert list(c.nthreads().values()) == [1]
        assert c.submit(_worker_threads, pure=False).result() == 1  # what a part's numba gets
    with open_client(workers=1) as c:  # default: the cores shared out
        assert list(c.nthreads().values()) == [local_cluster_threads(1)]


def test_unreachable_scheduler_is_one_clear_error():
    from reachmap.builder.distributed import open_client

    with pytest.raises(ReachmapError, match="cannot reach the Dask scheduler"):
        with open_client(scheduler="tcp://127.0.0.1:9", timeout=1.0):
            pass


def test_stored_part_round_trip_and_damage(tmp_path, spot_source):
    from reachmap.builder._layers import _Layer
    from reachmap.builder._pipeline import MapPart
    from reachmap.builder.jobs import _load_part

    job = BuildJob.from_source(spot_source, COARSE)
    task = _PartTask(job, 0, 0, "observation")
    rng = np.random.default_rng(0)
    lay = _Layer(rng.random((3, 4)) > 0.5, rng.random((3, 4, 6)), rng.random((3, 4)), 7, 1.5,
                 0.25)
    part = MapPart("observation", np.arange(3.0), np.arange(4.0), np.array([-1, 1, 1, 1, -1, -1]),
                   99, [lay], [{"stage": "observation", "seconds": 1.0}], 2.0)
    _save_part(tmp_path, task, part)
    back = _load_part(tmp_path, task)
    assert back is not None and back.forward_samples == 99 and back.stages == part.stages
    assert np.array_equal(back.layers[0].q, lay.q) and np.array_equal(back.signs, part.signs)
    assert back.layers[0].solves == 7
    # another job's part, or a damaged one, is not used
    other = _PartTask(BuildJob.from_source(spot_source, replace(COARSE, seed=9)), 0, 0,
                      "observation")
    assert _load_part(tmp_path, other) is None
    (tmp_path / f"{task.stem}.npz").write_bytes(b"not a zip file")
    assert _load_part(tmp_path, task) is None


# ------------------------------------------------------------------ on a LocalCluster


@pytest.fixture(scope="module")
def client():
    pytest.importorskip("distributed")
    from reachmap.builder.distributed import open_client

    with open_client(workers=2) as c:
        yield c


@pytest.fixture(scope="module")
def serial(spot_source, tmp_path_factory):
    """The serial build of a two-height job (and of its first height alone)."""
    d = tmp_path_factory.mktemp("serial")
    job = BuildJob.from_source(spot_source, COARSE, heights=(0.0, 0.12))
    run_jobs([job], [d / "two.h5"], progress=False, keep_going=False)
    return job, d / "two.h5"


@pytest.mark.slow
def test_dask_build_is_bitwise_the_serial_build(client, serial, tmp_path):
    job, ref = serial
    out = run_jobs([job], [tmp_path / "dask.h5"], client=client, progress=False,
                   keep_going=False)
    assert out[0].ok and out[0].path.is_file()
    _same(_arrays(ref), _arrays(tmp_path / "dask.h5"))
    assert not (tmp_path / "dask.h5.partial").exists()  # parts removed once written


@pytest.mark.slow
def test_each_height_layer_is_the_single_height_build(serial, spot_source, tmp_path):
    from reachmap.io.hdf5 import load_map

    job, ref = serial
    one = BuildJob.from_source(spot_source, COARSE, heights=(0.12,))
    run_jobs([one], [tmp_path / "h.h5"], progress=False, keep_going=False)
    a, b = load_map(ref, height=0.12), load_map(tmp_path / "h.h5")
    assert b.target_height == pytest.approx(0.12)
    for x, y in ((a.manipulation, b.manipulation), (a.observation, b.observation)):
        assert np.array_equal(x.feasible, y.feasible)
        assert np.array_equal(x.q, y.q, equal_nan=True)
    ground = load_map(ref, height=0.0)
    # another target plane is another map (a test that could not tell them apart is void)
    assert not np.array_equal(ground.manipulation.feasible, a.manipulation.feasible)


@pytest.mark.slow
def test_client_started_again_builds_only_the_missing_parts(client, serial, tmp_path, capfd):
    from reachmap.builder.jobs import _compute_part

    job, ref = serial
    path = tmp_path / "resumed.h5"
    folder = tmp_path / "resumed.h5.partial" / "parts"
    task = _PartTask(job, 1, 0, "manipulation")
    _save_part(folder, task, _compute_part(task))  # what a killed client had stored
    out = run_jobs([job], [path], client=client, progress=True, keep_going=False)
    assert out[0].ok
    assert "1 of 4 parts found in the checkpoints" in capfd.readouterr().err
    _same(_arrays(ref), _arrays(path))


@pytest.mark.slow
def test_killed_worker_gives_the_same_map(client, serial, tmp_path):
    job, ref = serial
    pids = client.run(os.getpid)  # worker address -> process id
    killed: list[str] = []

    def kill_first_busy() -> None:
        t_end = time.time() + 60
        while time.time() < t_end and not killed:
            for addr, keys in client.processing().items():
                if any(str(k).startswith("reachmap-part-") for k in keys) and addr in pids:
                    time.sleep(0.5)  # inside the task
                    os.kill(pids[addr], signal.SIGKILL)
                    killed.append(addr)
                    return
            time.sleep(0.05)

    th = threading.Thread(target=kill_first_busy)
    th.start()
    out = run_jobs([job], [tmp_path / "killed.h5"], client=client, progress=False,
                   keep_going=False)
    th.join()
    assert killed, "no task was seen running: nothing was killed"
    assert out[0].ok
    _same(_arrays(ref), _arrays(tmp_path / "killed.h5"))
    client.wait_for_workers(2, timeout=60)  # the nanny restarted it


@pytest.mark.slow
def test_a_failing_job_does_not_stop_the_others(client, spot_source, tmp_path):
    broken = BuildJob("broken", "<robot name='x'><link name='a'/>", spot_source.toml_text,
                      COARSE)
    good = BuildJob.from_source(spot_source, replace(COARSE, seed=5))
    seen = []
    out = run_jobs([broken, good], [tmp_path / "b.h5", tmp_path / "g.h5"], client=client,
                   progress=False, on_done=seen.append)
    assert [o.name for o in out] == ["broken", "spot_z1"]
    assert out[0].error and "\n" not in out[0].error and not (tmp_path / "b.h5").exists()
    assert out[1].ok and (tmp_path / "g.h5").is_file()
    assert sorted(o.name for o in seen) == ["broken", "spot_z1"]
    # a second run skips the finished file and tries the failed job again
    again = run_jobs([broken, good], [tmp_path / "b.h5", tmp_path / "g.h5"], client=client,
                     progress=False)
    assert again[1].skipped and not again[0].ok


@pytest.mark.slow
@pytest.mark.subprocess
def test_killed_client_started_again_resumes_to_the_same_map(serial, tmp_path):
    """`reachmap build --workers 2` killed (with its cluster) once a part is stored, then
    run again: it builds only the missing parts, and the map is the serial build's."""
    import subprocess
    import sys

    job, ref = serial
    out = tmp_path / "cli.h5"
    argv = [sys.executable, "-m", "reachmap", "build", "--workers", "2", "--resolution",
            "0.12", "--r-min", "0.25", "--r-max", "0.25", "--samples", "6000", "--seed", "3",
            "--target-heights", "0,0.12", "--out", str(out)]
    parts = tmp_path / "cli.h5.partial" / "parts"
    p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
    try:
        t_end = time.time() + 120
        while time.time() < t_end and not list(parts.glob("*.json")) and p.poll() is None:
            time.sleep(0.05)
    finally:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
    stored = len(list(parts.glob("*.json")))
    assert 1 <= stored < 4 and not out.exists(), "the client was not killed part-way"
    r = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"{stored} of 4 parts found in the checkpoints" in r.stderr
    _same(_arrays(ref), _arrays(out))
