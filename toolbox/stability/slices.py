"""Slices through the defaults: a PID channel's slowest mode along each of its gains."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from toolbox.linear import Channel
from toolbox.params import DT, RobotParams
from toolbox.stability.channels import pid_measure
from toolbox.stability.maps import LABELS

__all__ = ["Slice", "pid_slices"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Slice:
    """A stability measure along one gain with the others at their defaults.

    Attributes
    ----------
    name, label : str
        The gain and its axis label.
    values : ndarray
        Gain values.
    continuous, discrete : ndarray
        Spectral abscissa [1/s] of the continuous and the discrete (as implemented) loop.
    default : float
        The SPEC default of the gain.
    channel : str
        The loop.
    """

    name: str
    label: str
    values: Array
    continuous: Array
    discrete: Array
    default: float
    channel: str

    def at_default(self) -> tuple[float, float]:
        """The continuous and the discrete measure at the default gain [1/s], interpolated.

        Returns
        -------
        continuous, discrete : float
            The slowest mode's ``Re λ`` at the default [1/s].
        """
        return (
            float(np.interp(self.default, self.values, self.continuous)),
            float(np.interp(self.default, self.values, self.discrete)),
        )


def pid_slices(
    channel: Channel, *, dt: float = DT, n: int = 401, robot: RobotParams | None = None
) -> list[Slice]:
    """Slices of a PID channel's stability measure along each gain, through the defaults.

    Parameters
    ----------
    channel : {"linear", "angular"}
        Which loop.
    dt : float
        Sample time of the discrete measure [s].
    n : int
        Values along each gain's SPEC range.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.

    Returns
    -------
    list of Slice
        One per gain (``Kp``, ``Ki``, ``Kd``), continuous and discrete.

    Examples
    --------
    >>> [s.name for s in pid_slices("angular", n=5)]
    ['kp_ang', 'ki_ang', 'kd_ang']
    """
    from toolbox.params import PIDParams, gain_box

    defaults = PIDParams()
    suffix = "lin" if channel == "linear" else "ang"
    names = [f"kp_{suffix}", f"ki_{suffix}", f"kd_{suffix}"]
    box = gain_box(PIDParams, *names)
    out = []
    for name in names:
        values = np.linspace(*box[name], n)
        g = [np.full(n, getattr(defaults, k)) for k in names]
        g[names.index(name)] = values
        out.append(
            Slice(
                name,
                LABELS[name],
                values,
                pid_measure(channel, *g, robot=robot),
                pid_measure(channel, *g, dt=dt, robot=robot),
                getattr(defaults, name),
                channel,
            )
        )
    return out
