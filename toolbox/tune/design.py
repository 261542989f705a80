"""Frequency-domain design of one channel: P, PI or PID gains for a crossover and a margin.

The plant is the model's own channel plant (:func:`toolbox.linear.channel_plant`, continuous or
the RK4 step at ``dt``), or any SISO plant a caller hands over; the controller is the PID of
SPEC (9) as the code runs it (:func:`toolbox.linear.pid_polynomials`: the ideal PID in
continuous time, forward-Euler integral and backward difference at ``dt``). Its frequency
response is linear in the gains, ``C = Kp C_p + Ki C_i + Kd C_d`` with the responses of unit
gains read from those polynomials, so the two real conditions of a crossover ``ω_c`` with phase
margin ``φ``,

    C(jω_c) P(jω_c) = e^{j(φ - π)},

are two linear equations in the gains:

* P: one gain, so ``ω_c`` and ``φ`` cannot both be asked (``Kp = 1/|P(jω_c)|`` gives the
  margin it gives);
* PI: ``Kp`` and ``Ki`` solve them;
* PID: ``Ki = r ω_c Kp`` places the integral's corner ``integral_ratio`` (``r``, default 0.1)
  below the crossover, and ``Kp``, ``Kd`` solve them.

The margins achieved are python-control's, through
:func:`toolbox.stability.margins_control` (which handles python-control's spurious
low-frequency phase crossovers of discrete loops with integrators), and the closed loop's poles
are checked. With no crossover given the design finds the fastest crossover whose design meets
the margins (and the gain bounds, where given) by a scan and a bisection.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import control
import numpy as np
from numpy.typing import NDArray

from toolbox.linear import Channel, channel_plant, pid_polynomials
from toolbox.model import Model
from toolbox.params import DT, ControllerParams, RobotParams, check_dt
from toolbox.stability.margins import Margins, margins_control

__all__ = [
    "FORMS",
    "ChannelDesign",
    "DesignError",
    "design_channel",
    "design_loop",
    "design_params",
    "pid_tf",
]

Form = Literal["p", "pi", "pid"]
#: The forms of channel law a design may choose: proportional, PI, PID.
FORMS: tuple[Form, ...] = ("p", "pi", "pid")
#: Tolerances of a design on its own targets: the achieved phase margin [deg] and the relative
#: crossover error. A solution of the two equations meets both to rounding; a design that
#: misses them has a second crossover, which the margins then report.
_PM_TOL_DEG = 1.0
_WC_RTOL = 0.02
#: Frequencies of the scan for the fastest crossover.
_SCAN_POINTS = 97
#: Bisections of the edge of the feasible crossovers (a grid step of 12 % to 1e-9).
_BISECTIONS = 30


class DesignError(ValueError):
    """A target the form cannot meet; the message says the best that can.

    Parameters
    ----------
    message : str
        What was asked, why it cannot be met, and the best that can.
    best_crossover_rad_s : float
        The fastest crossover that meets the margins [rad/s], NaN when none does.

    Attributes
    ----------
    best_crossover_rad_s : float
        The fastest crossover whose design meets the margins (NaN when none in the search).
    """

    def __init__(self, message: str, best_crossover_rad_s: float = math.nan) -> None:
        super().__init__(message)
        self.best_crossover_rad_s = best_crossover_rad_s


@dataclass(frozen=True)
class ChannelDesign:
    """A channel's designed gains and the margins python-control finds for them.

    Attributes
    ----------
    form : {"p", "pi", "pid"}
        The law's form.
    kp, ki, kd : float
        Gains in PID form [1/s], [1/s²], [-] for the distance channel (per radian for the
        heading channel).
    crossover_target_rad_s : float
        The crossover the gains were solved for [rad/s].
    phase_margin_target_deg : float
        The phase margin asked for [deg] (for a P law at a given crossover: the one it has).
    margins : Margins
        Achieved, by python-control (:func:`toolbox.stability.margins_control`).
    closed_loop_poles : ndarray of complex
        Poles of ``L / (1 + L)``.
    controller : control.TransferFunction
        ``C(s)`` or ``C(z)`` as the code runs it.
    loop : control.TransferFunction
        ``L = C P``.
    fastest : bool
        Whether the crossover was searched for (the fastest that meets the margins).
    """

    form: Form
    kp: float
    ki: float
    kd: float
    crossover_target_rad_s: float
    phase_margin_target_deg: float
    margins: Margins
    closed_loop_poles: NDArray[np.complex128]
    controller: control.TransferFunction
    loop: control.TransferFunction
    fastest: bool = False

    @property
    def gains(self) -> tuple[float, float, float]:
        """``(Kp, Ki, Kd)``."""
        return self.kp, self.ki, self.kd


def _strip_common_zero_roots(
    num: NDArray[np.float64], den: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cancel the roots at 0 common to ``num`` and ``den`` (trailing zeros of both)."""
    while num.size > 1 and den.size > 1 and num[-1] == 0.0 and den[-1] == 0.0:
        num, den = num[:-1], den[:-1]
    return num, den


