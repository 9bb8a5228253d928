"""``nicert repair PLANT --out fixed.json``: the nearest NI model, certified, with its change.

Exit status: 0 repaired (or already ``ni``: nothing to do), 1 refused or not certified (the
reason is printed), 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from nicert.cli.argtypes import positive_float

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add the ``repair`` sub-command to an argparse sub-parser set.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The object returned by :meth:`argparse.ArgumentParser.add_subparsers`.
    """
    from nicert.ni.repair import MAX_CHANGE

    p = subparsers.add_parser(
        "repair", help="the nearest NI model of a plant that violates NI by a little",
        description="Run nicert.enforce_ni: a skew correction of G(0) and D, a projection of "
                    "the modal residues onto NI terms and a PSD re-fit with the poles fixed; "
                    "the certified candidate with the smallest proved change wins. Exit code "
                    "0 repaired (or already ni), 1 refused or not certified, 2 error.")
    p.add_argument("plant_file", metavar="PLANT", help="plant file (.json/.npz/.mat)")
    p.add_argument("--out", metavar="FIXED.json", default=None,
                   help="write the repaired plant to this file (.json, .npz or .mat)")
    p.add_argument("--certificate", metavar="CERT.json", default=None,
                   help="write the repaired plant's certificate JSON to this file")
    p.add_argument("--max-change", type=positive_float, default=MAX_CHANGE, metavar="REL",
                   help=f"refuse when the relative change exceeds this (default {MAX_CHANGE})")
    p.add_argument("--band", type=positive_float, nargs=2, default=None,
                   metavar=("W_LO", "W_HI"),
                   help="the band (rad/s) where the repaired model must stay closest: the "
                        "re-fit weighs it 1 (elsewhere 0.01), the change is also bounded over "
                        "it, and the smallest in-band change wins")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=_cmd_repair)


def _cmd_repair(args: argparse.Namespace) -> int:
    from nicert import Plant
    from nicert.errors import ParameterError
    from nicert.ni.repair import enforce_ni

    plant = Plant.from_file(args.plant_file)
    band = None
    if args.band is not None:
        if not args.band[0] < args.band[1]:
            raise ParameterError(f"argument --band: need W_LO < W_HI, got {args.band}")
        band = (args.band[0], args.band[1])
    rep = enforce_ni(plant, band=band, max_change=args.max_change)
    if rep.ok and rep.plant is not None:
        if args.out is not None:
            rep.plant.save(args.out)
        if args.certificate is not None and rep.certificate is not None:
            Path(args.certificate).write_text(rep.certificate.to_json(indent=2) + "\n")
    change = rep.change
    if args.json:
        print(json.dumps({
            "status": rep.status, "reason": rep.reason, "seconds": rep.seconds,
            "change": None if change is None else {
                "value": change.value, "bound": change.bound,
                "modal_error": change.modal_error, "sampled": change.sampled,
                "grid": change.grid, "method": change.method, "violation": change.floor,
                "ratio": change.ratio if change.floor > 0 else None,
                "band": None if change.band is None else list(change.band),
                "in_band": change.in_band, "scale": change.scale},
            "certificate": None if rep.certificate is None else str(rep.certificate.status),
            "report": list(rep.report)}, indent=2))
    else:
        print(f"plant          {plant.name or args.plant_file} (n = {plant.n_states}, "
              f"m = {plant.n_io})")
        print(f"status         {rep.status}" + (f": {rep.reason}" if rep.reason else ""))
        if change is not None:
            print(f"change         {change.summary()}")
        if rep.certificate is not None:
            print(f"certificate    {rep.certificate.status} via "
                  f"{rep.certificate.route or '--'}")
        print(f"time           {rep.seconds:.2f} s")
        for line in rep.report:
            print(f"  {line}")
        if rep.ok and args.out is not None:
            print(f"wrote          {args.out}")
    if not rep.ok and args.out is not None:
        print(f"nicert: {args.out} not written ({rep.status})", file=sys.stderr)
    return 0 if rep.ok else 1
