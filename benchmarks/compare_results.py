"""Compare freshly solved plans with the committed ones, number by number.

Run ``python benchmarks/compare_results.py FRESH_RESULTS_DIR [--tolerance 1e-12]`` after e.g.
``cd /tmp/x && python -m stratopt solve /path/to/configs/*.yaml --outputs plan -q --force``: for
every ``FRESH/<name>/plan.json`` with a committed ``results/<name>/plan.json``, the largest
absolute difference of the numbers in the two documents (walked together; wall-clock fields
``*_time`` and paths skipped), and the keys whose strings or structure differ. A number that
differs by more than the tolerance is listed with its path.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SKIPPED = {"problem"}
"""Keys whose values name files (relative paths differ between directories)."""


def walk(a, b, path: str, out: dict) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key in SKIPPED or key.endswith("_time"):
                continue
            if key not in a or key not in b:
                out["structure"].append(f"{path}.{key}")
                continue
            walk(a[key], b[key], f"{path}.{key}", out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out["structure"].append(f"{path} (length {len(a)} != {len(b)})")
            return
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            walk(x, y, f"{path}[{i}]", out)
    elif (
        isinstance(a, bool)
        or isinstance(b, bool)
        or not (isinstance(a, (int, float)) and isinstance(b, (int, float)))
    ):
        if a != b:
            out["strings"].append(f"{path}: {str(a)[:80]!r} != {str(b)[:80]!r}")
    else:
        if math.isnan(a) and math.isnan(b):
            return
        d = abs(float(a) - float(b))
        if d > out["max"]:
            out["max"], out["where"] = d, path
        if d > out["tolerance"]:
            out["numbers"].append(f"{path}: {a!r} != {b!r}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("fresh", type=Path)
    parser.add_argument("--tolerance", type=float, default=1e-12)
    args = parser.parse_args(argv)
    worst = 0
    for f in sorted(args.fresh.glob("*/plan.json")):
        committed = ROOT / "results" / f.parent.name / "plan.json"
        if not committed.exists():
            continue
        out = {
            "max": 0.0,
            "where": "",
            "numbers": [],
            "strings": [],
            "structure": [],
            "tolerance": args.tolerance,
        }
        walk(json.loads(committed.read_text()), json.loads(f.read_text()), "", out)
        status = "same" if not (out["numbers"] or out["strings"] or out["structure"]) else "DIFFERS"
        print(f"{f.parent.name}: {status}; max |difference| {out['max']:.3g} at {out['where']}")
        for kind in ("numbers", "strings", "structure"):
            for line in out[kind][:5]:
                print(f"    {kind}: {line}")
            if len(out[kind]) > 5:
                print(f"    {kind}: ... {len(out[kind]) - 5} more")
        worst += status != "same"
    return 1 if worst else 0


if __name__ == "__main__":
    sys.exit(main())
