"""Build dist/KimaTire.fmu (and optionally the benchmark floor FMU).

    python build_fmu.py                 # -> dist/KimaTire.fmu
    python build_fmu.py --out DIR       # -> DIR/KimaTire.fmu
    python build_fmu.py --floor         # also DIR/KimaFloor.fmu (bench/bench_fmu.py)
    python build_fmu.py --pythonfmu-binary   # keep pythonfmu's Linux binary (not the project's)

The logic lives in :mod:`solver.fmu.build` (``build``, ``build_floor``,
``ensure_fmu``) so that the package (``kima demo``) can build the FMU too.
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from solver.fmu.build import build, build_floor, ensure_fmu  # noqa: E402

__all__ = ["build", "build_floor", "ensure_fmu", "main"]


def main(argv=None):
    """Command line entry point; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="dist", help="output folder (default: dist)")
    parser.add_argument("--floor", action="store_true", help="also build the trivial floor FMU")
    parser.add_argument("--pythonfmu-binary", action="store_true",
                        help="keep pythonfmu's Linux binary instead of compiling the project's own "
                             "(fmu_src/native/kimafmi.c; docs/fmu.md)")
    args = parser.parse_args(argv)
    native = not args.pythonfmu_binary
    fmu = build(args.out, native=native)
    print(f"wrote {fmu}")
    if args.floor:
        print(f"wrote {build_floor(args.out, native=native)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
