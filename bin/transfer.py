#!/usr/bin/env python
"""Score finished runs under another experiment's settings, on their own held-out episodes.

    python bin/transfer.py -f corrected.ini runs/aggregation -o compare [--own reference]

Each folder argument is a variant folder or a task folder (as for compare.py) whose runs
have their held-out results (heldoutS<seed>.json).  Every run's bestgS<seed>.npy is scored
under the settings of -f on the same episodes; writes OUT/transfer.csv (one row per run)
and OUT/transfer.md (per variant both means and the paired Wilcoxon test, between variants
the paper's tests under each setting).  See evorobotpy3/runtime/transfer.py.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import environments  # noqa: E402  (registers the tasks)
from evorobotpy3.analysis.results import ResultsError  # noqa: E402
from evorobotpy3.config import load_experiment  # noqa: E402
from evorobotpy3.options import ConfigError  # noqa: E402
from evorobotpy3.runtime import transfer  # noqa: E402
from evorobotpy3.safefiles import printable_console  # noqa: E402


def _arguments(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-f", "--fileini", required=True,
                        help="the .ini whose settings the genomes are scored under")
    parser.add_argument("folders", nargs="+", help="variant folders or task folders")
    parser.add_argument("-o", "--out", default="results/compare",
                        help="output folder (default results/compare)")
    parser.add_argument("--own", default="own settings",
                        help="name of the runs' own settings in transfer.md's header")
    parser.add_argument("--other", default=None,
                        help="name of the -f settings in transfer.md (default: the file name)")
    parser.add_argument("-q", "--quiet", action="store_true", help="no line per run")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = _arguments(argv)
    try:
        exp = load_experiment(args.fileini, [environments.READY_DIR])
        rows = transfer.transfer_rows(
            exp, args.folders, notify=(lambda _m: None) if args.quiet else print)
        other = args.other or Path(args.fileini).name
        written = transfer.write_transfer(rows, Path(args.out), args.own, other)
    except (ConfigError, ResultsError, ValueError) as error:
        print(f"transfer.py: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"transfer.py: {error.filename or args.out}: {error.strerror or error}",
              file=sys.stderr)
        return 2
    print(f"transfer.py: {len(rows)} run(s) -> {written[0]}, {written[1]}")
    return 0


def console() -> int:
    """The installed command ``evorobotpy3-transfer``: the same as ``python bin/transfer.py``."""
    printable_console()
    return main()


if __name__ == "__main__":
    sys.exit(console())
