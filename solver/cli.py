"""The ``kima`` console command.

Sub-commands live next to the stage they drive; each stage module exposes
``register(subparsers)`` that adds its parsers and sets ``func`` on them:

===================  =====================================
``kima model``       steady-state KIMA evaluation / sweeps   (solver.kima.cli)
``kima mf ...``      Magic Formula table fitting            (solver.mf.cli)
``kima run``         run a scenario TOML (co-simulation)    (solver.cosim.cli)
``kima demo``        build the FMU and run the default run  (solver.cosim.cli)
``kima gap``         sim-to-real gap diagnosis              (solver.gap.cli)
``kima gap-benchmark`` synthetic identification benchmark   (solver.gap.cli)
``kima fe ...``       virtual soil tests, soil calibration    (solver.fe.cli)
===================  =====================================
"""

import argparse
import importlib
import sys

from ._version import __version__
from .errors import KimaError

__all__ = ["main"]

_STAGES = ("solver.kima.cli", "solver.mf.cli", "solver.cosim.cli", "solver.gap.cli", "solver.fe.cli")


def build_parser():
    """Return the top-level argument parser with every available stage."""
    parser = argparse.ArgumentParser(prog="kima", description="KIMA tire-soil model tools")
    parser.add_argument("--version", action="version", version=f"kima {__version__}")
    sub = parser.add_subparsers(dest="command")
    for name in _STAGES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # a stage not built yet
            if exc.name and exc.name.startswith(name.rsplit(".", 1)[0]):
                continue
            raise
        mod.register(sub)
    return parser


def main(argv=None):
    """Entry point of the ``kima`` command; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KimaError as exc:
        print(f"kima: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
