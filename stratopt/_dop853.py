"""SciPy's DOP853 integrator without importing the whole of ``scipy.integrate``.

``scipy/integrate/__init__.py`` imports every integrator SciPy has: quadrature (and with it
``scipy.special``), the boundary-value solver (``scipy.optimize``, ``scipy.sparse.linalg``,
``scipy.linalg``), ODEPACK, LSODA and more, about 0.3 s of every command's start on a 2-core
machine, of which the re-simulation needs one class. Its Runge-Kutta solvers live in the
subpackage ``scipy/integrate/_ivp``, whose modules ``rk``, ``base``, ``common`` and
``dop853_coefficients`` import one another relatively and otherwise need only NumPy and
``scipy.sparse``. This module loads those four files as the modules of a package of its own,
:data:`ALIAS` (a module object whose ``__path__`` is the ``_ivp`` directory), so that neither
``scipy/integrate/__init__.py`` nor ``_ivp/__init__.py`` runs. The classes are SciPy's own code,
read from SciPy's files: the same steps and the same floating-point operations as
``scipy.integrate.DOP853`` (the tests compare the two bit for bit).

Should a SciPy release move these modules, the public ``scipy.integrate`` is imported instead
(the same classes, only the import is slower); :data:`LOADED_FROM` says which happened.

Exports ``DOP853``, ``DenseOutput`` and ``select_initial_step``.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types
from pathlib import Path

ALIAS = "stratopt._scipy_ivp"
"""Name of the package the ``_ivp`` modules are loaded into."""
MODULES = ("base", "common", "dop853_coefficients", "rk")
"""The ``_ivp`` modules DOP853 needs (``rk`` imports the other three)."""


def _load_alias() -> types.ModuleType | None:
    """``rk`` of ``scipy/integrate/_ivp`` loaded under :data:`ALIAS`, or None if SciPy's
    layout differs (a file missing)."""
    if f"{ALIAS}.rk" in sys.modules:
        return sys.modules[f"{ALIAS}.rk"]
    spec = importlib.util.find_spec("scipy")
    if spec is None or spec.origin is None:
        return None
    directory = Path(spec.origin).parent / "integrate" / "_ivp"
    if not all((directory / f"{name}.py").is_file() for name in MODULES):
        return None
    package = types.ModuleType(ALIAS, "SciPy's scipy/integrate/_ivp modules, see stratopt._dop853")
    package.__path__ = [str(directory)]
    package.__package__ = ALIAS
    sys.modules[ALIAS] = package
    try:
        return importlib.import_module(f"{ALIAS}.rk")
    except ImportError:
        for name in [ALIAS, *(f"{ALIAS}.{m}" for m in MODULES)]:
            sys.modules.pop(name, None)
        return None


_rk = _load_alias()
if _rk is not None:
    DOP853 = _rk.DOP853
    DenseOutput = sys.modules[f"{ALIAS}.base"].DenseOutput
    select_initial_step = sys.modules[f"{ALIAS}.common"].select_initial_step
    LOADED_FROM = "scipy/integrate/_ivp (without scipy.integrate)"
else:  # pragma: no cover - a SciPy layout this module does not know
    from scipy.integrate import DOP853, DenseOutput
    from scipy.integrate._ivp.common import select_initial_step

    LOADED_FROM = "scipy.integrate"

__all__ = ["DOP853", "LOADED_FROM", "DenseOutput", "select_initial_step"]