def _lead_trim(c: NDArray[np.float64]) -> NDArray[np.float64]:
    i = 0
    while i < c.size - 1 and c[i] == 0.0:
        i += 1
    return c[i:]


def pid_tf(kp: float, ki: float, kd: float, dt: float | None = None) -> control.TransferFunction:
    """The PID (9) as the code runs it, a python-control system, with no cancelling pair.

    From :func:`toolbox.linear.pid_polynomials`; without ``Ki`` the integrator's pole is left
    out, and the roots at the origin that numerator and denominator share (the backward
    difference's ``z = 0`` when ``Kd = 0``) are cancelled exactly.

    Parameters
    ----------
    kp, ki, kd : float
        Gains.
    dt : float, optional
        Sample time [s]; the ideal continuous PID when omitted.

    Returns
    -------
    control.TransferFunction
        ``C(s)`` or ``C(z)``.

    Examples
    --------
    >>> c = pid_tf(2.0, 0.5, 0.0, dt=0.1)
    >>> [float(x) for x in c.num[0][0]], [float(x) for x in c.den[0][0]]
    ([2.0, -1.95], [1.0, -1.0])
    """
    integral = ki != 0.0
    num, den = pid_polynomials(kp, ki, kd, dt=dt, integral=integral)
    num, den = _lead_trim(np.asarray(num, float)), _lead_trim(np.asarray(den, float))
    num, den = _strip_common_zero_roots(num, den)
    if dt is None:
        return control.tf(num, den)
    return control.tf(num, den, check_dt(dt))


def _at(
    num: NDArray[np.float64], den: NDArray[np.float64], omega: float, dt: float | None
) -> complex:
    x = 1j * omega if dt is None else np.exp(1j * omega * dt)
    return complex(np.polyval(num, x) / np.polyval(den, x))


def _basis(omega: float, dt: float | None) -> tuple[complex, complex, complex]:
    """Responses of the unit gains ``(C_p, C_i, C_d)`` at ``ω``, from the implemented PID."""
    out = []
    for gains in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)):
        num, den = pid_polynomials(*gains, dt=dt, integral=True)
        out.append(_at(np.asarray(num), np.asarray(den), omega, dt))
    return out[0], out[1], out[2]


def _plant_at(plant: control.TransferFunction, omega: float) -> complex:
    dt = None if plant.isctime() else float(plant.dt)
    return _at(np.asarray(plant.num[0][0], float), np.asarray(plant.den[0][0], float), omega, dt)


def _solve(
    plant: control.TransferFunction,
    form: Form,
    omega: float,
    phase_margin: float,
    integral_ratio: float,
) -> tuple[float, float, float]:
    """Gains that put the crossover at ``ω`` with margin ``φ`` (P: the crossover only)."""
    dt = None if plant.isctime() else float(plant.dt)
    p = _plant_at(plant, omega)
    cp, ci, cd = _basis(omega, dt)
    if form == "p":
        return 1.0 / abs(p * cp), 0.0, 0.0
    target = np.exp(1j * math.radians(phase_margin - 180.0)) / p
    cols = (cp, ci) if form == "pi" else (cp + integral_ratio * omega * ci, cd)
    a = np.array([[c.real for c in cols], [c.imag for c in cols]])
    x = np.linalg.solve(a, np.array([target.real, target.imag]))
    if form == "pi":
        return float(x[0]), float(x[1]), 0.0
    return float(x[0]), float(integral_ratio * omega * x[0]), float(x[1])


def _stable(poles: NDArray[np.complex128], discrete: bool) -> bool:
    if discrete:
        return bool(np.all(np.abs(poles) < 1.0 - 1e-12))
    return bool(np.all(poles.real < -1e-12))


