"""The relocation kit: the jobs of the section-5 algorithm written once for every model.

A model's hooks (:class:`~stratopt.manipulation.driver.RelocationSteps`) keep their geometry and
the few decisions that truly differ; the jobs they share are here, one concept per module:

* :mod:`~stratopt.manipulation.kit.motion`: the palm step (plan, refuse, check the limits, run,
  decide), the straight motion of free tips, guarded runs and the contact event;
* :mod:`~stratopt.manipulation.kit.sensing`: the line fitted to sensed contacts (minimum baseline,
  the normal's uncertainty), the crossing of two lines, bisection brackets;
* :mod:`~stratopt.manipulation.kit.strategies`: step 5's strategies tried in order, each failure
  recorded (obstacle routes, collision strategies).

Each function reads the driver through the hooks object it is given (``steps.drv``, ``steps.x``,
``steps._run``, ``steps._decide``) and the model through the small protocols named in its
signature; none imports a model.
"""
