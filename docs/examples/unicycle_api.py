"""The unicycle from Python: load a run once, plan three goals, check each plan, save one.

Run from anywhere: ``python docs/examples/unicycle_api.py [OUTPUT_DIR]`` (default: a new temporary
directory). The narration is in docs/python_api.md.
"""

import sys
import tempfile
from pathlib import Path

import stratopt

ROOT = Path(__file__).resolve().parents[2]  # the repository: configs/ and problems/

# 1. Load the run config (problem, start, options) and build the planner once: the system, its Lie
#    brackets, the Lafferriere-Sussmann planner and the compiled flows.
run = stratopt.load_run(ROOT / "configs" / "unicycle.yaml")
planner = stratopt.Planner(run)
print(f"states {planner.state_names}, inputs {planner.input_names}")

# 2. Plan goal after goal from the same start; nothing is rebuilt. A goal is a full state
#    (x, y, th) or a mapping of the states that change.
goals = [[0.0, 1.0, 0.0], [0.5, 0.5, 0.3], {"y": -0.5}]
for goal in goals:
    plan = planner.plan(goal)
    # 3. Like scipy's OptimizeResult: status, message and the error at every goal.
    print(
        f"goal {goal}: {plan.status}, errors {plan.errors.tolist()}, "
        f"{len(plan.segments)} segments, {plan.wall_time:.2f} s"
    )
    # 4. The independent check: DOP853 re-simulation of the segments with the problem's dynamics.
    check = plan.simulate()
    print(f"  re-simulation gap {check.gap:.2e}, hybrid violations {len(check.violations)}")

# 5. Save the last plan: the files `stratopt solve` writes (plan.json, trajectory.csv, figures,
#    report), atomically.
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="unicycle_api_"))
print(f"wrote {plan.save(out / 'unicycle')}")