def _evaluate(
    plant: control.TransferFunction, gains: tuple[float, float, float]
) -> tuple[control.TransferFunction, control.TransferFunction, Margins, NDArray[np.complex128]]:
    """The controller, loop, python-control's margins and the closed-loop poles of gains."""
    dt = None if plant.isctime() else float(plant.dt)
    c = pid_tf(*gains, dt)
    loop = c * plant
    margins = margins_control(loop)
    poles = np.asarray(control.feedback(loop, 1).poles(), dtype=complex)
    return c, loop, margins, poles


def _out_of_bounds(
    gains: tuple[float, float, float], bounds: Mapping[str, tuple[float, float]]
) -> list[str]:
    out = []
    for name, value in zip(("kp", "ki", "kd"), gains, strict=True):
        lo, hi = bounds.get(name, (0.0, math.inf))
        if not (math.isfinite(value) and lo <= value <= hi):
            out.append(f"{name} = {value:.4g} outside [{lo:g}, {hi:g}]")
    return out


def _problems(
    margins: Margins,
    poles: NDArray[np.complex128],
    discrete: bool,
    omega: float,
    phase_margin: float,
    gain_margin_db: float,
    exact_pm: bool,
) -> list[str]:
    """Why a design at ``ω`` misses its margins (empty when it meets them)."""
    if not _stable(poles, discrete):
        return ["the closed loop is unstable"]
    out = []
    pm, wc = margins.phase_margin_deg, margins.crossover_rad_s
    if not (math.isfinite(wc) and abs(wc - omega) <= _WC_RTOL * omega):
        out.append(f"the loop crosses over at {wc:.4g} rad/s, not {omega:.4g}")
    if exact_pm and abs(pm - phase_margin) > _PM_TOL_DEG:
        out.append(f"phase margin {pm:.4g}° instead of {phase_margin:g}°")
    if not exact_pm and pm < phase_margin - 1e-9:
        out.append(f"phase margin {pm:.4g}° below {phase_margin:g}°")
    if margins.gain_margin_db < gain_margin_db:
        out.append(f"gain margin {margins.gain_margin_db:.3g} dB below {gain_margin_db:g} dB")
    return out


def _check_plant(plant: object) -> control.TransferFunction:
    if not isinstance(plant, control.TransferFunction) or plant.ninputs != 1 or plant.noutputs != 1:
        raise ValueError(
            f"plant must be a SISO control.TransferFunction, got {type(plant).__name__}"
        )
    return plant


def _search_range(
    plant: control.TransferFunction, omega_range: tuple[float, float] | None
) -> tuple[float, float]:
    if omega_range is not None:
        lo, hi = (float(w) for w in omega_range)
    else:
        lo, hi = 1e-2, 1e3
    if not plant.isctime():
        hi = min(hi, 0.95 * math.pi / float(plant.dt))  # below Nyquist, where L(z) is real
    if not (0 < lo < hi and math.isfinite(hi)):
        raise ValueError(
            f"omega_range must satisfy 0 < low < high < inf (and low below 0.95 of the Nyquist "
            f"frequency of a discrete plant), got {omega_range!r}"
        )
    return lo, hi


