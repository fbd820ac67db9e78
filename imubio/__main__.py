"""Command line: ``python -m imubio reproduce | generate | inspect FILE.c3d``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from imubio.errors import ImubioError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m imubio", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    rep = sub.add_parser("reproduce", help="run every notebook in place and write figures/")
    rep.add_argument("--notebooks", default=None, help="folder of notebooks (default: the suite's)")

    gen = sub.add_parser("generate", help="regenerate the digital-twin dataset")
    gen.add_argument("--out", default="data", help="output folder (default: data)")
    gen.add_argument("--quiet", action="store_true", help="no progress output")

    ins = sub.add_parser("inspect", help="summarise a C3D file before trusting it")
    ins.add_argument("file", help="path to a .c3d file")

    args = parser.parse_args(argv)
    try:
        if args.command == "inspect":
            from imubio.io import inspect_report

            print(inspect_report(args.file))
        elif args.command == "generate":
            from imubio.simulate import generate

            generate(Path(args.out), progress=not args.quiet)
        elif args.command == "reproduce":
            from imubio.reproduce import reproduce

            reproduce(args.notebooks)
    except ImubioError as err:
        print(f"imubio: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
