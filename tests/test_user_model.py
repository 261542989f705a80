"""A user's model passed in flows through simulation and analysis (issue 22 item 6).

The user's model here doubles both drags in its expression (not through the parameters):
``v̇ = k (v_cmd - v) - 2 β_lin v``, ``ω̇ = k (ω_cmd - ω) - 2 β_ang ω``. Every reference is
computed independently of the toolbox: the ODE integrated by SciPy, poles in closed form.
"""

from __future__ import annotations

import math
import pickle

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from toolbox.avoidance.base import PassThroughMemory
from toolbox.avoidance.safety_filter import SafetyFilter, _rows_for, barrier_rows
from toolbox.cache import clear_cache
from toolbox.controllers import PController
from toolbox.controllers.mpc import MPCController, _prediction
from toolbox.linear import channel_plant, channel_state_space, plant_polynomials
from toolbox.linear.closed_loop import tick_poles
from toolbox.model import Model, build_model, check_model, default_model, model_key
from toolbox.params import PParams, QPParams, RobotParams
from toolbox.simulate import simulate, tick
from toolbox.stability.approach import approach_equilibrium
from toolbox.stability.channels import pid_measure
from toolbox.stability.maps import law_map, pid_map, robustness_map
from toolbox.world import load_scenario

OPEN = load_scenario("open_field")
ROBOT = RobotParams()
DT = 0.02


def drag_model(factor: float = 2.0, states: int = 5) -> Model:
    """SPEC's model with both drags multiplied by ``factor`` in the expression itself."""
    x, u, p = ca.SX.sym("x", states), ca.SX.sym("u", 2), ca.SX.sym("p", 3)
    k, b_lin, b_ang = p[0], p[1], p[2]
    xdot = ca.vertcat(
        x[3] * ca.cos(x[2]),
        x[3] * ca.sin(x[2]),
        x[4],
        k * (u[0] - x[3]) - factor * b_lin * x[3],
        k * (u[1] - x[4]) - factor * b_ang * x[4],
        *([0.0] * (states - 5)),
    )
    f = ca.Function("f", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])
    return Model(x=x, u=u, p=p, xdot=xdot, f=f)


def reference(factor: float, u: tuple[float, float], times: np.ndarray) -> np.ndarray:
    """The ODE with drags ``factor`` β, from rest at the origin, by SciPy (not the toolbox)."""
    k, b_lin, b_ang = ROBOT.k_act, ROBOT.beta_lin, ROBOT.beta_ang

    def rhs(_t: float, s: np.ndarray) -> list[float]:
        _, _, th, v, w = s
        return [
            v * math.cos(th),
            v * math.sin(th),
            w,
            k * (u[0] - v) - factor * b_lin * v,
            k * (u[1] - w) - factor * b_ang * w,
        ]

    sol = solve_ivp(rhs, (0.0, times[-1]), np.zeros(5), t_eval=times, rtol=1e-11, atol=1e-12)
    return sol.y.T


class Constant:
    """An open-loop controller of the protocol (no CasADi law): one constant command."""

    name, dt, batch_size = "constant", DT, None

    def __init__(self, command: tuple[float, float]) -> None:
        self.command = command

    def init(self, n: int) -> PassThroughMemory:
        return PassThroughMemory()

    def step(self, state, target, memory):
        return np.tile(self.command, (state.shape[0], 1)), memory


# --- (a) the default model passed explicitly changes nothing --------------------------------


def test_an_explicit_default_model_simulates_bit_identically(monkeypatch):
    ctrl = PController(PParams())
    default = simulate(OPEN, ctrl)
    # A fresh tick cache: the explicit model's Functions are built anew, not looked up.
    clear_cache("tick")
    explicit = simulate(OPEN, ctrl, model=build_model())
    assert default.outcome.tolist() == explicit.outcome.tolist() == ["goal"]
    np.testing.assert_array_equal(default.states, explicit.states)
    np.testing.assert_array_equal(default.commands, explicit.commands)


@pytest.mark.parametrize("dt", [None, DT])
def test_an_explicit_default_model_gives_the_same_stability_map(dt):
    default = pid_map("linear", "kp_lin", "ki_lin", n=15, dt=dt)
    clear_cache()
    explicit = pid_map("linear", "kp_lin", "ki_lin", n=15, dt=dt, model=build_model())
    np.testing.assert_array_equal(default.measure, explicit.measure)
    np.testing.assert_array_equal(default.stable, explicit.stable)