def design_loop(
    plant: control.TransferFunction,
    form: Form = "pid",
    *,
    crossover: float | None = None,
    phase_margin: float = 60.0,
    gain_margin_db: float = 6.0,
    integral_ratio: float = 0.1,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    omega_range: tuple[float, float] | None = None,
) -> ChannelDesign:
    """P, PI or PID gains for a SISO plant: a crossover and phase margin, or the fastest.

    Parameters
    ----------
    plant : control.TransferFunction
        SISO plant, continuous or discrete (a discrete plant's ``dt`` is the PID's).
    form : {"p", "pi", "pid"}
        The law's form.
    crossover : float, optional
        Target gain crossover ``ω_c`` [rad/s]. When omitted, the fastest crossover in
        ``omega_range`` whose design meets ``phase_margin``, ``gain_margin_db`` and ``bounds``.
    phase_margin : float
        Target phase margin [deg], 0-180 exclusive (60 by default). A P law has one gain: at a
        given crossover the margin is what it is, and it must be this within 1°; without a
        crossover it is a lower bound.
    gain_margin_db : float
        Least gain margin [dB] a design must have (6 by default).
    integral_ratio : float
        PID only: ``Ki = r ω_c Kp``, the integral's corner ``r`` times the crossover, > 0.
    bounds : mapping of str to (float, float), optional
        Allowed ``(low, high)`` of ``"kp"``, ``"ki"``, ``"kd"``; ``[0, ∞)`` each otherwise.
    omega_range : (float, float), optional
        Frequencies [rad/s] of the search for the fastest crossover; 0.01 to 1000 by default,
        capped at 0.95 of the Nyquist frequency of a discrete plant.

    Returns
    -------
    ChannelDesign
        Gains, their achieved margins (python-control) and closed-loop poles.

    Raises
    ------
    DesignError
        A ``ValueError`` where the target cannot be met; its message says why and what the
        fastest crossover meeting the margins is, or that none in the range does.
    ValueError
        On a bad argument.

    Examples
    --------
    A P law on ``1/(s(s+1))`` has ``PM = 90° - atan ω_c``: 60° at ``ω_c = tan 30°``.

    >>> d = design_loop(control.tf([1.0], [1.0, 1.0, 0.0]), "p", phase_margin=60.0)
    >>> round(d.margins.crossover_rad_s, 3), round(d.margins.phase_margin_deg, 1)
    (0.577, 60.0)
    """
    plant = _check_plant(plant)
    if form not in FORMS:
        raise ValueError(f"form must be one of {', '.join(map(repr, FORMS))}, got {form!r}")
    if not (isinstance(phase_margin, (int, float)) and 0.0 < phase_margin < 180.0):
        raise ValueError(f"phase_margin must be in (0, 180) [deg], got {phase_margin!r}")
    if not (isinstance(gain_margin_db, (int, float)) and not math.isnan(gain_margin_db)):
        raise ValueError(f"gain_margin_db must be a number [dB], got {gain_margin_db!r}")
    if not (isinstance(integral_ratio, (int, float)) and 0.0 < integral_ratio < math.inf):
        raise ValueError(f"integral_ratio must be finite and > 0, got {integral_ratio!r}")
    box = dict(bounds or {})
    unknown = [k for k in box if k not in ("kp", "ki", "kd")]
    if unknown:
        raise ValueError(f"bounds: unknown gain {unknown[0]!r}; allowed: 'kp', 'ki', 'kd'")
    discrete = not plant.isctime()
    lo, hi = _search_range(plant, omega_range)

    def attempt(omega: float, exact: bool) -> tuple[ChannelDesign | None, list[str]]:
        with np.errstate(all="ignore"):
            try:
                gains = _solve(plant, form, omega, phase_margin, integral_ratio)
            except np.linalg.LinAlgError:
                return None, [f"no gains solve the conditions at {omega:.4g} rad/s"]
            bad = _out_of_bounds(gains, box)
            if bad:  # cheap, before any margin is computed
                if form == "pi" and gains[1] < 0:
                    bad.append("the target needs phase lead: a PID law")
                if form == "pid" and gains[2] < 0:
                    bad.append("the target needs phase lag: a PI law, or a smaller integral_ratio")
                return None, bad
            c, loop, margins, poles = _evaluate(plant, gains)
        # A PI or PID law is solved for the margin, so it must have it (within 1°); a P law
        # searched for its fastest crossover has the margin its plant gives, at least φ.
        pm_exact = exact or form != "p"
        bad = _problems(margins, poles, discrete, omega, phase_margin, gain_margin_db, pm_exact)
        pm_target = margins.phase_margin_deg if (form == "p" and not exact) else phase_margin
        design = ChannelDesign(
            form, *gains, omega, pm_target, margins, poles, c, loop, fastest=not exact
        )
        return design, bad

    def fastest() -> ChannelDesign | None:
        # From the top down: the first grid point that meets everything, then its edge above.
        grid = np.geomspace(lo, hi, _SCAN_POINTS)
        met = (i for i in range(grid.size - 1, -1, -1) if not attempt(float(grid[i]), False)[1])
        top = next(met, None)
        if top is None:
            return None
        if top == grid.size - 1:
            return attempt(float(grid[top]), False)[0]
        a, b = float(grid[top]), float(grid[top + 1])
        for _ in range(_BISECTIONS):
            mid = math.sqrt(a * b)
            if attempt(mid, False)[1]:
                b = mid
            else:
                a = mid
        return attempt(a, False)[0]

    def best_text() -> tuple[str, float]:
        best = fastest()
        if best is None:
            return (
                f"no crossover in [{lo:.4g}, {hi:.4g}] rad/s meets PM {phase_margin:g}° and "
                f"GM {gain_margin_db:g} dB with a {form.upper()} law",
                math.nan,
            )
        w = best.margins.crossover_rad_s
        return (
            f"the fastest crossover that meets PM {phase_margin:g}° and GM {gain_margin_db:g} dB "
            f"with a {form.upper()} law is {w:.4g} rad/s (PM {best.margins.phase_margin_deg:.3g}°, "
            f"kp {best.kp:.4g}, ki {best.ki:.4g}, kd {best.kd:.4g})",
            w,
        )

    if crossover is None:
        best = fastest()
        if best is None:
            text, w = best_text()
            raise DesignError(text, w)
        return best
    if not (isinstance(crossover, (int, float)) and 0.0 < crossover < math.inf):
        raise ValueError(f"crossover must be finite and > 0 [rad/s], got {crossover!r}")
    if discrete and crossover >= math.pi / float(plant.dt):
        text, w = best_text()
        raise DesignError(
            f"crossover {crossover:g} rad/s is at or above the Nyquist frequency "
            f"{math.pi / float(plant.dt):.4g} rad/s; {text}",
            w,
        )
    design, bad = attempt(float(crossover), True)
    if bad or design is None:
        text, w = best_text()
        raise DesignError(
            f"a {form.upper()} law cannot put the crossover at {crossover:g} rad/s with PM "
            f"{phase_margin:g}° and GM >= {gain_margin_db:g} dB ({'; '.join(bad)}); {text}",
            w,
        )
    return design


