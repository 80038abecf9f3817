"""Parameter sweeps: many variants of one run config, on a process pool or a Dask cluster.

``run_sweep(path)`` loads a sweep file (:mod:`stratopt.sweep.spec`), skips the cases finished by an
earlier run, runs the others (:mod:`stratopt.sweep.case`) on a local process pool or on Dask
distributed (:mod:`stratopt.sweep.runner`) and writes one merged table
(:mod:`stratopt.sweep.table`). Every failing case is a row with its status and message.
"""

from stratopt.sweep.case import CaseRow
from stratopt.sweep.runner import SweepResult, execute_sweep, run_sweep
from stratopt.sweep.spec import SweepCase, SweepSpec, case_id_of, load_sweep, parse_parameter_path

__all__ = [
    "CaseRow",
    "SweepCase",
    "SweepResult",
    "SweepSpec",
    "case_id_of",
    "execute_sweep",
    "load_sweep",
    "parse_parameter_path",
    "run_sweep",
]
