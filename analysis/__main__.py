"""``python -m analysis PATH [PATH ...] [--out DIR]``: write the sweep report.

PATH is a sweep folder (holding ``ledger.sqlite``) or a ledger file; several
are combined into one report. The report (``report.html``, ``report.md``,
``figures/``, ``tables/``) goes to DIR, default the first PATH's folder.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from analysis.report import write_report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis", description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", type=Path, metavar="PATH",
                        help="sweep folder or ledger.sqlite (several are combined)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="output folder (default: the first PATH's folder)")
    parser.add_argument("--all-runs", action="store_true",
                        help="in an unfinished sweep, use every finished run, not only the complete seed rounds")
    args = parser.parse_args(argv)
    try:
        path = write_report(args.paths if len(args.paths) > 1 else args.paths[0], args.out, args.all_runs)
    except FileNotFoundError as e:
        print(f"python -m analysis: {e}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
