"""The ``clegg`` command line. Thin: parses arguments and calls the library.

Exit codes: 0 success, 1 a run failed (e.g. a diverging simulation), 2 a usage
or input mistake (one line on stderr, no traceback).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import __version__


class UsageError(Exception):
    """A mistake of the user's: reported as one line, exit code 2."""


def _cmd_paper(args):
    from .studies.paper import run_paper
    out = run_paper(Path(args.out), quick=args.quick, jobs=args.jobs, quiet=args.quiet)
    print(out)
    return 0


def build_parser():
    p = argparse.ArgumentParser(
        prog="clegg", description="Reset control systems: describing functions, stability, simulation.",
        epilog="examples:\n  clegg paper --out results/paper\n  clegg paper --quick",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"clegg {__version__}")
    sub = p.add_subparsers(dest="cmd", metavar="COMMAND")

    pp = sub.add_parser("paper", help="reproduce the paper's figures into a folder",
                        description="Reproduce the paper's figures, data and report into --out.",
                        epilog="example:\n  clegg paper --out results/paper --quick",
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    pp.add_argument("--out", default="results/paper", help="output folder (default: results/paper)")
    pp.add_argument("--quick", action="store_true", help="coarser grids, for a fast check")
    pp.add_argument("--jobs", type=int, default=None, help="worker threads (default: all cores)")
    pp.add_argument("--quiet", action="store_true", help="no progress output")
    pp.set_defaults(func=_cmd_paper)
    return p


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.cmd is None:
        parser.print_help()
        return 2
    if getattr(args, "jobs", None) is not None and args.jobs < 1:
        print(f"clegg: error: --jobs must be >= 1, got {args.jobs}", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except (UsageError, ValueError, TypeError, FileNotFoundError) as exc:
        print(f"clegg: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("clegg: interrupted", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
