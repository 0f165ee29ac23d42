#!/usr/bin/env python
"""Mean ± std of the final post-evaluated fitness over the S<seed>.fit files of a folder
(evorobotpy's plotave.py).

    python bin/plotave.py [FOLDER] [--st FILE] [-o PNG] [--show]

Prints "Average Generalization: mean +-std (k S*.fit files)" (std as np.std, ddof 0),
saves a PNG of the per-seed values (default FOLDER/plotave.png) and, with --st, writes
the values one per line as the reference's <folder>.st file did.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from evorobotpy3.analysis.results import ResultsError, read_fit_line  # noqa: E402

_FIT = re.compile(r"^S(-?\d+)\.fit$")


def final_values(folder: Path) -> list[tuple[int, float]]:
    """(seed, bestgfit) of every S<seed>.fit file of ``folder``, by seed."""
    if not folder.is_dir():
        raise ResultsError(f"{folder}: no such folder")
    found = []
    for path in folder.iterdir():
        match = _FIT.match(path.name)
        if match:
            values = read_fit_line(path)
            if "bestgfit" not in values:
                raise ResultsError(f"{path}: no 'bestgfit' value")
            found.append((int(match.group(1)), values["bestgfit"]))
    if not found:
        raise ResultsError(f"{folder}: no S<seed>.fit files")
    return sorted(found)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", nargs="?", default=".", help="folder with S<seed>.fit files")
    parser.add_argument("-o", "--out", help="PNG file to write (default FOLDER/plotave.png)")
    parser.add_argument("--st", help="also write the values, one per line, to this file")
    parser.add_argument("--show", action="store_true", help="also show the plot in a window")
    args = parser.parse_args(argv)
    import matplotlib

    if not args.show:
        matplotlib.use("Agg")
    from evorobotpy3.analysis import plots

    folder = Path(args.folder)
    try:
        pairs = final_values(folder)
        seeds = [seed for seed, _ in pairs]
        values = np.array([value for _, value in pairs])
        if args.st:
            Path(args.st).write_text("".join(f"{value:f}\n" for value in values))
        out = Path(args.out) if args.out else folder / "plotave.png"
        written = plots.plot_final_values(seeds, values, str(folder.resolve().name), out)
    except (ResultsError, OSError, ValueError) as error:
        print(f"plotave.py: {error}", file=sys.stderr)
        return 2
    print(f"Average Generalization: {np.mean(values):.2f} +-{np.std(values):.2f} "
          f"({len(values)} S*.fit files)")
    if args.show:
        import matplotlib.pyplot as plt

        plt.imshow(plt.imread(written))
        plt.axis("off")
        plt.show()
    return 0


if __name__ == "__main__":
    sys.exit(main())
