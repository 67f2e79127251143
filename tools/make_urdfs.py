#!/usr/bin/env python3
"""Write (or with --check, verify) the built-in URDFs in urdf/ from reachmap.model.urdfgen."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from reachmap.model.urdfgen import b1_z1_urdf, spot_z1_urdf

ROOT = Path(__file__).resolve().parent.parent / "urdf"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--check", action="store_true", help="fail if a file is out of date")
    a = ap.parse_args()
    bad = 0
    for name, text in (("spot_z1.urdf", spot_z1_urdf()), ("b1_z1.urdf", b1_z1_urdf())):
        p = ROOT / name
        if a.check:
            if not p.is_file() or p.read_text() != text:
                print(f"{p} is out of date: run tools/make_urdfs.py", file=sys.stderr)
                bad += 1
        else:
            p.write_text(text)
            print(f"wrote {p}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
