"""A controller registered at run time, as the user guide shows, is analysed or refused clearly.

The guide's cosine-scaled P controller ``v = Kp_lin d cos α``, ``ω = Kp_ang α``: at the
channels' operating point (``α = 0``) and at the approach equilibrium (``α = 0``, where
``d cos α`` has zero slope in ``α``) its linearisation is the P controller's, so the P
controller's maps, a different law of the same gains, are the reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np
import pytest

from toolbox.controllers import CONTROLLERS, NoMemory, analysed_law
from toolbox.controllers.law import ApproachLaw, SymbolicController, error_expressions
from toolbox.linear import LAWS, channel_gain_arrays
from toolbox.params import ControllerParams, ranged
from toolbox.stability import VALIDATED, approach_map, law_map, predict


@dataclass(frozen=True, slots=True, kw_only=True)
class CosineParams(ControllerParams):
    """Gains of the cosine-scaled P controller (SPEC's P ranges)."""

    name: ClassVar[str] = "cos"
    kp_lin: float = ranged(0.8, 0.1, 5.0, "1/s")
    kp_ang: float = ranged(2.5, 0.5, 8.0, "1/s")


class CosineController(SymbolicController):
    """``v = Kp_lin d cos α``, ``ω = Kp_ang α``, as in docs/guide/registry.rst."""

    name = "cos"
    params_type = CosineParams
    memory_type = NoMemory

    @classmethod
    def expressions(cls, x, target, memory, gains, dt, variant):
        d, alpha = error_expressions(x, target)
        return ca.vertcat(gains["kp_lin"] * d * ca.cos(alpha), gains["kp_ang"] * alpha), memory

    def init(self, n):
        return NoMemory()


class CosineWithApproach(CosineController):
    approach = ApproachLaw(gains=("kp_lin", "kp_ang"))


@pytest.fixture
def registered(monkeypatch):
    def register(cls):
        monkeypatch.setitem(CONTROLLERS, "cos", (cls, CosineParams))

    return register


def test_a_registered_controller_joins_the_analysed_laws(registered):
    assert "cos" not in LAWS
    registered(CosineController)
    assert LAWS["cos"] == (CosineController, ())
    assert list(VALIDATED)[-1] == "cos"
    assert analysed_law("cos").controller == "cos"


def test_a_registered_controller_gets_a_stability_map_of_its_channels(registered):
    registered(CosineController)
    mine = law_map("cos", "kp_lin", "kp_ang", n=9)
    ref = law_map("p", "kp_lin", "kp_ang", n=9)
    np.testing.assert_array_equal(mine.x, ref.x)
    np.testing.assert_allclose(mine.measure, ref.measure, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(mine.stable, ref.stable)
    assert mine.marker == (0.8, 2.5)
    # By hand: the continuous distance loop of a P gain k on SPEC's plant is
    # s² + 5.1 s + 5 k (the loop 5 k / (s² + 5.1 s) of loop_tf's example), stable for every
    # k > 0; at k = 0.1 1/s its slowest root, -0.1 1/s, is the slowest of both channels.
    continuous = law_map("cos", "kp_lin", "kp_ang", n=5, dt=None)
    assert continuous.stable.all()
    slowest = max(np.roots([1.0, 5.1, 5.0 * 0.1]).real)
    np.testing.assert_allclose(continuous.measure[:, 0], slowest, rtol=1e-9)


def test_a_registered_controller_with_an_approach_law_gets_an_approach_map(registered):
    registered(CosineWithApproach)
    mine = approach_map("cos", n=9)
    ref = approach_map("p", n=9)
    np.testing.assert_array_equal(mine.exists, ref.exists)
    np.testing.assert_array_equal(mine.stable, ref.stable)
    np.testing.assert_allclose(mine.measure, ref.measure, rtol=1e-9, atol=1e-12)
    # And the prediction of the validation reads the same registry.
    points = {"kp_lin": np.array([0.8, 4.0, 0.8]), "kp_ang": np.array([2.5, 2.5, 0.6])}
    np.testing.assert_array_equal(predict("cos", points).cls, predict("p", points).cls)


def test_a_registered_controller_without_an_approach_law_is_refused_by_name(registered):
    registered(CosineController)
    with pytest.raises(ValueError, match=r"controller 'cos' \(CosineController\) declares no"):
        approach_map("cos", n=5)


def test_a_controller_whose_law_is_not_casadi_is_refused_by_name():
    with pytest.raises(ValueError, match=r"controller 'mpc' \(MPCController\) is not analysed"):
        law_map("mpc", "w_position", "w_heading", n=5)
    with pytest.raises(ValueError, match="controller 'pp' is analysed as its variants pp_seed"):
        law_map("pp", "lookahead", "kp", n=5)


def test_gains_that_are_not_ranged_are_refused_with_the_allowed_ones(registered):
    registered(CosineController)
    with pytest.raises(ValueError, match="no ranged gain 'kd'; allowed: kp_lin, kp_ang"):
        law_map("cos", "kp_lin", "kd", n=5)


def test_a_name_registered_again_is_analysed_with_its_new_law(registered):
    # The analysis caches (Jacobians, approach models) are keyed by the class, not the name.
    registered(CosineController)
    kp_first = channel_gain_arrays("cos", {"kp_ang": [2.0]}, "angular")[0]

    class Doubled(CosineController):
        @classmethod
        def expressions(cls, x, target, memory, gains, dt, variant):
            d, alpha = error_expressions(x, target)
            return ca.vertcat(gains["kp_lin"] * d, 2.0 * gains["kp_ang"] * alpha), memory

    registered(Doubled)
    kp_again = channel_gain_arrays("cos", {"kp_ang": [2.0]}, "angular")[0]
    assert kp_first.tolist() == [2.0] and kp_again.tolist() == [4.0]