# --- (b) a user's model changes the physics as it says ---------------------------------------


def test_a_users_model_is_the_one_simulated():
    command = (0.5, 0.2)
    runs = {f: simulate(OPEN, Constant(command), model=drag_model(f)) for f in (1.0, 2.0)}
    for factor, run in runs.items():
        end = int(run.end_tick[0])
        assert end >= 100  # two seconds at least, enough for the drag to show
        times = np.arange(end + 1) * DT
        np.testing.assert_allclose(
            run.states[: end + 1, 0], reference(factor, command, times), rtol=0, atol=1e-6
        )
    # The reference tells the two drags apart by far more than the tolerance.
    end = int(min(r.end_tick[0] for r in runs.values()))
    gap = np.abs(runs[1.0].states[end, 0] - runs[2.0].states[end, 0])
    assert gap[3] > 5e-3 and gap[0] > 5e-3


def test_a_users_model_reaches_a_casadi_law_too():
    ctrl = PController(PParams())
    a = simulate(OPEN, ctrl, model=drag_model(1.0))
    b = simulate(OPEN, ctrl, model=drag_model(3.0))
    # Near rest the speed obeys v̇ = k (v_cmd - v) - f β v: from the first logged v_cmd and the
    # state of tick 1 the drag factor is read back.
    for run, factor in ((a, 1.0), (b, 3.0)):
        v_cmd = run.commands[0, 0, 0]
        v1 = run.states[1, 0, 3]
        a_rate = ROBOT.k_act + factor * ROBOT.beta_lin
        h = DT * a_rate
        # RK4 of v̇ = k v_cmd - a v from v = 0 over one step, in closed form.
        expected = ROBOT.k_act * v_cmd / a_rate * (1 - (1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24))
        assert v1 == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("factor", [1.0, 2.0, 4.0])
def test_the_linear_plants_pole_moves_with_the_users_drag(factor):
    model = drag_model(factor)
    k, b_lin, b_ang = ROBOT.k_act, ROBOT.beta_lin, ROBOT.beta_ang
    for channel, beta in (("linear", b_lin), ("angular", b_ang)):
        a = k + factor * beta
        poles = np.sort(np.real(channel_plant(channel, model=model).poles()))
        np.testing.assert_allclose(poles, [-a, 0.0], atol=1e-12)
        ss = channel_state_space(channel, model=model)
        assert np.sort(np.linalg.eigvals(ss.A).real)[0] == pytest.approx(-a, rel=1e-12)
        # The RK4-sampled pole: RK4's stability polynomial at -a dt.
        h = a * DT
        pd = np.sort(np.real(channel_plant(channel, dt=DT, model=model).poles()))
        np.testing.assert_allclose(pd, [1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24, 1.0], atol=1e-12)
        num, den = plant_polynomials(channel, dt=None, model=model)
        np.testing.assert_allclose(den, [1.0, a, 0.0], atol=1e-12)
        np.testing.assert_allclose(num, [0.0, k], atol=1e-12)


@pytest.mark.parametrize("factor", [1.0, 2.0])
def test_the_tick_poles_follow_the_users_drag(factor):
    # P on the angular channel at rest, goal ahead: z = (θ, ω), ω_cmd = -Kp θ held over the
    # tick; RK4 of the linear ODE ż = A z + B u is z⁺ = M z + N u with M, N its Taylor sums.
    kp, h = 2.5, DT
    a = ROBOT.k_act + factor * ROBOT.beta_ang
    ha = h * np.array([[0.0, 1.0], [0.0, -a]])
    eye = np.eye(2)
    m = eye + ha + ha @ ha / 2 + ha @ ha @ ha / 6 + ha @ ha @ ha @ ha / 24
    n = h * (eye + ha / 2 + ha @ ha / 6 + ha @ ha @ ha / 24) @ np.array([[0.0], [ROBOT.k_act]])
    expected = np.sort_complex(np.linalg.eigvals(m - n @ np.array([[kp, 0.0]])))
    poles = tick_poles("p", {"kp_ang": kp}, "angular", model=drag_model(factor))[0]
    np.testing.assert_allclose(poles, expected, rtol=0, atol=1e-12)


