"""The TURN/DRIVE state machine: its switch at tol and its hysteresis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolbox.controllers import Mode, StateMachine
from toolbox.params import StateMachineParams


def step(sm, alpha, d=2.0, mem=None):
    mem = sm.init(1) if mem is None else mem
    # Heading -α toward a target along +x at distance d. -(-α) is exact in floating point.
    cmd, mem = sm.step(np.array([[0.0, 0.0, -alpha, 0.0, 0.0]]), np.array([[d, 0.0]]), mem)
    return cmd[0], Mode(int(mem.mode[0])), mem


def test_turn_and_drive_laws():
    sm = StateMachine()
    cmd, mode, _ = step(sm, 1.0)
    assert mode is Mode.TURN and cmd == pytest.approx([0.0, 2.0])
    cmd, mode, _ = step(sm, -0.2, d=3.0)
    assert mode is Mode.DRIVE and cmd == pytest.approx([0.8 * 3.0, -0.2])


def test_switch_exactly_at_tol():
    sm = StateMachine(StateMachineParams(tol=0.25))  # 0.25 is exact in binary
    _, mode, _ = step(sm, 0.25)
    assert mode is Mode.DRIVE  # |α| > tol is TURN, so |α| = tol drives (the seed's rule)
    _, mode, _ = step(sm, math.nextafter(0.25, 1.0))
    assert mode is Mode.TURN
    _, mode, _ = step(sm, -math.nextafter(0.25, 1.0))
    assert mode is Mode.TURN


def test_no_hysteresis_by_default_is_memoryless():
    sm = StateMachine()
    _, mode, mem = step(sm, 1.0)
    assert mode is Mode.TURN
    _, mode, mem = step(sm, 0.29, mem=mem)
    assert mode is Mode.DRIVE
    _, mode, _ = step(sm, 0.31, mem=mem)
    assert mode is Mode.TURN


def test_hysteresis_band():
    sm = StateMachine(StateMachineParams(tol=0.5, hysteresis=0.125))
    _, mode, mem = step(sm, 0.55)  # first tick: plain rule, 0.55 > 0.5
    assert mode is Mode.TURN
    _, mode, mem = step(sm, 0.4, mem=mem)  # inside the band: stays TURN
    assert mode is Mode.TURN
    _, mode, mem = step(sm, 0.375, mem=mem)  # at tol - h: leaves TURN
    assert mode is Mode.DRIVE
    _, mode, mem = step(sm, 0.6, mem=mem)  # inside the band: stays DRIVE
    assert mode is Mode.DRIVE
    _, mode, mem = step(sm, 0.63, mem=mem)  # above tol + h: TURN
    assert mode is Mode.TURN


def test_mode_is_unset_before_the_first_tick():
    assert StateMachine().init(3).mode.tolist() == [Mode.UNSET] * 3
