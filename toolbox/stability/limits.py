"""Where a loop's verdict changes along one parameter, located by bisection.

:func:`bisect_flag` halves a bracket until it is below the spacing of doubles. On it rest the
integral gain at which a PID channel loses stability (:func:`integral_gain_limit`), the gain
above which an approach equilibrium no longer exists (:func:`approach_limit`), and the distance
inside which pure pursuit's curvature steering loses the heading (:func:`critical_distance`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

from toolbox.linear import Channel, approach_gains
from toolbox.params import PurePursuitParams, RobotParams
from toolbox.stability.approach import approach_equilibrium
from toolbox.stability.channels import pid_stable

__all__ = ["approach_limit", "bisect_flag", "critical_distance", "integral_gain_limit"]


def bisect_flag(flag: Callable[[float], bool], lo: float, hi: float, *, steps: int = 60) -> float:
    """The point in ``[lo, hi]`` where ``flag`` changes from True (at ``lo``) to False (at ``hi``).

    Parameters
    ----------
    flag : callable
        ``flag(x) -> bool``: True at ``lo``, False at ``hi``, changing once in between.
    lo, hi : float
        The bracket, finite, ``lo < hi``.
    steps : int
        Halvings of the bracket; 60 bring any bracket below the spacing of doubles.

    Returns
    -------
    float
        The midpoint of the last bracket.

    Raises
    ------
    ValueError
        When the bracket is not finite with ``lo < hi``, ``steps`` is not a positive integer,
        or ``flag`` is not True at ``lo`` and False at ``hi``.

    Examples
    --------
    >>> round(bisect_flag(lambda x: x * x < 2.0, 0.0, 2.0), 12)  # √2
    1.414213562373
    """
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"lo and hi must be finite with lo < hi, got {lo!r}, {hi!r}")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    at_lo, at_hi = bool(flag(lo)), bool(flag(hi))
    if not at_lo or at_hi:
        raise ValueError(
            f"flag must be True at lo = {lo!r} and False at hi = {hi!r}, got {at_lo} and {at_hi}"
        )
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if flag(mid):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def integral_gain_limit(
    channel: Channel,
    kp: float,
    kd: float = 0.0,
    *,
    dt: float | None = None,
    robot: RobotParams | None = None,
    ki_range: tuple[float, float] = (1e-9, 1.0),
) -> float:
    """The integral gain at which a PID channel's loop loses stability, ``Kp`` and ``Kd`` fixed.

    For the continuous linear channel Routh-Hurwitz gives the bound in closed form,
    ``Ki < Kp (k + β + k Kd)``; this reads it off the classifier (:func:`pid_stable`), so it
    holds for the discrete loop as implemented too.

    Parameters
    ----------
    channel : {"linear", "angular"}
        Which loop.
    kp, kd : float
        The proportional [1/s] and derivative [-] gains.
    dt : float, optional
        Sample time [s]; continuous when omitted.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    ki_range : tuple of float
        Bracket [1/s²]: stable at its low end, unstable at its high end (SPEC's range of Ki).

    Returns
    -------
    float
        The critical ``Ki`` [1/s²].

    Examples
    --------
    >>> round(integral_gain_limit("linear", 0.1), 9)  # Kp (k + β) = 0.1 · 5.1
    0.51
    """
    return bisect_flag(
        lambda ki: bool(pid_stable(channel, kp, ki, kd, dt=dt, robot=robot)), *ki_range
    )


def approach_limit(
    law: str,
    gain: str,
    fixed: Mapping[str, float],
    lo: float,
    hi: float,
    *,
    robot: RobotParams | None = None,
) -> float:
    """The value of one gain above which a law has no approach equilibrium, the others fixed.

    Parameters
    ----------
    law : {"p", "pp_seed", "pp_curvature", "sm_drive"}
        The approach law.
    gain : str
        The gain varied (one of ``approach_model(law).gain_names``, usually the speed gain).
    fixed : mapping of str to float
        The law's other gains.
    lo, hi : float
        Bracket: an equilibrium exists at ``lo`` and not at ``hi``.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.

    Returns
    -------
    float
        The gain's limit, bisected to rounding.

    Examples
    --------
    >>> round(approach_limit("p", "kp_lin", {"kp_ang": 4.0}, 0.1, 5.0), 9)  # (k + β)² / (4 k)
    1.3005
    """
    return bisect_flag(
        lambda g: bool(approach_equilibrium(law, {**fixed, gain: g}, robot).exists), lo, hi
    )


def critical_distance(
    params: PurePursuitParams, robot: RobotParams | None = None, *, lo: float = 1e-6
) -> float:
    """The distance to the goal below which pure pursuit's approach equilibrium is unstable [m].

    With curvature steering the heading gain ``Kp d / L_d`` vanishes at the goal, so near it
    the heading loop loses to the closing rate. Searched between ``lo`` and ``L_d`` (inside
    the look-ahead distance, where the near-goal law holds); ``L_d`` itself when the
    equilibrium is already unstable there.

    Parameters
    ----------
    params : PurePursuitParams
        Gains and steering.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    lo : float
        Smallest distance searched [m].

    Returns
    -------
    float
        The critical distance [m].

    Raises
    ------
    ValueError
        When the equilibrium is not unstable even at ``lo`` (seed steering, whose heading gain
        does not depend on the distance, or a law without approach equilibrium).

    Examples
    --------
    >>> round(critical_distance(PurePursuitParams(steering="curvature")), 4)
    0.2664
    """
    if not isinstance(params, PurePursuitParams):
        raise ValueError(f"params must be PurePursuitParams, got {type(params).__name__}")
    law, gains = approach_gains(params)
    g = dict(zip(("lookahead", "kp"), gains, strict=True))
    hi = params.lookahead
    if approach_equilibrium(law, g, robot, distance=hi).unstable:
        return hi

    def unstable(d: float) -> bool:
        return bool(approach_equilibrium(law, g, robot, distance=d).unstable)

    if not unstable(lo):
        raise ValueError(
            f"the approach equilibrium of {law} is not unstable at d = {lo!r} m: no critical "
            "distance"
        )
    return bisect_flag(unstable, lo, hi)
