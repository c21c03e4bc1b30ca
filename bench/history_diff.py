"""Regression check of a refactoring: are two runs' histories the same?

Usage: python bench/history_diff.py BASE_DIR NEW_DIR [--rtol 1e-9]

Each history.csv found under BASE_DIR (recursively: a run folder, a reproduce or a
sweep folder) is compared with the file at the same relative path under NEW_DIR:
every numeric column of BASE except the timings (``seconds*``; columns only NEW has
are ignored), the same number of rows. Prints the largest relative difference per
file (relative to |base|, differences below 1e-14 ignored) and exits 1 if any
exceeds ``rtol``. history.csv holds 10 significant digits, so 1e-9 means "the same
numbers". Used for issue 21: ``tcallus reproduce --out BASE`` on the old commit,
``tcallus reproduce --out NEW`` on the new one, then this script.
"""
import csv, sys, math
from pathlib import Path
args = sys.argv[1:]
rtol = 1e-9
if "--rtol" in args:
    i = args.index("--rtol"); rtol = float(args[i + 1]); del args[i:i + 2]
base, new = Path(args[0]), Path(args[1])
bad = 0
files = sorted(base.rglob("history.csv"))
if not files:
    print("no history.csv under", base); sys.exit(2)
for fb in files:
    rel = fb.relative_to(base); fn = new / rel
    if not fn.exists():
        print(f"{rel}: MISSING in new"); bad += 1; continue
    A = list(csv.DictReader(open(fb))); B = list(csv.DictReader(open(fn)))
    if len(A) != len(B):
        print(f"{rel}: rows {len(A)} vs {len(B)}"); bad += 1
    worst, where = 0.0, ""
    for ra, rb in zip(A, B):
        for k, va in ra.items():
            if k.startswith("seconds"):
                continue
            vb = rb.get(k)
            if vb is None:
                worst, where = math.inf, f"column {k} missing"; continue
            try:
                a, b = float(va), float(vb)
            except ValueError:
                if va != vb:
                    worst, where = math.inf, f"{k} day {ra.get('day')}: {va!r} vs {vb!r}"
                continue
            if math.isnan(a) and math.isnan(b):
                continue
            d = abs(a - b)
            if d <= 1e-14:
                continue
            r = d / max(abs(a), 1e-300)
            if r > worst:
                worst, where = r, f"{k} day {ra.get('day')}: {a!r} vs {b!r}"
    flag = "OK " if worst <= rtol else "BAD"
    if worst > rtol:
        bad += 1
    print(f"{flag} {rel}: max rel diff {worst:.3e} {where}")
sys.exit(1 if bad else 0)