def test_a_users_model_moves_the_stability_measure():
    # P on the angular channel: s² + (k + f β) s + k Kp; underdamped at Kp = 2.5, so the
    # spectral abscissa is -(k + f β) / 2.
    for factor in (1.0, 2.0):
        measure = pid_measure("angular", 2.5, 0.0, 0.0, model=drag_model(factor))
        assert float(measure) == pytest.approx(-(ROBOT.k_act + factor * ROBOT.beta_ang) / 2)
    base = pid_map("angular", "kp_ang", "kd_ang", n=9)
    user = pid_map("angular", "kp_ang", "kd_ang", n=9, model=drag_model(2.0))
    assert not np.allclose(base.measure, user.measure)


def test_law_and_robustness_maps_take_the_users_model():
    # A user model with drags f β is SPEC's model with drags f β: the robustness map of the
    # user's model over (k, β) is SPEC's over (k, f β), point by point.
    factor = 2.0
    user = robustness_map("pid_angular", n=6, drag=(0.0, 0.5), model=drag_model(factor))
    spec = robustness_map("pid_angular", n=6, drag=(0.0, 0.5 * factor))
    np.testing.assert_allclose(user.measure, spec.measure, rtol=1e-9, atol=1e-12)
    # law_map: the explicit default changes nothing, the user's drags move the map.
    explicit = law_map("p", "kp_lin", "kp_ang", n=4, dt=None, model=build_model())
    np.testing.assert_array_equal(
        explicit.measure, law_map("p", "kp_lin", "kp_ang", n=4, dt=None).measure
    )
    moved = law_map("p", "kp_lin", "kp_ang", n=4, dt=None, model=drag_model(factor))
    assert not np.allclose(moved.measure, explicit.measure)


def test_the_approach_equilibrium_follows_the_users_drag():
    # P near the goal: ṡ = s² - (k + f β) s + k Kp_lin, its smaller root the equilibrium.
    kp = 0.8
    for factor in (1.0, 2.0):
        r = approach_equilibrium("p", {"kp_lin": kp, "kp_ang": 2.5}, model=drag_model(factor))
        a = ROBOT.k_act + factor * ROBOT.beta_lin
        s_star = (a - math.sqrt(a * a - 4 * ROBOT.k_act * kp)) / 2
        assert bool(r.exists) and float(r.s) == pytest.approx(s_star, rel=1e-10)


def _rk4_numpy(x: np.ndarray, u: np.ndarray, factor: float, h: float) -> np.ndarray:
    k, b_lin, b_ang = ROBOT.k_act, ROBOT.beta_lin, ROBOT.beta_ang

    def f(s: np.ndarray) -> np.ndarray:
        return np.array(
            [
                s[3] * math.cos(s[2]),
                s[3] * math.sin(s[2]),
                s[4],
                k * (u[0] - s[3]) - factor * b_lin * s[3],
                k * (u[1] - s[4]) - factor * b_ang * s[4],
            ]
        )

    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_the_mpc_predicts_with_the_users_model():
    horizon, factor = 4, 2.0
    mpc = MPCController(model=drag_model(factor))
    assert mpc.model is not default_model()
    pred = _prediction(horizon, DT, mpc.model)
    x0 = np.array([0.0, 0.0, 0.1, 0.3, 0.1])
    plan = np.array([0.5, 0.2, 0.6, -0.1, 0.4, 0.0, 0.2, 0.3])
    states = np.asarray(pred(x0, plan, ROBOT.model_parameters)[0]).reshape(horizon, 5)
    x = x0
    for i in range(horizon):
        x = _rk4_numpy(x, plan[2 * i : 2 * i + 2], factor, DT)
        np.testing.assert_allclose(states[i], x, rtol=0, atol=1e-12)
    # And its plan changes with it: the same state and target, another first command.
    state, target = np.array([[0.0, 0.0, 0.0, 0.2, 0.0]]), np.array([[1.0, 0.5]])
    base, user = MPCController(), mpc
    u_base = base.step(state, target, base.init(1))[0]
    u_user = user.step(state, target, user.init(1))[0]
    assert not np.allclose(u_base, u_user, atol=1e-6)