def design_channel(
    channel: Channel,
    form: Form = "pid",
    *,
    crossover: float | None = None,
    phase_margin: float = 60.0,
    gain_margin_db: float = 6.0,
    dt: float | None = None,
    robot: RobotParams | None = None,
    model: Model | None = None,
    integral_ratio: float = 0.1,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    omega_range: tuple[float, float] | None = None,
) -> ChannelDesign:
    """Design one channel of the robot: :func:`design_loop` on the model's own plant.

    Parameters
    ----------
    channel : {"linear", "angular"}
        ``v_cmd`` → ``d`` or ``ω_cmd`` → ``α`` (:func:`toolbox.linear.channel_plant`).
    form : {"p", "pi", "pid"}
        The law's form.
    crossover : float, optional
        Target crossover [rad/s]; the fastest that meets the margins when omitted.
    phase_margin : float
        Target phase margin [deg] (60 by default).
    gain_margin_db : float
        Least gain margin [dB] (6 by default).
    dt : float, optional
        Sample time [s]: the discrete plant of the RK4 step and the PID as it runs; continuous
        when omitted.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    model : Model, optional
        The dynamics linearised; :func:`toolbox.model.build_model` when omitted.
    integral_ratio : float
        PID only: ``Ki = r ω_c Kp`` (0.1 by default), as for :func:`design_loop`.
    bounds : mapping of str to (float, float), optional
        Allowed ranges of ``"kp"``, ``"ki"``, ``"kd"``, as for :func:`design_loop`.
    omega_range : (float, float), optional
        Frequencies [rad/s] of the search for the fastest crossover, as for
        :func:`design_loop`.

    Returns
    -------
    ChannelDesign
        Gains and achieved margins.

    Raises
    ------
    DesignError
        Where the target cannot be met (the message gives the fastest crossover that can).

    Examples
    --------
    >>> d = design_channel("angular", "pi", crossover=2.0, dt=0.02)
    >>> round(d.margins.phase_margin_deg, 2), round(d.margins.crossover_rad_s, 4)
    (60.0, 2.0)
    """
    plant = channel_plant(channel, robot, dt, model=model)
    return design_loop(
        plant,
        form,
        crossover=crossover,
        phase_margin=phase_margin,
        gain_margin_db=gain_margin_db,
        integral_ratio=integral_ratio,
        bounds=bounds,
        omega_range=omega_range,
    )


#: The parameter-set fields of each channel's PID-form gains, per controller whose channels
#: are of PID form with gains that are fields (the mapping is checked against the law's own
#: Jacobians by :func:`design_params`, never assumed).
_CHANNEL_FIELDS: dict[str, dict[str, tuple[str | None, str | None, str | None]]] = {
    "p": {"linear": ("kp_lin", None, None), "angular": ("kp_ang", None, None)},
    "pid": {"linear": ("kp_lin", "ki_lin", "kd_lin"), "angular": ("kp_ang", "ki_ang", "kd_ang")},
}


