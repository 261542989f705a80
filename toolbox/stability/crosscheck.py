"""The closed-form classifiers checked against eigenvalues on random gain points.

Routh-Hurwitz and Schur-Cohn-Jury (:func:`~toolbox.stability.channels.pid_stable`) against the
sign of the slowest mode from companion-matrix eigenvalues
(:func:`~toolbox.stability.channels.pid_measure`), and the approach classifier (Routh-Hurwitz on
the Jacobian) against the Jacobian's eigenvalues.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from toolbox.linear import Channel
from toolbox.params import DT, PIDParams, PParams, PurePursuitParams, gain_box
from toolbox.stability.approach import approach_equilibrium
from toolbox.stability.channels import pid_measure, pid_stable

__all__ = ["classifier_crosscheck"]


def classifier_crosscheck(
    rng: np.random.Generator, n: int = 20000, dt: float = DT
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
            verdict = pid_stable(channel, *g, dt=h)
            measure = pid_measure(channel, *g, dt=h)
            out[f"{channel}_pid_{domain}"] = {
                "points": n,
                "disagreements": int(np.sum(verdict != (measure < 0))),
                "unstable_points": int(np.sum(~verdict)),
            }
    # The approach classifier (Routh-Hurwitz on the Jacobian) against its eigenvalues.
    for law, params_type in (("p", PParams), ("pp_seed", PurePursuitParams)):
        b = gain_box(params_type)
        pts = {k: rng.uniform(*v, n) for k, v in b.items()}
        res = approach_equilibrium(law, pts)
        eig_stable = res.exists & (np.max(res.eigenvalues.real, axis=-1) < 0)
        out[f"approach_{law}"] = {
            "points": n,
            "disagreements": int(np.sum(eig_stable != res.stable)),
            "unstable_points": int(np.sum(res.unstable)),
        }
    return out
