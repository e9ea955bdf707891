"""``python -m streammotp.evaluation.sidecar_cli P.json ...``: give existing prediction files their binary
companion (:mod:`.prediction_sidecar`), e.g. a file from elsewhere that will be scored more than once.

A module of its own, outside what ``streammotp.evaluation`` imports, so ``python -m`` runs it cleanly.
"""

from __future__ import annotations

import argparse
import sys

from streammotp.evaluation.prediction_sidecar import write_sidecar


def main(argv: list[str] | None = None) -> int:
    """Write each file's companion and print its path; 1 if some file got none (argparse: 2 without files)."""
    parser = argparse.ArgumentParser(prog="python -m streammotp.evaluation.sidecar_cli",
                                     description="write PREDICTIONS.json.sidecar beside each file "
                                                 "(motp-score then reads its entries from it)")
    parser.add_argument("paths", nargs="+", metavar="PREDICTIONS.json")
    paths = parser.parse_args(argv).paths
    status = 0
    for p in paths:
        try:
            side = write_sidecar(p)
        except OSError as e:
            print(f"{p}: {e}", file=sys.stderr)
            status = 1
            continue
        if side is None:
            print(f"{p}: no companion (not a prediction file the fast reader takes; motp-score reads the JSON "
                  "and names what is wrong)", file=sys.stderr)
            status = 1
        else:
            print(side)
    return status


if __name__ == "__main__":
    sys.exit(main())