def design_params(
    controller: str,
    crossover: Mapping[str, float | None] | None = None,
    *,
    form: Form | None = None,
    phase_margin: float = 60.0,
    gain_margin_db: float = 6.0,
    dt: float = DT,
    robot: RobotParams | None = None,
    integral_ratio: float = 0.1,
) -> tuple[ControllerParams, dict[str, ChannelDesign]]:
    """A controller's parameter set from a design of each channel, within its gain box.

    Each channel is designed on the model's discrete plant at ``dt`` (:func:`design_channel`)
    with the gain box of the controller's parameter class as bounds
    (:func:`toolbox.params.gain_box`); the gains are written into the parameter set, and the
    law's own PID-form gains, read off its CasADi Jacobians
    (:func:`toolbox.linear.channel_gains`), are checked to be the designed ones.

    Parameters
    ----------
    controller : {"p", "pid"}
        Registry name of a controller whose channel gains are fields.
    crossover : mapping of str to float or None, optional
        Target crossover per channel [rad/s] (``{"linear": 1.0, "angular": 3.0}``); a channel
        left out (or None) gets the fastest crossover that meets the margins in the box.
    form : {"p", "pi", "pid"}, optional
        The channels' form; ``"p"`` for the P controller, ``"pid"`` for the PID by default.
    phase_margin : float
        Target phase margin [deg] (60 by default).
    gain_margin_db : float
        Least gain margin [dB] (6 by default).
    dt : float
        Sample time [s] of the plant and the law (the simulator's tick by default).
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    integral_ratio : float
        PID only: ``Ki = r ω_c Kp``, as for :func:`design_loop`.

    Returns
    -------
    params : ControllerParams
        SPEC's defaults with the designed gains.
    designs : dict of str to ChannelDesign
        Per channel.

    Raises
    ------
    DesignError
        Where a channel's target cannot be met within the box.
    ValueError
        On a controller this design does not cover, or a form it cannot take.

    Examples
    --------
    >>> params, designs = design_params("pid", {"linear": 1.0, "angular": 2.0}, form="pi")
    >>> pm = designs["angular"].margins.phase_margin_deg
    >>> round(params.kp_ang, 4), params.kd_ang, round(pm, 1)
    (2.1786, 0.0, 60.0)
    """
    from toolbox.controllers import CONTROLLERS
    from toolbox.linear import channel_gains
    from toolbox.params import gain_box

    if controller not in _CHANNEL_FIELDS:
        raise ValueError(
            f"design_params: controller must be one of {', '.join(map(repr, _CHANNEL_FIELDS))} "
            f"(channel gains that are fields of their parameter set), got {controller!r}"
        )
    chosen: Form = form or ("p" if controller == "p" else "pid")
    if controller == "p" and chosen != "p":
        raise ValueError(f"design_params: the P controller takes form 'p' only, got {chosen!r}")
    targets = dict(crossover or {})
    unknown = [k for k in targets if k not in ("linear", "angular")]
    if unknown:
        raise ValueError(
            f"design_params: crossover has no channel {unknown[0]!r}; allowed: 'linear', 'angular'"
        )
    params_type = CONTROLLERS[controller][1]
    box = gain_box(params_type)
    values: dict[str, float] = {}
    designs: dict[str, ChannelDesign] = {}
    for ch, names in _CHANNEL_FIELDS[controller].items():
        bounds = {
            g: box[n] if n is not None else (0.0, 0.0)
            for g, n in zip(("kp", "ki", "kd"), names, strict=True)
        }
        d = design_channel(
            ch,  # type: ignore[arg-type]
            chosen,
            crossover=targets.get(ch),
            phase_margin=phase_margin,
            gain_margin_db=gain_margin_db,
            dt=dt,
            robot=robot,
            integral_ratio=integral_ratio,
            bounds=bounds,
        )
        designs[ch] = d
        for n, g in zip(names, d.gains, strict=True):
            if n is not None:
                values[n] = g
    params = params_type(**values)
    for ch, d in designs.items():
        read = channel_gains(params, ch)  # type: ignore[arg-type]
        if not np.allclose(read, d.gains, rtol=1e-12, atol=1e-15):
            raise ValueError(
                f"design_params: the law of {controller!r} reads gains {read} on the {ch} "
                f"channel, not the designed {d.gains}"
            )
    return params, designs
