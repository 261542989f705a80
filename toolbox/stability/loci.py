"""Root loci against parameters other than one loop gain: ``Kp_ang``, ``L_d`` and ``k_act``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from toolbox.linear import (
    CHANNELS,
    channel_gains,
    closed_loop_polynomial,
    pid_polynomials,
    plant_polynomials,
)
from toolbox.params import RobotParams
from toolbox.stability.approach import approach_equilibrium
from toolbox.stability.channels import pid_characteristic
from toolbox.stability.maps import K_ACT_RANGE, LABELS
from toolbox.stability.polynomials import polynomial_roots

__all__ = ["Locus", "parameter_loci"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Locus:
    """Closed-loop poles (or approach eigenvalues) as one parameter varies.

    Attributes
    ----------
    parameter, label : str
        The varied parameter and its axis label.
    values : ndarray, shape (m,)
        Its values.
    roots : ndarray of complex, shape (m, n)
        The poles / eigenvalues [1/s] for each value.
    name : str
        Which loop.
    default : float
        The parameter's default value.
    """

    parameter: str
    label: str
    values: Array
    roots: NDArray[np.complex128]
    name: str
    default: float

    @property
    def max_real_part(self) -> float:
        """Real part of the rightmost pole over the whole locus [1/s]."""
        return float(np.max(self.roots.real))

    @property
    def parameter_at_max(self) -> float:
        """The parameter value at which the rightmost pole lies furthest right."""
        return float(self.values[int(np.argmax(np.max(self.roots.real, axis=1)))])


def parameter_loci(n: int = 241) -> list[Locus]:
    """Root loci against parameters other than one loop gain: ``Kp_ang``, ``L_d``, ``k_act``.

    * ``Kp_ang`` in [0.5, 8]: the angular PID loop (continuous) and the P approach phase.
    * ``L_d`` in [0.1, 2]: the pure-pursuit (seed) approach phase.
    * ``k_act`` in [1, 20]: the linear and angular PID loops at default gains.

    Parameters
    ----------
    n : int
        Values of each parameter.

    Returns
    -------
    list of Locus
        One per (parameter, loop): the parameter's values and the closed-loop roots.

    Examples
    --------
    >>> [(l.parameter, l.roots.shape) for l in parameter_loci(n=3)][:2]
    [('kp_ang', (3, 3)), ('kp_ang', (3, 3))]
    """
    from toolbox.params import PIDParams, PParams, PurePursuitParams, gain_box

    pid, pp, p = PIDParams(), PurePursuitParams(), PParams()
    out = []
    kp_ang = np.linspace(*gain_box(PIDParams, "kp_ang")["kp_ang"], n)
    poly = pid_characteristic("angular", kp_ang, pid.ki_ang, pid.kd_ang)
    out.append(
        Locus(
            "kp_ang",
            LABELS["kp_ang"],
            kp_ang,
            polynomial_roots(poly),
            "PID angular loop",
            pid.kp_ang,
        )
    )
    res = approach_equilibrium("p", {"kp_lin": p.kp_lin, "kp_ang": kp_ang})
    out.append(
        Locus("kp_ang", LABELS["kp_ang"], kp_ang, res.eigenvalues, "P approach phase", p.kp_ang)
    )
    look = np.linspace(*gain_box(PurePursuitParams, "lookahead")["lookahead"], n)
    res = approach_equilibrium("pp_seed", {"lookahead": look, "kp": pp.kp})
    out.append(
        Locus(
            "lookahead",
            LABELS["lookahead"],
            look,
            res.eigenvalues,
            "pure pursuit (seed) approach phase",
            pp.lookahead,
        )
    )
    k = np.linspace(*K_ACT_RANGE, n)
    robot = RobotParams()
    for ch in CHANNELS:
        num_p, den_p = plant_polynomials(ch, k, robot.beta_lin, robot.beta_ang)
        num_c, den_c = pid_polynomials(*channel_gains(pid, ch))
        poly = closed_loop_polynomial(num_c, den_c, num_p, den_p)
        out.append(
            Locus(
                "k_act", LABELS["k_act"], k, polynomial_roots(poly), f"PID {ch} loop", robot.k_act
            )
        )
    return out
