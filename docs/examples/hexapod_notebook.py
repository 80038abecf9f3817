# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # The hexapod of the paper, step by step
#
# A narrated example in the jupytext "percent" format: run it as a script
# (`python docs/examples/hexapod_notebook.py [OUTPUT_DIR]`), open it cell by cell in an editor
# that knows `# %%` cells, or turn it into a notebook with `jupytext --to notebook
# docs/examples/hexapod_notebook.py`. The tests run it (tests/test_docs_notebook.py).
#
# We plan the hexapod of Bikfalvi et al., section 4: the body `(x, y, th)`, the leg angles
# `(phi1, phi2)` and the heights `(h1, h2)` of the two tripods; a tripod moves the body only
# while it is on the ground (`h = 0`). The planner works on the bottom stratum, both tripods
# down, with the Lie bracket `[X_1, X_2]` for the sideways motion, and turns the word it finds
# into a gait.

# %%
import sys
import tempfile
from pathlib import Path

import numpy as np

import stratopt

ROOT = Path(__file__).resolve().parents[2]  # the repository: configs/ and problems/
OUT = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="hexapod_"))

# %% [markdown]
# ## 1. Load the run and build the planner once
#
# `load_run` reads `configs/hexapod_constant.yaml` (its problem is `problems/hexapod.yaml`);
# `Planner` builds the symbolic brackets, the LS planner and the compiled flows, from the disk
# cache after the first time.

# %%
planner = stratopt.Planner(stratopt.load_run(ROOT / "configs" / "hexapod_constant.yaml"))
print(planner)
print("states:", planner.state_names, "inputs:", planner.input_names)

# %% [markdown]
# ## 2. Plan the run's own waypoints
#
# Twelve described points, each at its prescribed time. Read `status` and the errors
# `|x(t_k) - x*_k|` before using the plan, as with SciPy's `OptimizeResult`.

# %%
plan = planner.plan()
print(plan)
print(f"status {plan.status}: max error {plan.max_error:.2e} over {len(plan.errors)} waypoints")
assert plan.success, plan.message

# %% [markdown]
# ## 3. The plan as a function of time
#
# `plan.at(t)` gives the state and the inputs at any time, for one time or an array of them:
# the state comes from the independent re-simulation of the segments (SciPy DOP853 at
# rtol = 1e-12), the inputs from the segment in force.

# %%
t = np.linspace(0.0, plan.planned_duration, 7)
state = plan.at(t)
for tk, xk, sk, st in zip(state.t, state.x, state.segment, state.stratum, strict=True):
    body = ", ".join(f"{n} = {v:+.3f}" for n, v in zip(plan.state_names[:3], xk[:3], strict=True))
    print(f"t = {tk:6.3f} s  segment {sk:3d} on {st:3s}  {body}")

# %% [markdown]
# At the end of the plan the state is the last waypoint reached, within the planner's
# tolerance:

# %%
end = plan.at(plan.planned_duration).x
print("end state:", np.round(end, 6), "goal:", plan.goals[-1])
assert np.linalg.norm(end - plan.goals[-1]) < 1e-6

# %% [markdown]
# ## 4. Segments: index and slice
#
# `plan[i]` is one segment with its times and start state, `plan[a:b]` several. The first eight
# segments: both tripods push (`S12`), then tripod 2 is lifted (`S1`), swings back and is
# lowered, then tripod 1 (`S2`): a step of the gait.

# %%
for piece in (plan[i] for i in range(8)):
    seg = piece.segment
    print(
        f"{piece.start:2d} {seg.stratum:4s} {seg.label:9s} t = [{piece.t0:.3f}, {piece.t1:.3f}] "
        f"u = {np.round(seg.u, 3)}"
    )
first_step = plan[0:8]
print(first_step, f"lasts {first_step.duration:.3f} s")

# %% [markdown]
# ## 5. Check the plan independently
#
# `simulate()` integrates the segments again with the problem's own dynamics (not the planner's
# compiled flows) and checks the hybrid conditions: every contact on its level set, switches
# only between adjacent strata.

# %%
check = plan.simulate()
print(f"re-simulation gap {check.gap:.2e}, violations {check.violations}, ok {check.ok}")
assert check.ok

# %% [markdown]
# ## 6. Figures
#
# The `plot_*` methods return matplotlib `Figure` objects: in a notebook they display
# themselves; here they are saved.

# %%
OUT.mkdir(parents=True, exist_ok=True)
for name, fig in {
    "path": plan.plot_path(("x", "y")),
    "inputs": plan.plot_inputs(),
    "states": plan.plot_states(),
    "strata": plan.plot_strata(),
    "errors": plan.plot_errors(),
}.items():
    fig.savefig(OUT / f"{name}.png")
    print("wrote", OUT / f"{name}.png")

# %% [markdown]
# ## 7. The report
#
# `save` writes what `stratopt solve` writes; `report.html` shows the model's equations
# typeset, the brackets as vector fields, the formal ODE, and interactive figures (zoom, hover).

# %%
plan.save(OUT / "run", outputs="report", force=True)
print("report:", OUT / "run" / "report.html")
