"""The committed stability and Bode reports hold the numbers the issue asks for."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from toolbox.reporting import flatten

ROOT = Path(__file__).resolve().parents[2] / "reports"
MARGINS = ("gain_margin_db", "phase_margin_deg", "crossover_rad_s", "delay_margin_s")


def _numbers(name: str) -> dict:
    path = ROOT / name / "numbers.json"
    assert path.exists(), f"{path} is missing: run `arbiter report {name}`"
    return json.loads(path.read_text(encoding="utf-8"))


def _value(x):
    return math.inf if x == "inf" else x


@pytest.mark.parametrize("name", ["stability", "bode"])
def test_required_margin_keys(name):
    flat = flatten(_numbers(name))
    for ch in ("linear", "angular"):
        for domain in ("continuous", "discrete"):
            for key in MARGINS:
                value = _value(flat[f"{ch}.pid.default.{domain}.{key}"])
                assert isinstance(value, float)
                assert value > 0


def test_required_stability_keys():
    n = _numbers("stability")
    for ch in ("linear", "angular"):
        for domain in ("continuous", "discrete"):
            assert 0.0 <= n[ch]["pid"]["unstable_fraction"][domain] <= 1.0
    for law in ("p", "pp_seed", "pp_curvature"):
        assert 0.0 <= n["coupled"][law]["no_equilibrium_fraction"] <= 1.0
        assert 0.0 <= n["coupled"][law]["unstable_fraction"] <= 1.0
    eig = n["coupled"]["sm_drive"]["eigenvalues"]
    assert len(eig["real"]) == len(eig["imag"]) == 3
    assert n["validation"]["points"] >= 5 * 200
    assert 0.0 <= n["validation"]["agreement"] <= 1.0
    for c in n["validation"]["per_controller"].values():
        assert c["points"] >= 200
