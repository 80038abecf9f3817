"""The hexapod from Python: build the model once, replan five goals, time each plan.

Run from anywhere: ``python docs/examples/hexapod_api.py``. The narration is in
docs/python_api.md.
"""

import time
from pathlib import Path

import stratopt

ROOT = Path(__file__).resolve().parents[2]  # the repository: configs/ and problems/

# 1. Load the hexapod run (prescribed timing, one tripod always on the ground) and build the
#    planner once; this is the expensive part (symbolic brackets, compiled flows; cached on disk).
t0 = time.perf_counter()
planner = stratopt.Planner(stratopt.load_run(ROOT / "configs" / "hexapod_constant.yaml"))
print(
    f"model built in {time.perf_counter() - t0:.2f} s "
    f"(planning on stratum {planner.model.setup.bottom})"
)

# 2. Replan: five goals for the body (x, y; the orientation and the legs keep the start's), each
#    reached at t = 2 s. The timing mode is prescribed, so each goal needs its time.
goals = [(0.25, 0.23), (0.30, -0.10), (-0.20, 0.15), (0.10, 0.30), (0.35, 0.05)]
for x, y in goals:
    plan = planner.plan({"x": x, "y": y}, times=[2.0])
    check = plan.simulate()  # the independent DOP853 re-simulation, as `stratopt simulate`
    print(
        f"goal x={x:+.2f} y={y:+.2f}: {plan.status}, max error {plan.max_error:.2e}, "
        f"errors {[f'{e:.1e}' for e in plan.errors]}, re-simulation gap {check.gap:.1e}, "
        f"{len(plan.segments)} segments, wall time {plan.wall_time:.2f} s"
    )
