"""Compare relocation plans written now against the committed ``results/<name>/plan.json``.

Usage: ``python tools/compare_relocation_plans.py OUT_DIR name [name ...] [--solve]
[--reference DIR]`` where ``OUT_DIR/<name>/plan.json`` was written by ``stratopt solve
configs/<name>.yaml -o OUT_DIR/<name>`` (with ``--solve`` the script runs
:func:`stratopt.relocation.run_relocation` itself); the reference is ``DIR/<name>/plan.json``
(default ``results``). Wall-clock times (``info.refine``/``info.retiming`` keys ending in
``_time`` or named ``times``) are not compared.

Compared: the stratum sequence and labels of the segments, the decisions (step, kind, finger,
stratum, segment end, message), the bottom-stratum sequence, the status, and the numbers (segment
durations and inputs, x0, waypoint states, reached states, decision data) to ``TOLERANCE``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

TOLERANCE = 1e-12
"""Largest accepted absolute difference of a number."""


NOTES: set[str] = set()
"""Representation changes (keys added, removed or renamed), reported apart from the plan."""
RENAMED = {
    "face": "surface",
    "min_relocation_clearance": "min_transfer_clearance",
    "final_faces": "final_assignment",
}
"""Keys renamed by the one driver / one check (old name: new name)."""


def _wall_clock(path: str) -> bool:
    leaf = path.rsplit(".", 1)[-1]
    return leaf.endswith("_time") or ".times" in path or leaf in ("seconds", "wall_clock")


def _renamed(d: dict) -> dict:
    return {RENAMED.get(k, k): v for k, v in d.items()}


def _generic(path: str) -> str:
    import re

    return re.sub(r"\[\d+\]", "[*]", path)


def _numbers(a, b, path: str, out: list[tuple[str, float]]) -> list[str]:
    """Walk two JSON values; collect number differences in ``out``, return structural ones."""
    if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None or isinstance(a, str):
        return [] if a == b else [f"{path}: {a!r} != {b!r}"]
    if isinstance(a, int | float) and isinstance(b, int | float):
        if not _wall_clock(path):
            out.append((path, abs(float(a) - float(b))))
        return []
    if isinstance(a, dict) and isinstance(b, dict):
        a, b = _renamed(a), _renamed(b)
        if set(a) != set(b):
            NOTES.add(
                f"{_generic(path)}: keys only new {sorted(set(a) - set(b))}, only old "
                f"{sorted(set(b) - set(a))}"
            )
        bad = []
        for k in sorted(set(a) & set(b)):
            bad += _numbers(a[k], b[k], f"{path}.{k}", out)
        return bad
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        bad = []
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            bad += _numbers(x, y, f"{path}[{i}]", out)
        return bad
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


def compare(new: dict, old: dict) -> tuple[list[str], float, str]:
    """Structural differences, the largest number difference and where it is."""
    bad: list[str] = []
    strata_new = [s["stratum"] for s in new["segments"]]
    strata_old = [s["stratum"] for s in old["segments"]]
    if strata_new != strata_old:
        bad.append(f"stratum sequence differs ({len(strata_new)} vs {len(strata_old)} segments)")
    if [s["label"] for s in new["segments"]] != [s["label"] for s in old["segments"]]:
        bad.append("segment labels differ")
    dn, do = new["info"]["decisions"], old["info"]["decisions"]
    keys = ("step", "kind", "finger", "stratum", "segment_end", "message")
    if [[d[k] for k in keys] for d in dn] != [[d[k] for k in keys] for d in do]:
        bad.append(f"decisions differ ({len(dn)} vs {len(do)})")
        for i, (a, b) in enumerate(zip(dn, do, strict=False)):
            if [a[k] for k in keys] != [b[k] for k in keys]:
                bad.append(f"  first at {i}: {[a[k] for k in keys]} vs {[b[k] for k in keys]}")
                break
    for k in ("status", "message"):
        if new[k] != old[k]:
            bad.append(f"{k}: {new[k]!r} != {old[k]!r}")
    if new["info"].get("bottom_sequence") != old["info"].get("bottom_sequence"):
        bad.append("bottom sequence differs")
    diffs: list[tuple[str, float]] = []
    for k in ("segments", "x0", "waypoints", "reached"):
        bad += _numbers(new[k], old[k], k, diffs)
    bad += _numbers(new["info"], old["info"], "info", diffs)
    worst = max(diffs, key=lambda d: d[1], default=("", 0.0))
    return bad, worst[1], worst[0]


def main(argv: list[str]) -> int:
    solve = "--solve" in argv
    args = [a for a in argv if a != "--solve"]
    reference = Path("results")
    if "--reference" in args:
        i = args.index("--reference")
        reference = Path(args[i + 1])
        del args[i : i + 2]
    out_dir, names = Path(args[0]), args[1:]
    failed = 0
    for name in names:
        target = out_dir / name
        if solve:
            from stratopt.relocation import run_relocation

            run_relocation(Path("configs") / f"{name}.yaml", target)
        new = json.loads((target / "plan.json").read_text())
        old = json.loads((reference / name / "plan.json").read_text())
        bad, worst, where = compare(new, old)
        # the timing and refinement summaries hold wall-clock times
        numeric_ok = worst <= TOLERANCE
        print(
            f"{name}: {len(new['segments'])} segments, {len(new['info']['decisions'])} decisions; "
            f"structure {'same' if not bad else 'DIFFERENT'}; largest number difference "
            f"{worst:.3e} at {where or '-'} ({'<=' if numeric_ok else '>'} {TOLERANCE:g})"
        )
        for b in bad[:8]:
            print("   ", b)
        for n in sorted(NOTES):
            print("    representation:", n)
        NOTES.clear()
        failed += bool(bad) or not numeric_ok
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
