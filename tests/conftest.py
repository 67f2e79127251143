"""Shared fixtures: robots are loaded once per session; a small real map is built once."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


@pytest.fixture(scope="session")
def spot_source():
    from reachmap.robots import read_robot

    return read_robot("spot_z1")


@pytest.fixture(scope="session")
def spot(spot_source):
    from reachmap.robots import load_robot

    return load_robot(spot_source)


@pytest.fixture(scope="session")
def b1():
    from reachmap.robots import load_robot

    return load_robot("b1_z1")


@pytest.fixture(scope="session")
def small_map(spot, spot_source):
    """A real spot_z1 map on a coarse grid (4 cm, radii 0.20 and 0.30 m): fast to build."""
    from reachmap.build import BuildConfig, build_maps
    from reachmap.config import GridConfig

    cfg = BuildConfig(grid=GridConfig(resolution=0.04, r_min=0.20, r_max=0.30, r_step=0.10),
                      n_samples=30_000, seed=1)
    return build_maps(spot, spot_source.urdf_text, spot_source.toml_text, spot_source.sha256,
                      cfg)


@pytest.fixture(scope="session")
def small_map_file(small_map, tmp_path_factory):
    from reachmap.mapio import save_map

    p = tmp_path_factory.mktemp("maps") / "spot_small.h5"
    save_map(small_map, p)
    return p


@pytest.fixture()
def rng():
    return np.random.default_rng(12345)


def report_line(pytestconfig, line: str) -> None:
    """Print a summary line in pytest's terminal output, outside output capturing."""
    tr = pytestconfig.pluginmanager.get_plugin("terminalreporter")
    cap = pytestconfig.pluginmanager.get_plugin("capturemanager")
    if tr is not None and cap is not None:
        with cap.global_and_fixture_disabled():
            tr.write_line("")
            tr.write_line(line)


def near_contact_configs(m, robot, n: int, seed: int) -> np.ndarray:
    """n configurations (n, nq) near contact: the map's R_m witnesses, each perturbed by
    0.15 rad (normal) in every joint, clipped to the joint limits."""
    W = m.manipulation.q[m.manipulation.feasible.astype(bool)]
    rng = np.random.default_rng(seed)
    return np.clip(W[rng.integers(len(W), size=n)] + rng.normal(0, 0.15, (n, robot.nq)),
                   robot.chain.lower, robot.chain.upper)


# R_m witnesses of the 2026-12-14 default map that coal's default requests (no contacts)
# called free: the torch cylinder 2.3, 0.3, 1.4 and 4.7 cm deep in a leg box
TORCH_IN_LEG = [
    ("rear_right_lower_leg_0", [-2.6179938779914944, 2.9670597283903604, -1.3908536245222414,
                                -0.5136285374015997, -0.32760309949391403, 1.9465554747989797]),
    ("rear_right_lower_leg_0", [-2.5962239894637853, 2.9670597283903604, -1.7787925531846085,
                                0.04996323014201953, -0.31694187837416854, 0.2327105669325773]),
    ("front_right_lower_leg_0", [-2.0900770619825084, 2.7999449218191064, -1.2938457870181712,
                                 0.41293240100477935, -0.03761711062113447, -1.163552834662886]),
    ("front_right_lower_leg_0", [-1.9393995971079856, 2.8304165128157726, -1.1843105906627296,
                                 0.3424515967360169, 0.017714345449414408, 1.6068849813167665]),
]
