"""The coupled approach phase: equilibria of the scaled model ``z = (s, α, ω)``, ``s = v/d``.

Near the goal the heading loop must beat the closing rate ``s``; :func:`approach_equilibrium`
finds the approach rate ``s*`` of a near-goal law over arrays of gains and classifies its
stability, and :func:`approach_indicator` turns the verdict into an indicator of a gain box.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.linear import approach_model
from toolbox.model import Model
from toolbox.params import RobotParams
from toolbox.stability.fraction import Indicator
from toolbox.stability.polynomials import hurwitz_stable

__all__ = ["AT_GOAL", "ApproachResult", "approach_equilibrium", "approach_indicator"]

Array = NDArray[np.float64]


#: Distance at which laws that depend on ``d`` in the scaled coordinates are evaluated when
#: asked for the limit at the goal [m]; the scaled model is smooth in ``d``, so this is
#: ``d → 0`` to rounding (the test checks it against a distance a hundred times smaller).
AT_GOAL = 1e-9


@dataclass(frozen=True)
class ApproachResult:
    """Approach equilibria ``(s*, 0, 0)`` of the scaled model and their stability.

    Attributes
    ----------
    law : str
        The approach law (:data:`toolbox.linear.APPROACH_LAWS`).
    exists : ndarray of bool, shape (...)
        Whether a real approach rate exists: ``ṡ = c2 s² + c1 s + c0 = 0`` has a real root
        ``s* > 0``. None when the distance loop is underdamped: the robot overshoots the goal.
    s : ndarray, shape (...)
        The approach rate ``s* = v/d`` [1/s]: the smaller root, the slow mode that a generic
        approach follows (0 where none exists).
    eigenvalues : ndarray of complex, shape (..., 3)
        Of the Jacobian at the equilibrium [1/s] (0 where none exists).
    stable : ndarray of bool, shape (...)
        Equilibrium exists and all eigenvalues have negative real parts (Routh-Hurwitz on the
        Jacobian's characteristic polynomial).
    jacobian : ndarray, shape (..., 3, 3)
        ``∂(ṡ, α̇, ω̇)/∂(s, α, ω)`` at the equilibrium.
    """

    law: str
    exists: NDArray[np.bool_]
    s: Array
    eigenvalues: NDArray[np.complex128]
    stable: NDArray[np.bool_]
    jacobian: Array

    @property
    def unstable(self) -> NDArray[np.bool_]:
        """An equilibrium exists but is unstable (the heading loop loses to the closing rate)."""
        return np.asarray(self.exists & ~self.stable)


def _mapped(fun: Any, args: Sequence[Array]) -> Array:
    """Evaluate a CasADi function on columns: every arg is (k_i, N); returns (rows, cols·N)."""
    n = args[0].shape[1]
    return np.asarray(fun.map(n)(*args))


def approach_equilibrium(
    law: str,
    gains: Mapping[str, ArrayLike],
    robot: RobotParams | None = None,
    distance: float | None = None,
    *,
    parameters: ArrayLike | None = None,
    model: Model | None = None,
) -> ApproachResult:
    """Find the approach equilibrium of a near-goal law over arrays of gains, and classify it.

    In ``s = v/d`` the closed loop near the goal is ``ż = F(z)``, ``z = (s, α, ω)``. With the
    heading aligned (``α = ω = 0``), ``ṡ`` is quadratic in ``s``; its coefficients are read off
    the CasADi model at ``s = 0, 1, 2`` (and checked at ``s = 3``). For P control it is
    ``s² - (k + β) s + k Kp_lin``, so an equilibrium exists iff ``(k + β)² >= 4 k Kp_lin``.

    Parameters
    ----------
    law : {"p", "pp_seed", "pp_curvature", "sm_drive"}
        The approach law.
    gains : mapping of str to array_like
        The law's gains by name (``approach_model(law).gain_names``), broadcast together.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    distance : float, optional
        Distance to the goal [m] at which to evaluate laws whose scaled model depends on it
        (pure pursuit with curvature steering); the limit at the goal when omitted. The other
        laws do not depend on it.
    parameters : array_like, shape (..., 3), optional
        Model parameters ``[k_act, β_lin, β_ang]`` per point, broadcast with the gains (for
        robustness maps); ``robot``'s when omitted.
    model : Model, optional
        The robot's dynamics (a user's model of the same state and input layout, affine in
        ``v`` so that ``ṡ`` stays quadratic in ``s``); :func:`toolbox.model.build_model`
        when omitted.

    Returns
    -------
    ApproachResult
        Per point: whether an equilibrium ``s*`` exists, its value, the eigenvalues of
        the Jacobian there and the verdict (stable when every real part is negative).

    Examples
    --------
    >>> r = approach_equilibrium("sm_drive", {"k_drive_lin": 0.8, "k_drive_ang": 1.0})
    >>> bool(r.exists), round(float(r.s), 4), np.sort(r.eigenvalues.real).round(4)
    (True, 0.9681, array([-4.1167, -3.1639, -0.0153]))
    """
    scaled = approach_model(law, model)
    names = scaled.gain_names
    missing = [n for n in names if n not in gains]
    extra = [n for n in gains if n not in names]
    if missing or extra:
        raise ValueError(
            f"gains for law {law!r} must be exactly {', '.join(names)}; "
            f"got {', '.join(gains) or 'none'}"
        )
    robot = robot or RobotParams()
    pm = np.asarray(robot.model_parameters if parameters is None else parameters, dtype=float)
    if pm.shape[-1:] != (3,) or not np.all(np.isfinite(pm)) or np.any(pm[..., 0] <= 0):
        raise ValueError(
            "parameters must be finite [k_act, beta_lin, beta_ang] rows with k_act > 0, "
            f"got shape {pm.shape}"
        )
    arrays = np.broadcast_arrays(
        *(np.asarray(gains[n], dtype=float) for n in names), pm[..., 0], pm[..., 1], pm[..., 2]
    )
    pcols = arrays[-3:]
    arrays = arrays[:-3]
    for n, a in zip(names, arrays, strict=True):
        if not np.all(np.isfinite(a) & (a > 0)):
            bad = a[~(np.isfinite(a) & (a > 0))].reshape(-1)[0]
            raise ValueError(f"gains[{n!r}] must be finite and > 0, got {float(bad)!r}")
    shape = arrays[0].shape
    g = np.stack([a.reshape(-1) for a in arrays])
    n = g.shape[1]
    if distance is None:
        d_eval = AT_GOAL
    else:
        if not (math.isfinite(distance) and distance > 0):
            raise ValueError(f"distance must be finite and > 0 [m], got {distance!r}")
        d_eval = float(distance)
    p = np.stack([c.reshape(-1) for c in pcols])
    d = np.full((1, n), d_eval)
    # ṡ at α = ω = 0 for s = 0, 1, 2, 3: a quadratic in s (the model is affine in v).
    f = []
    for s_val in (0.0, 1.0, 2.0, 3.0):
        z = np.zeros((3, n))
        z[0] = s_val
        out = _mapped(scaled.rhs, [z, g, p, d])
        if s_val == 0.0 and not np.allclose(out[1:], 0.0, atol=1e-12):
            raise ValueError(f"law {law!r}: α = ω = 0 is not an equilibrium of the heading")
        f.append(out[0])
    c0 = f[0]
    c2 = 0.5 * (f[2] - 2.0 * f[1] + f[0])
    c1 = f[1] - f[0] - c2
    resid = f[3] - (9.0 * c2 + 3.0 * c1 + c0)
    if not np.allclose(resid, 0.0, atol=1e-9 * (1.0 + np.max(np.abs(f[3])))):
        raise ValueError(f"law {law!r}: ṡ is not quadratic in s at α = 0")
    disc = c1**2 - 4.0 * c2 * c0
    exists = (disc >= 0.0) & (c0 * c2 > 0) & (c1 * c2 < 0)
    root = np.sqrt(np.where(exists, disc, 0.0))
    # The smaller positive root, in the form without cancellation: 2 c0 / (-c1 + √disc).
    s_star = np.where(exists, 2.0 * c0 / np.where(exists, -c1 + root, 1.0), 0.0)
    z = np.zeros((3, n))
    z[0] = s_star
    jac = _mapped(scaled.jacobian, [z, g, p, d]).reshape(3, n, 3).transpose(1, 0, 2)
    jac = np.where(exists[:, None, None], jac, 0.0)
    tr = np.trace(jac, axis1=1, axis2=2)
    minors = (
        jac[:, 0, 0] * jac[:, 1, 1]
        - jac[:, 0, 1] * jac[:, 1, 0]
        + jac[:, 0, 0] * jac[:, 2, 2]
        - jac[:, 0, 2] * jac[:, 2, 0]
        + jac[:, 1, 1] * jac[:, 2, 2]
        - jac[:, 1, 2] * jac[:, 2, 1]
    )
    det = np.linalg.det(jac)
    charpoly = np.stack([np.ones(n), -tr, minors, -det], axis=1)
    stable = exists & hurwitz_stable(charpoly)
    eig = np.linalg.eigvals(jac)
    return ApproachResult(
        law=law,
        exists=exists.reshape(shape),
        s=s_star.reshape(shape),
        eigenvalues=eig.reshape(*shape, 3).astype(complex),
        stable=stable.reshape(shape),
        jacobian=jac.reshape(*shape, 3, 3),
    )


def approach_indicator(
    law: str,
    which: str = "unstable",
    robot: RobotParams | None = None,
    distance: float | None = None,
) -> Indicator:
    """Where a law has no approach equilibrium, or an unstable one, as an indicator.

    Parameters
    ----------
    law : {"p", "pp_seed", "pp_curvature", "sm_drive"}
        The approach law; the indicator reads its gains (``approach_model(law).gain_names``)
        from the points it is given.
    which : {"no_equilibrium", "unstable"}
        ``"no_equilibrium"``: no real approach rate exists (the distance loop is underdamped).
        ``"unstable"``: one exists but is unstable (:attr:`ApproachResult.unstable`).
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    distance : float, optional
        Distance to the goal [m] (see :func:`approach_equilibrium`); at the goal when omitted.

    Returns
    -------
    callable
        ``indicator({gain: array}) -> bool array`` for
        :func:`~toolbox.stability.fraction.box_fraction`.

    Examples
    --------
    >>> none = approach_indicator("p", "no_equilibrium")  # none iff (k + β)² < 4 k Kp_lin
    >>> none({"kp_lin": np.array([1.0, 2.0]), "kp_ang": np.array([4.0, 4.0])})
    array([False,  True])
    """
    approach_model(law)  # an unknown law fails here, not inside box_fraction
    if which not in ("no_equilibrium", "unstable"):
        raise ValueError(f"which must be 'no_equilibrium' or 'unstable', got {which!r}")

    def indicator(p: dict[str, Array]) -> NDArray[np.bool_]:
        res = approach_equilibrium(law, p, robot, distance)
        return ~res.exists if which == "no_equilibrium" else res.unstable

    return indicator
