"""The closed-form classifiers checked against eigenvalues on random gain points.

Routh-Hurwitz and Schur-Cohn-Jury (:func:`~toolbox.stability.channels.pid_stable`) against the
sign of the slowest mode from companion-matrix eigenvalues
(:func:`~toolbox.stability.channels.pid_measure`), and the approach classifier (Routh-Hurwitz on
the Jacobian) against the Jacobian's eigenvalues.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.linear import CHANNELS, Channel, channel_gain_arrays
from toolbox.linear.closed_loop import tick_poles
from toolbox.params import DT, PIDParams, PParams, PurePursuitParams, RobotParams, gain_box
from toolbox.stability.approach import approach_equilibrium
from toolbox.stability.channels import pid_characteristic, pid_measure, pid_stable

__all__ = ["classifier_crosscheck", "tick_map_crosscheck"]


def classifier_crosscheck(
    rng: np.random.Generator, n: int = 20000, dt: float = DT, *, robot: RobotParams | None = None
) -> dict[str, Any]:
    """Closed-form classifiers against batched eigenvalues on random points of the gain boxes.

    For each PID channel, ``n`` points uniform in SPEC's box (a tenth of them on the reduced
    loop ``Ki = 0``), continuous and at ``dt``: :func:`pid_stable` against
    ``pid_measure < 0``. For P and pure pursuit (seed), ``n`` points uniform in their boxes:
    :attr:`ApproachResult.stable` against an equilibrium with all eigenvalues in the left
    half-plane.

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws the points (in the order of the keys below).
    n : int
        Points per check.
    dt : float
        Sample time of the discrete checks [s].
    robot : RobotParams, optional
        The plant's robot; SPEC's when omitted.

    Returns
    -------
    dict
        ``{"linear_pid_continuous", "linear_pid_discrete", "angular_pid_continuous",
        "angular_pid_discrete", "approach_p", "approach_pp_seed"}``, each
        ``{"points", "disagreements", "unstable_points"}``.

    Examples
    --------
    >>> out = classifier_crosscheck(np.random.default_rng(0), n=200)
    >>> sum(c["disagreements"] for c in out.values()), out["approach_p"]["points"]
    (0, 200)
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    out: dict[str, Any] = {}
    box = gain_box(PIDParams)
    channels: tuple[tuple[Channel, str], ...] = (("linear", "lin"), ("angular", "ang"))
    for channel, suffix in channels:
        names = [f"kp_{suffix}", f"ki_{suffix}", f"kd_{suffix}"]
        g = [rng.uniform(*box[k], n) for k in names]
        g[1][: n // 10] = 0.0  # a tenth of the points on the reduced loop Ki = 0
        for h in (None, dt):
            domain = "continuous" if h is None else "discrete"
            verdict = pid_stable(channel, *g, dt=h, robot=robot)
            measure = pid_measure(channel, *g, dt=h, robot=robot)
            out[f"{channel}_pid_{domain}"] = {
                "points": n,
                "disagreements": int(np.sum(verdict != (measure < 0))),
                "unstable_points": int(np.sum(~verdict)),
            }
    # The approach classifier (Routh-Hurwitz on the Jacobian) against its eigenvalues.
    for law, params_type in (("p", PParams), ("pp_seed", PurePursuitParams)):
        b = gain_box(params_type)
        pts = {k: rng.uniform(*v, n) for k, v in b.items()}
        res = approach_equilibrium(law, pts, robot=robot)
        eig_stable = res.exists & (np.max(res.eigenvalues.real, axis=-1) < 0)
        out[f"approach_{law}"] = {
            "points": n,
            "disagreements": int(np.sum(eig_stable != res.stable)),
            "unstable_points": int(np.sum(res.unstable)),
        }
    return out


def _pole_distance(a: NDArray[np.complex128], b: NDArray[np.complex128]) -> float:
    """Largest distance from a pole of either set to the nearest pole of the other."""
    if a.size != b.size:
        return math.inf
    d = np.abs(a[:, None] - b[None, :])
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def tick_map_crosscheck(
    rng: np.random.Generator, n: int = 200, dt: float = DT, *, robot: RobotParams | None = None
) -> dict[str, dict[str, float]]:
    """The closed-loop poles two ways: the one-tick map's Jacobian and ``1 + C(z) P(z) = 0``.

    The transfer-function analysis reads ``C`` off the law's Jacobians and ``P`` off the RK4
    step's, and closes the loop on paper; :func:`toolbox.linear.closed_loop.tick_poles`
    differentiates the simulator's own fused tick. For ``n`` random points of each box (a
    tenth of the PID's with ``Ki = 0``), the largest distance between the two sets of poles.

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws the points.
    n : int
        Points per loop.
    dt : float
        Tick [s].
    robot : RobotParams, optional
        The plant's robot, in both the tick and the characteristic polynomial; SPEC's when
        omitted.

    Returns
    -------
    dict
        ``{loop: {"points": n, "max_pole_distance": float}}`` for the PID's two channels, P's
        two, pure pursuit's (seed) angular channel and the state machine's TURN.

    Examples
    --------
    >>> out = tick_map_crosscheck(np.random.default_rng(0), n=5)
    >>> max(v["max_pole_distance"] for v in out.values()) < 1e-8
    True
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    loops: list[tuple[str, str, Channel, dict[str, Any], str | None]] = []
    pid_box = gain_box(PIDParams)
    for channel, suffix in zip(CHANNELS, ("lin", "ang"), strict=True):
        pts = {
            k: rng.uniform(*pid_box[k], n) for k in (f"kp_{suffix}", f"ki_{suffix}", f"kd_{suffix}")
        }
        pts[f"ki_{suffix}"][: n // 10] = 0.0
        loops.append((f"pid_{channel}", "pid", channel, pts, None))
    p_box = gain_box(PParams)
    for channel in CHANNELS:
        loops.append(
            (f"p_{channel}", "p", channel, {k: rng.uniform(*v, n) for k, v in p_box.items()}, None)
        )
    pp_box = gain_box(PurePursuitParams)
    loops.append(
        (
            "pp_seed_angular",
            "pp_seed",
            "angular",
            {k: rng.uniform(*v, n) for k, v in pp_box.items()},
            None,
        )
    )
    loops.append(("sm_turn_angular", "sm", "angular", {"k_turn": rng.uniform(0.5, 5.0, n)}, "turn"))
    out: dict[str, dict[str, float]] = {}
    for name, law, channel, pts, mode in loops:
        poles = tick_poles(law, pts, channel, dt=dt, mode=mode, robot=robot)
        kp, ki, kd = channel_gain_arrays(law, pts, channel, mode=mode, dt=dt)
        worst = 0.0
        for i, tick in enumerate(poles):
            poly = pid_characteristic(
                channel, kp[i], ki[i], kd[i], dt=dt, integral=ki[i] != 0.0, robot=robot
            )
            coeffs = np.trim_zeros(np.asarray(poly, dtype=float), "f")
            # Kd = 0 leaves a root at z = 0 of the z(z - 1) form that the map does not carry.
            roots = np.roots(coeffs)
            if kd[i] == 0.0:
                roots = roots[np.abs(roots) > 1e-12] if roots.size > tick.size else roots
            worst = max(worst, _pole_distance(tick, roots.astype(complex)))
        out[name] = {"points": n, "max_pole_distance": worst}
    return out
