"""``febkit <command>``: every sub-command in one place, each a thin layer over the Python API.

A user mistake (bad file, bad option) raises :class:`~febkit.febio.errors.FebError`; ``main``
prints its one-line message to stderr and exits 2. Anything else is a bug and shows a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from . import __version__
from .febio.errors import FebError

EXAMPLES = {
    "info": "example: febkit info openknee_samples/knee_coarse.feb",
    "convert": "example: febkit convert old_model_v25.feb model_v40.feb",
    "solve": "example: febkit solve model.feb -o model.log -p model.xplt",
}

# modules that register further sub-commands: module path -> function name
EXTENSIONS = [("febkit.edit.cli", "add_commands"), ("febkit.fit.cli", "add_commands"),
              ("febkit.results.cli", "add_commands"), ("febkit.study.cli", "add_commands")]


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad option as one line + exit 2 (its usual code)."""

    def error(self, message):
        self.exit(2, f"febkit: error: {message}\n")


def cmd_info(args) -> int:
    from .febio.document import read
    from .info import summary
    print(summary(read(args.file).to_model()))
    return 0


def cmd_convert(args) -> int:
    from .febio.document import read
    from .febio.writer import write
    src, dst = Path(args.input), Path(args.output)
    if dst.exists() and src.exists() and dst.resolve() == src.resolve():
        raise FebError("refusing to overwrite the input file", file=str(dst),
                       expected="a different output path")
    write(read(src).to_model(), dst)
    print(f"wrote {dst} (febio_spec 4.0)")
    return 0


def cmd_solve(args) -> int:
    from .solver.run import solve_file
    return solve_file(args.file, log=args.o, plot=args.p, vtu=args.vtu,
                      linear_solver=args.linear_solver, quiet=args.silent,
                      exact_projection=args.exact_projection)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="febkit", description="Read, edit and solve FEBio models.")
    p.add_argument("--version", action="version", version=f"febkit {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    s = sub.add_parser("info", help="summarise a model", epilog=EXAMPLES["info"])
    s.add_argument("file")
    s.set_defaults(func=cmd_info)

    s = sub.add_parser("convert", help="rewrite any spec version as febio_spec 4.0",
                       epilog=EXAMPLES["convert"])
    s.add_argument("input")
    s.add_argument("output")
    s.set_defaults(func=cmd_convert)

    s = sub.add_parser("solve", help="solve a model with febkit's implicit solver",
                       epilog=EXAMPLES["solve"])
    s.add_argument("file")
    s.add_argument("-o", metavar="LOG", help="main log file (default: next to the input)")
    s.add_argument("-p", metavar="PLOT", help="plot file .xplt (default: next to the input)")
    s.add_argument("--vtu", metavar="PVD", help="also write VTU files + a .pvd index")
    s.add_argument("--linear-solver", default="auto", choices=["auto", "pardiso", "scipy"])
    s.add_argument("--silent", action="store_true", help="no progress lines")
    s.add_argument("--exact-projection", action="store_true",
                   help="sliding-node-on-facet: project paired nodes exactly instead of with "
                        "FEBio's lag (a smooth residual; may converge where FEBio stalls, "
                        "and no longer reproduces FEBio's iterations)")
    s.set_defaults(func=cmd_solve)

    for mod, fn in EXTENSIONS:
        try:
            m = importlib.import_module(mod)
        except ImportError:
            continue
        getattr(m, fn)(sub)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except FebError as e:
        print(f"febkit: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("febkit: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
