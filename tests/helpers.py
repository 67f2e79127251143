"""Helpers shared by the tests (imported as ``from helpers import ...``; conftest.py only
holds fixtures)."""

from __future__ import annotations

import hashlib

import numpy as np


def feasible_digest(feasible: np.ndarray) -> str:
    """SHA-256 of a feasible mask as uint8 bytes (C order): how map digests are pinned."""
    return hashlib.sha256(np.ascontiguousarray(feasible, dtype=np.uint8).tobytes()).hexdigest()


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


_SENTINEL = 12345.678


def rows_in_pieces(kernel, args: tuple, outs: tuple, pieces: int = 7) -> tuple:
    """Run a ``kernel(first, step, *args, *outs)`` batch kernel (reachmap._rows.run_rows'
    contract) as ``pieces`` interleaved pieces, in this thread, on outputs filled with a
    sentinel (bool outputs: both False and True), and check it against one call over all
    rows: every row written, the same bits. ``outs`` are templates (their shapes and
    dtypes); returns the outputs."""
    def filled(fill_bool: bool) -> tuple:
        return tuple(np.full(o.shape, fill_bool if o.dtype == np.bool_ else _SENTINEL,
                             dtype=o.dtype) for o in outs)

    whole = filled(False)
    kernel(0, 1, *args, *whole)
    for fill in (False, True):
        part = filled(fill)
        for p in range(pieces):
            kernel(p, pieces, *args, *part)
        for a, b in zip(whole, part, strict=True):
            assert np.array_equal(a, b, equal_nan=True), "a piece missed or changed rows"
    for a in whole:
        if a.dtype != np.bool_:
            assert not np.any(a == _SENTINEL), "a row was never written"
    return whole
