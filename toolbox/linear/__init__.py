"""Loop transfer functions and the approach-phase model, derived from the CasADi model and laws.

Nothing here types a plant or a controller by hand:

* :mod:`toolbox.linear.plants`: the channel plants, from the Jacobians of the one model of
  :mod:`toolbox.model` (continuous, or of the very RK4 step the simulator takes);
* :mod:`toolbox.linear.controllers`: the controllers' channel gains and transfer functions,
  from the Jacobians of their CasADi laws (:mod:`toolbox.controllers`), and the loops
  ``L = C P``;
* :mod:`toolbox.linear.polynomials`: the polynomial algebra of ``1 + C P = 0`` over stacks;
* :mod:`toolbox.linear.approach`: the coupled approach phase in ``s = v/d``.

Examples
--------
>>> L = loop_tf(PParams(), "linear")
>>> [round(float(c), 6) for c in L.num[0][0]], [round(float(c), 6) for c in L.den[0][0]]
([4.0], [1.0, 5.1, 0.0])
"""

from __future__ import annotations

from toolbox.controllers.law import error_expressions
from toolbox.linear.approach import APPROACH_LAWS, ApproachModel, approach_gains, approach_model
from toolbox.linear.controllers import (
    LAWS,
    Realization,
    channel_gain_arrays,
    channel_gains,
    channel_realization,
    controller_tf,
    law_name,
    loop_tf,
    pid_polynomials,
)
from toolbox.linear.plants import (
    CHANNELS,
    Channel,
    channel_plant,
    channel_state_space,
    plant_polynomials,
)
from toolbox.linear.polynomials import closed_loop_polynomial, polymul
from toolbox.params import PParams

__all__ = [
    "APPROACH_LAWS",
    "CHANNELS",
    "LAWS",
    "ApproachModel",
    "Channel",
    "Realization",
    "approach_gains",
    "approach_model",
    "channel_gain_arrays",
    "channel_gains",
    "channel_plant",
    "channel_realization",
    "channel_state_space",
    "closed_loop_polynomial",
    "controller_tf",
    "error_expressions",
    "law_name",
    "loop_tf",
    "pid_polynomials",
    "plant_polynomials",
    "polymul",
]

_ = PParams  # the docstring example's parameter set
