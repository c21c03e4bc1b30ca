"""``tcallus verify``: the analytic verification cases of the poroelastic core."""
from __future__ import annotations

import json

from ..errors import InputError
from .common import setup_logging


def add_parsers(sub) -> None:
    p = sub.add_parser("verify", help="run the analytic verification cases of the poroelastic core and the cell models")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="[CASE.]KEY=VALUE")
    p.add_argument("--case", action="append", help="only this case (repeatable)")
    p.add_argument("--json", action="store_true", help="print a JSON list of results")
    p.add_argument("--arch", default=None)
    p.add_argument("--threads", type=int, default=None, help="CPU threads of the Taichi kernels")
    p.add_argument("-q", "--quiet", action="store_true")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(fn=cmd_verify)


def cmd_verify(args) -> int:
    setup_logging(args)
    from .. import runtime
    from ..verify.cases import CASES, parse_overrides, run_cases

    overrides = parse_overrides(args.sets)
    for c in args.case or ():
        if c not in CASES:
            raise InputError(f"--case {c!r}: unknown verification case; allowed: {', '.join(CASES)}")
    runtime.init(arch=args.arch or "cpu", threads=args.threads or None)
    rows = run_cases(args.case or None, overrides)
    if args.json:
        print(json.dumps([r.as_dict() for r in rows], indent=2))
    else:
        print(f"{'case':18s} {'quantity':48s} {'rel_error':>10s} {'tol':>8s}  result")
        for r in rows:
            print(f"{r.case:18s} {r.quantity:48s} {r.rel_error:10.3e} {r.tolerance:8.1e}  "
                  f"{'PASS' if r.passed else 'FAIL'}")
        print(f"{sum(r.passed for r in rows)} passed, {sum(not r.passed for r in rows)} failed")
    return 0 if all(r.passed for r in rows) else 1