def test_the_qp_filters_rows_step_through_the_users_model():
    params = QPParams()
    state = np.array([[0.0, 0.0, 0.0, 0.6, 0.3]])
    points = np.array([[[0.8, 0.1], [0.5, -0.4], [1.2, 0.6]]])
    factor = 2.0
    h, h_stop, _ = barrier_rows(state, points, params, parts=True, model=drag_model(factor))
    h_base, h_stop_base, _ = barrier_rows(state, points, params, parts=True)
    # h(x) does not involve the step; h(x⁺(0)) is h at the state one tick of the stop later,
    # that state integrated here by a numpy RK4 of the user's ODE.
    np.testing.assert_allclose(h, h_base, rtol=0, atol=1e-12)
    after = _rk4_numpy(state[0], np.zeros(2), factor, params.dt)[None]
    h_after, _, _ = barrier_rows(after, points, params, parts=True)
    np.testing.assert_allclose(h_stop, h_after, rtol=0, atol=1e-9)
    assert not np.allclose(h_stop, h_stop_base, atol=1e-6)
    filt = SafetyFilter(params, model=drag_model(factor))
    assert filt.model is not default_model()


# --- (c) two models never share a cached Function --------------------------------------------


def test_two_models_never_share_a_cached_function():
    one, two = drag_model(1.0), drag_model(2.0)
    assert model_key(one) != model_key(two)
    assert model_key(build_model()) == model_key(default_model())  # the same expression
    t1 = tick._tick_functions(None, DT, True, "vm", one)
    t2 = tick._tick_functions(None, DT, True, "vm", two)
    assert t1 is not t2 and t1.function("post") is not t2.function("post")
    assert _rows_for(DT, one) is not _rows_for(DT, two)
    assert _prediction(3, DT, one) is not _prediction(3, DT, two)
    # Interleaved in one process, each answer stays its own model's.
    for factor in (1.0, 2.0, 1.0, 2.0):
        poles = channel_plant("linear", model=drag_model(factor)).poles()
        assert np.min(poles.real) == pytest.approx(-(ROBOT.k_act + factor * ROBOT.beta_lin))


# --- (d) a wrong model is refused with one clear line ----------------------------------------


@pytest.mark.parametrize(
    "call",
    [
        lambda m: simulate(OPEN, PController(PParams()), model=m),
        lambda m: channel_plant("linear", model=m),
        lambda m: pid_map("linear", "kp_lin", "ki_lin", n=3, model=m),
        lambda m: MPCController(model=m),
        lambda m: SafetyFilter(model=m),
        lambda m: approach_equilibrium("p", {"kp_lin": 0.8, "kp_ang": 2.5}, model=m),
        lambda m: law_map("p", "kp_lin", "kp_ang", n=2, model=m),
        lambda m: robustness_map("p", n=2, model=m),
        lambda m: tick_poles("p", {"kp_ang": 2.5}, "angular", model=m),
    ],
)
def test_a_wrong_model_is_refused(call):
    with pytest.raises(TypeError, match=r"model must be a toolbox\.model\.Model.*got str"):
        call("unicycle")
    with pytest.raises(ValueError, match=r"model must have 5 states .* got x\[6\]"):
        call(drag_model(states=6))


def test_check_model_names_the_entry_point_in_one_line():
    with pytest.raises(TypeError) as err:
        check_model(42, "simulate")
    assert "\n" not in str(err.value) and str(err.value).startswith("simulate: model must be")
    assert check_model(None, "simulate") is default_model()


def test_a_model_crosses_to_worker_processes():
    # Controllers and filters holding a model are pickled to workers (CasADi's SX symbols do
    # not pickle by themselves): the default comes back as the default, a user's as itself.
    assert pickle.loads(pickle.dumps(build_model())) is default_model()
    user = pickle.loads(pickle.dumps(MPCController(model=drag_model(2.0)))).model
    assert user is not default_model() and model_key(user) == model_key(drag_model(2.0))
    x, u = [0.0, 0.0, 0.3, 0.5, 0.2], [0.4, -0.1]
    np.testing.assert_array_equal(
        np.asarray(user.f(x, u, ROBOT.model_parameters)),
        np.asarray(drag_model(2.0).f(x, u, ROBOT.model_parameters)),
    )
