"""The approach phase in the scaled coordinate ``s = v/d``, from the model and the laws.

Moving toward the goal, the heading channel gains the term ``v sin(α)/d``: that coupling is
the approach phase. Its vector field is the CasADi model driven by the controller's own CasADi
law (:mod:`toolbox.controllers`), rewritten by the chain rule in ``z = (s, α, ω)``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import casadi as ca

from toolbox.cache import cached
from toolbox.controllers import AnalysedLaw, analysed_law, analysed_laws
from toolbox.controllers.law import error_expressions
from toolbox.geometry import State
from toolbox.linear.controllers import law_name
from toolbox.model import PARAM_NAMES, Model, check_model, model_key
from toolbox.params import DT, ControllerParams, StateMachineParams

#: The parameter set of the example in :func:`approach_gains`.
_EXAMPLE = StateMachineParams

__all__ = ["APPROACH_LAWS", "ApproachModel", "approach_gains", "approach_model"]


def _approach_laws() -> dict[str, AnalysedLaw]:
    """Approach law name -> the analysed law that declares it, from the registry."""
    return {
        law.approach_name: law for law in analysed_laws().values() if law.approach_name is not None
    }


class _ApproachLaws(Mapping[str, tuple[str, tuple[float, ...], tuple[str, ...]]]):
    """Approach law -> (analysed law, its memory near the goal, the gains the analysis varies).

    Read from the registry on every access: what each controller class declares as its
    ``approach`` (:class:`toolbox.controllers.law.ApproachLaw`).
    """

    def __getitem__(self, name: str) -> tuple[str, tuple[float, ...], tuple[str, ...]]:
        law = _approach_laws()[name]
        assert law.approach is not None
        return law.name, law.approach.memory, law.approach.gains

    def __iter__(self) -> Iterator[str]:
        return iter(_approach_laws())

    def __len__(self) -> int:
        return len(_approach_laws())

    def __repr__(self) -> str:
        return repr(dict(self))


#: Near-goal laws of the coupled analysis: name -> (controller law of
#: :data:`~toolbox.linear.controllers.LAWS`, its memory near the goal, the gains that the
#: analysis varies), as each controller class declares them (``approach``). Pure pursuit is
#: inside ``L_d``; the state machine is in DRIVE (its field is the law itself, so beyond
#: ``|α| > tol`` it turns, as the robot would).
APPROACH_LAWS: Mapping[str, tuple[str, tuple[float, ...], tuple[str, ...]]] = _ApproachLaws()


def _approach_law(law: str) -> AnalysedLaw:
    """The analysed law declaring approach law ``law``, or a refusal that says what is missing."""
    laws = _approach_laws()
    if law in laws:
        return laws[law]
    try:
        analysed = analysed_law(law)
    except ValueError:
        analysed = None
    if analysed is not None:
        raise ValueError(
            f"controller {law!r} ({analysed.cls.__name__}) declares no approach law: the "
            "coupled approach analysis needs its class's `approach`, an "
            "toolbox.controllers.law.ApproachLaw naming the two gains it varies"
        )
    raise ValueError(f"law must be one of {', '.join(map(repr, laws))}, got {law!r}")


@dataclass(frozen=True)
class ApproachModel:
    """The closed loop near the goal in the scaled coordinates ``z = (s, α, ω)``, ``s = v/d``.

    Derived by the chain rule from the CasADi model: with ``d(x)`` and ``α(x)`` of (7)-(8),
    ``ḋ = ∇d · f``, ``α̇ = ∇α · f``, and ``ṡ = v̇/d - v ḋ/d²``, evaluated on the pose with
    distance ``d``, heading error ``α`` and speed ``v = s d``.

    Attributes
    ----------
    law : str
        Key of :data:`APPROACH_LAWS`.
    gain_names : tuple of str
        Names of the gains ``g`` the functions take, in order.
    rhs : casadi.Function
        ``(z[3], g, p[3], d) -> ż[3]``.
    jacobian : casadi.Function
        ``(z, g, p, d) -> ∂ż/∂z`` (3 × 3).
    """

    law: str
    gain_names: tuple[str, ...]
    rhs: ca.Function
    jacobian: ca.Function


def approach_model(law: str, model: Model | None = None) -> ApproachModel:
    """The scaled approach-phase dynamics of one controller, from the CasADi model.

    Parameters
    ----------
    law : {"p", "pp_seed", "pp_curvature", "sm_drive"}
        The controller near the goal (pure pursuit inside ``L_d``; the state machine in DRIVE).
    model : Model, optional
        The robot's dynamics (a user's model of the same state and input layout, affine in
        ``v`` so that ``ṡ`` stays quadratic in ``s``); :func:`toolbox.model.build_model`
        when omitted.

    Returns
    -------
    ApproachModel
        The right-hand side ``ż = F(z)`` in ``z = (s, α, ω)``, its Jacobian, the gains' names.

    Examples
    --------
    >>> import numpy as np
    >>> m = approach_model("p")
    >>> zdot = m.rhs([1.0, 0.0, 0.0], [0.8, 2.5], [5.0, 0.1, 0.1], 1.0)
    >>> np.asarray(zdot).ravel().round(6)  # ṡ = k Kp - (k + β) s + s² at α = 0
    array([-0.1,  0. ,  0. ])
    """
    checked = check_model(model, "approach_model")
    analysed = _approach_law(law)
    assert analysed.approach is not None
    ctrl = analysed.instance(DT)
    key = ("approach_model", law, *ctrl.law_key, analysed.approach, model_key(checked))
    return cached(key, lambda: _build_approach_model(law, analysed, checked))


def _build_approach_model(law: str, analysed: AnalysedLaw, model: Model) -> ApproachModel:
    assert analysed.approach is not None
    memory, names = analysed.approach.memory, analysed.approach.gains
    ctrl = analysed.instance(DT)
    z = ca.SX.sym("z", 3)
    g = ca.SX.sym("g", len(names))
    d = ca.SX.sym("d")
    # Goal at the origin; the robot at distance d on the -x axis, heading θ = -α, so that
    # (7)-(8) give exactly d and α; speed v = s d.
    xs = ca.SX.sym("x", 5)
    goal = ca.DM([0.0, 0.0])
    de, ae = error_expressions(xs, goal)
    # The controller's own law, its approach gains symbolic and the others at SPEC's defaults,
    # before the clamp (the approach is a small-signal analysis, inside the clamp's box).
    defaults = ctrl.gain_matrix
    gains = ca.vertcat(
        *[g[names.index(n)] if n in names else defaults[i] for i, n in enumerate(ctrl.gain_names)]
    )
    raw = ctrl.law(xs, goal, ca.DM(memory), gains, ca.DM([math.inf, math.inf]))[0]
    v_cmd, w_cmd = raw[0], raw[1]
    f = model.f(xs, ca.vertcat(v_cmd, w_cmd), model.p)
    ddot = ca.jtimes(de, xs, f)
    adot = ca.jtimes(ae, xs, f)
    sdot = f[State.V] / de - xs[State.V] * ddot / de**2
    field = ca.Function("field", [xs, g, model.p], [ca.vertcat(sdot, adot, f[State.OMEGA])])
    pose = ca.vertcat(-d, 0.0, -z[1], z[0] * d, z[2])
    zdot = field(pose, g, model.p)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    zdot = ca.substitute(zdot, model.p, p)
    rhs = ca.Function(f"approach_{law}", [z, g, p, d], [zdot], ["z", "g", "p", "d"], ["zdot"])
    jac = ca.Function(
        f"approach_{law}_jac", [z, g, p, d], [ca.jacobian(zdot, z)], ["z", "g", "p", "d"], ["J"]
    )
    return ApproachModel(law=law, gain_names=names, rhs=rhs, jacobian=jac)


def approach_gains(params: ControllerParams) -> tuple[str, tuple[float, ...]]:
    """The approach law and its gains for a controller parameter set.

    Parameters
    ----------
    params : ControllerParams
        P, pure-pursuit or state-machine gains.

    Returns
    -------
    law : str
        The key of :data:`APPROACH_LAWS` (``"p"``, ``"pp_seed"``, ...).
    gains : tuple of float
        The law's gains in the order of ``approach_model(law).gain_names``.

    Examples
    --------
    >>> approach_gains(StateMachineParams())
    ('sm_drive', (0.8, 1.0))
    """
    with_approach = {law.cls.params_type for law in _approach_laws().values()}
    if type(params) not in with_approach:
        raise ValueError(
            "params must be "
            + " or ".join(sorted(t.__name__ for t in with_approach))
            + f" (the controllers with a near-goal approach law), got {type(params).__name__}"
        )
    law = analysed_law(law_name(params))
    assert law.approach is not None
    assert law.approach_name is not None
    return law.approach_name, tuple(float(getattr(params, n)) for n in law.approach.gains)
