"""Nonlinear validation: the linear prediction against batches of nonlinear runs.

:func:`validate` simulates a controller at many gain points in one batch, compares each run's
class with :func:`~toolbox.stability.prediction.predict`, and explains every disagreement
(:data:`EXPLANATIONS`); :func:`validation_summary` tallies several controllers' validations.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.controllers import analysed_law
from toolbox.params import RobotParams
from toolbox.stability.prediction import Prediction, predict, sample_gain_points
from toolbox.stability.runs import RunClasses, _run_classes, validation_params

__all__ = [
    "COUNTERFACTUAL",
    "EXPLANATIONS",
    "Validation",
    "validate",
    "validation_summary",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Validation:
    """Nonlinear validation of one controller over its gain box.

    Attributes
    ----------
    controller : str
        Which controller.
    points : dict of str to ndarray
        The gain points.
    near_boundary : ndarray of bool
        Points chosen near a predicted boundary.
    prediction : Prediction
        The linear expectation.
    runs : RunClasses
        The nonlinear outcome.
    explanation : ndarray of str
        Why a disagreeing point disagrees (empty where the two agree).
    seconds : float
        Wall time of the batch simulation [s] (not part of the numbers).
    """

    controller: str
    points: dict[str, Array]
    near_boundary: NDArray[np.bool_]
    prediction: Prediction
    runs: RunClasses
    explanation: NDArray[np.str_]
    seconds: float = 0.0

    @property
    def agree(self) -> NDArray[np.bool_]:
        """Prediction and nonlinear class coincide."""
        return np.asarray(self.prediction.cls == self.runs.cls)

    @property
    def agreement(self) -> float:
        """Share of points where they coincide."""
        return float(np.mean(self.agree))

    def summary(self) -> dict[str, Any]:
        """Tallies of this validation, for a report.

        Returns
        -------
        dict
            ``points``; ``near_boundary`` (how many were chosen near a predicted boundary);
            ``agreement``; ``reached_goal_tolerance`` (share of runs that came within the goal
            tolerance at some time); ``predicted_vs_observed`` (``"predicted->observed"`` to
            count, sorted) and ``explanations`` (explanation of the disagreements to count,
            sorted).
        """
        pairs = Counter(zip(self.prediction.cls.tolist(), self.runs.cls.tolist(), strict=True))
        why = Counter(self.explanation[~self.agree].tolist())
        return {
            "reached_goal_tolerance": float(np.mean(self.runs.reached)),
            "points": int(self.agree.size),
            "near_boundary": int(np.sum(self.near_boundary)),
            "agreement": self.agreement,
            "predicted_vs_observed": {f"{p}->{o}": n for (p, o), n in sorted(pairs.items())},
            "explanations": dict(sorted(why.items())),
        }


#: Explanations of disagreements: key -> text. The first four are established by re-running
#: the disagreeing points with one nonlinearity removed; the others by the evidence named.
EXPLANATIONS = {
    "saturation": "the command clamps (v_max on the speed, ω_max on the turn rate): without "
    "them the run behaves as predicted",
    "initial_heading": "the large initial heading error (60°, outside the small-angle "
    "linearisation): started facing the goal the run behaves as predicted",
    "saturation_and_initial_heading": "the clamps and the initial heading error together: "
    "only without both does the run behave as predicted",
    "anti_windup": "the anti-windup clamp of the integral: without it the run behaves as predicted",
    "anti_windup_limit": "the integral sat on its anti-windup limit for part of the run, so "
    "the residual speed at the goal and the overshoot stay smaller than the unclamped linear "
    "loop's",
    "unsigned_integral": "the PID integrates the distance d >= 0, which never changes sign: "
    "the integral only grows (up to the anti-windup limit) and leaves a speed Ki ∫d dt > 0 at "
    "the goal, so the robot cannot stop there and circles it; the linear channel's signed error "
    "would unwind it",
    "u_turn": "the predicted overshoot happens, but where the linear loop would reverse, the "
    "robot only drives forward (v = Kp d >= 0): it must turn around, and the turn ends in an "
    "orbit or a spiral around the goal",
    "saturated_arrival": "the speed clamp makes the robot arrive at v_max instead of "
    "decelerating from rest as the linear step response does, so it passes the goal where the "
    "linear loop would not",
    "heading_spiral": "the heading error grows near the goal, as predicted (at least twice "
    "its value at 0.5 m), but settles at a finite offset (the coupling v sin(α)/d saturates "
    "in α), so the robot spirals into the goal instead of circling it",
    "slow_heading_instability": "the heading loop loses to the closing rate, as predicted, "
    "but the heading error grows so slowly from its small value on arrival that the robot "
    "is at the goal before it matters",
    "returned_after_heading_loss": "the heading loop loses at the goal, as predicted, and "
    "throws the robot past it, but the robot came back and stayed within 5 cm over the final "
    "10 s of the run",
    "small_overshoot": "the overshoot lies within half a tolerance of the 5 cm that separates "
    "converged from overshooting",
    "unexplained": "none of the above re-runs or rules explains it",
}


#: Explanations established by re-running the points with that nonlinearity removed.
COUNTERFACTUAL = ("saturation", "initial_heading", "saturation_and_initial_heading", "anti_windup")


def validate(
    controller: str,
    *,
    n_spread: int = 128,
    n_boundary: int = 128,
    seed: int = 0,
    robot: RobotParams | None = None,
    t_max: float = 90.0,
    tolerance: float | None = None,
) -> Validation:
    """Simulate a controller at many gain points in one batch and compare with the prediction.

    Every point runs the full nonlinear loop of :func:`toolbox.simulate.simulate` (clamps,
    anti-windup, the controllers' own code) from :func:`standard_scenario`; the simulator's
    goal tolerance is 1 µm and its stall detection off so that nothing ends a run early, and
    the classes use SPEC's goal tolerance (5 cm) as the distance that counts.

    Each disagreement is explained by re-running the disagreeing points, again in one batch
    each, with one nonlinearity removed: without the command clamps, started facing the goal,
    both, and (PID) without the anti-windup clamp; the first re-run whose class matches the
    prediction names the cause. What no re-run explains is checked against the rules of
    :data:`EXPLANATIONS` on its diagnostics, and otherwise reported as unexplained.

    Parameters
    ----------
    controller : {"p", "pid", "pp_seed", "pp_curvature", "sm"}
        Which controller.
    n_spread, n_boundary : int
        Points spread over the box and near predicted boundaries (powers of two keep the
        Sobol sequence balanced). The state machine's prediction is the same everywhere, so
        all its points are spread.
    seed : int
        Seed of the point generator.
    robot : RobotParams, optional
        Robot; SPEC defaults when omitted.
    t_max : float
        Length of each run [s].
    tolerance : float, optional
        Distance that counts [m]; SPEC's goal tolerance when omitted.

    Returns
    -------
    Validation
        The points, the prediction, the nonlinear classes, and the explanation of every
        disagreement.

    Examples
    --------
    >>> v = validate("sm", n_spread=4, n_boundary=4, t_max=20.0)
    >>> v.agree.size, v.agreement
    (8, 1.0)
    """
    import dataclasses
    import time

    robot = robot or RobotParams()
    eps = robot.goal_tolerance if tolerance is None else float(tolerance)
    rng = np.random.default_rng(seed)
    law = analysed_law(controller)
    if not law.cls.validation_boundary:  # a prediction that cannot vary: no boundary
        n_spread, n_boundary = n_spread + n_boundary, 0
    points, near = sample_gain_points(controller, n_spread, n_boundary, rng, robot=robot)
    pred = predict(controller, points, robot=robot, tolerance=eps)
    params = validation_params(controller, points)
    t0 = time.perf_counter()
    runs = _run_classes(controller, params, robot, t_max=t_max, tolerance=eps)
    explanation = np.full(pred.cls.size, "", dtype="<U32")
    todo = np.flatnonzero(pred.cls != runs.cls)
    free = dataclasses.replace(robot, v_max=1e3, omega_max=1e3)
    trials: list[tuple[str, RobotParams, bool, bool]] = [
        ("saturation", free, False, False),
        ("initial_heading", robot, True, False),
        ("saturation_and_initial_heading", free, True, False),
    ]
    # A law with an integrator and its anti-windup limit.
    windup = any(f.name == "integral_limit" for f in dataclasses.fields(law.cls.params_type))  # type: ignore[arg-type]
    if windup:
        trials.append(("anti_windup", robot, False, True))
    for key, trial_robot, aligned, no_windup in trials:
        if todo.size == 0:
            break
        sub = [params[i] for i in todo]
        if no_windup:
            sub = [dataclasses.replace(p, integral_limit=1e9) for p in sub]
        again = _run_classes(
            controller, sub, trial_robot, t_max=t_max, tolerance=eps, aligned=aligned
        )
        hit = again.cls == pred.cls[todo]
        explanation[todo[hit]] = key
        todo = todo[~hit]
    for i in todo:
        p, o = pred.cls[i], runs.cls[i]
        # Passed the goal at all (1 mm is far above the simulator's 1 µm goal tolerance).
        passed = runs.passed_m[i] > 1e-3
        if windup and o == "oscillating" and runs.final_integral[i] > 0:
            explanation[i] = "unsigned_integral"
        elif p == "overshooting" and o == "converged" and runs.integral_clamped[i] > 0.05:
            explanation[i] = "anti_windup_limit"
        elif p == "overshooting" and o in ("oscillating", "diverged") and passed:
            explanation[i] = "u_turn"
        elif p == "converged" and o != "converged" and passed and runs.saturated_v[i] > 0.02:
            explanation[i] = "saturated_arrival"
        elif p == "oscillating" and o == "converged":
            grew = runs.near_goal_heading_rad[i] > max(2.0 * runs.arrival_heading_rad[i], 0.1)
            explanation[i] = "heading_spiral" if grew else "slow_heading_instability"
        elif p == "oscillating" and o == "overshooting":
            explanation[i] = "returned_after_heading_loss"
        elif {p, o} <= {"converged", "overshooting"} and (
            abs(pred.linear_overshoot_m[i] - eps) < 0.5 * eps
            or abs(runs.passed_m[i] - eps) < 0.5 * eps
        ):
            explanation[i] = "small_overshoot"
        else:
            explanation[i] = "unexplained"
    seconds = time.perf_counter() - t0
    return Validation(controller, points, near, pred, runs, explanation, seconds)


def validation_summary(validations: Mapping[str, Validation]) -> dict[str, Any]:
    """Tallies of several controllers' validations, in total and per controller.

    Parameters
    ----------
    validations : mapping of str to Validation
        By controller name, in the order the summary lists them.

    Returns
    -------
    dict
        ``points``, ``agreement`` (share of all points), ``disagreements``, ``unexplained``
        (disagreements no re-run or rule explains), ``predicted_converged`` and
        ``predicted_converged_confirmed`` (of those, how many the nonlinear runs confirm),
        and ``per_controller``, each controller's :meth:`Validation.summary`.

    Examples
    --------
    >>> s = validation_summary({"sm": validate("sm", n_spread=4, n_boundary=4, t_max=20.0)})
    >>> s["points"], s["agreement"], s["per_controller"]["sm"]["predicted_vs_observed"]
    (8, 1.0, {'converged->converged': 8})
    """
    if not validations:
        raise ValueError("validations must not be empty")
    per: dict[str, Any] = {}
    total = agree = unexplained = 0
    for c, v in validations.items():
        per[c] = v.summary()
        total += v.agree.size
        agree += int(np.sum(v.agree))
        unexplained += per[c]["explanations"].get("unexplained", 0)
    vals = validations.values()
    conv_pred = sum(int(np.sum(v.prediction.cls == "converged")) for v in vals)
    conv_ok = sum(int(np.sum((v.prediction.cls == "converged") & v.agree)) for v in vals)
    return {
        "predicted_converged": conv_pred,
        "predicted_converged_confirmed": conv_ok,
        "points": total,
        "agreement": agree / total,
        "disagreements": total - agree,
        "unexplained": unexplained,
        "per_controller": per,
    }
