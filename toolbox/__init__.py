"""arbiter-toolbox: analysis of the controllers of a differential-drive mobile robot.

One CasADi model (SPEC (1)-(5)) drives the RK4 simulation, the linearisations and the
stability analysis; four navigation controllers, reactive obstacle avoidance (SPEC's three
filters, the textbook sampled DWA and an OSQP safety filter) and a simulated 72-ray LiDAR close
the loop.
"""

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers and readers; imported when first used
    from toolbox.avoidance import (
        DWA,
        FILTERS,
        VFH,
        DWAClassic,
        PotentialField,
        SafetyFilter,
        emergency_stop,
        make_filter,
    )
    from toolbox.controllers import (
        CONTROLLERS,
        MPCController,
        PController,
        PIDController,
        PurePursuit,
        StateMachine,
        clamp,
        make_controller,
    )
    from toolbox.faults import corrupt, fault_streams
    from toolbox.geometry import Input, State, tracking_errors, wrap_angle
    from toolbox.linear import (
        approach_model,
        channel_gains,
        channel_plant,
        controller_tf,
        loop_tf,
    )
    from toolbox.model import (
        BatchStep,
        MappedFunction,
        Model,
        build_model,
        default_model,
        euler,
        linearize,
        linearize_discrete,
        rk4,
        step_size,
    )
    from toolbox.params import (
        DT,
        DWAClassicParams,
        DWAParams,
        FaultParams,
        LidarParams,
        MPCParams,
        PIDParams,
        PotentialFieldParams,
        PParams,
        PurePursuitParams,
        QPParams,
        RobotParams,
        SimParams,
        StateMachineParams,
        VFHParams,
        ZoneParams,
        gain_box,
    )
    from toolbox.robustness import FaultTable, fault_table
    from toolbox.sensors import Scan, lidar_scan
    from toolbox.simulate import OUTCOMES, RunResult, simulate
    from toolbox.stability import (
        approach_equilibrium,
        box_fraction,
        margins_control,
        margins_sweep,
        pid_stable,
        validate,
    )
    from toolbox.trajectories import (
        cross_track_error,
        curvature,
        figure_eight,
        lookahead_index,
        nearest_on_curve,
        speed_profile,
    )
    from toolbox.world import (
        Scenario,
        clearance,
        clutter,
        collides,
        load_scenario,
        scenario_names,
        validate_scenario,
    )

#: Where each public name lives: ``import toolbox`` imports none of them (nor numpy,
#: CasADi, OSQP, numba, python-control or matplotlib); the first use of a name imports
#: its module (PEP 562), so the command line starts at once and answers Ctrl-C.
_EXPORTS: dict[str, str] = {
    "DWA": "toolbox.avoidance",
    "FILTERS": "toolbox.avoidance",
    "VFH": "toolbox.avoidance",
    "DWAClassic": "toolbox.avoidance",
    "PotentialField": "toolbox.avoidance",
    "SafetyFilter": "toolbox.avoidance",
    "emergency_stop": "toolbox.avoidance",
    "make_filter": "toolbox.avoidance",
    "CONTROLLERS": "toolbox.controllers",
    "MPCController": "toolbox.controllers",
    "PController": "toolbox.controllers",
    "PIDController": "toolbox.controllers",
    "PurePursuit": "toolbox.controllers",
    "StateMachine": "toolbox.controllers",
    "clamp": "toolbox.controllers",
    "make_controller": "toolbox.controllers",
    "corrupt": "toolbox.faults",
    "fault_streams": "toolbox.faults",
    "Input": "toolbox.geometry",
    "State": "toolbox.geometry",
    "tracking_errors": "toolbox.geometry",
    "wrap_angle": "toolbox.geometry",
    "approach_model": "toolbox.linear",
    "channel_gains": "toolbox.linear",
    "channel_plant": "toolbox.linear",
    "controller_tf": "toolbox.linear",
    "loop_tf": "toolbox.linear",
    "BatchStep": "toolbox.model",
    "MappedFunction": "toolbox.model",
    "Model": "toolbox.model",
    "build_model": "toolbox.model",
    "default_model": "toolbox.model",
    "euler": "toolbox.model",
    "linearize": "toolbox.model",
    "linearize_discrete": "toolbox.model",
    "rk4": "toolbox.model",
    "step_size": "toolbox.model",
    "DT": "toolbox.params",
    "DWAClassicParams": "toolbox.params",
    "DWAParams": "toolbox.params",
    "FaultParams": "toolbox.params",
    "LidarParams": "toolbox.params",
    "MPCParams": "toolbox.params",
    "PIDParams": "toolbox.params",
    "PotentialFieldParams": "toolbox.params",
    "PParams": "toolbox.params",
    "PurePursuitParams": "toolbox.params",
    "QPParams": "toolbox.params",
    "RobotParams": "toolbox.params",
    "SimParams": "toolbox.params",
    "StateMachineParams": "toolbox.params",
    "VFHParams": "toolbox.params",
    "ZoneParams": "toolbox.params",
    "gain_box": "toolbox.params",
    "FaultTable": "toolbox.robustness",
    "fault_table": "toolbox.robustness",
    "Scan": "toolbox.sensors",
    "lidar_scan": "toolbox.sensors",
    "OUTCOMES": "toolbox.simulate",
    "RunResult": "toolbox.simulate",
    "simulate": "toolbox.simulate",
    "approach_equilibrium": "toolbox.stability",
    "box_fraction": "toolbox.stability",
    "margins_control": "toolbox.stability",
    "margins_sweep": "toolbox.stability",
    "pid_stable": "toolbox.stability",
    "validate": "toolbox.stability",
    "cross_track_error": "toolbox.trajectories",
    "curvature": "toolbox.trajectories",
    "figure_eight": "toolbox.trajectories",
    "lookahead_index": "toolbox.trajectories",
    "nearest_on_curve": "toolbox.trajectories",
    "speed_profile": "toolbox.trajectories",
    "Scenario": "toolbox.world",
    "clearance": "toolbox.world",
    "clutter": "toolbox.world",
    "collides": "toolbox.world",
    "load_scenario": "toolbox.world",
    "scenario_names": "toolbox.world",
    "validate_scenario": "toolbox.world",
}

#: The version of the toolbox (as in pyproject.toml; ``arbiter --version``).
__version__ = "0.1.0"

__all__ = [
    "CONTROLLERS",
    "DT",
    "DWA",
    "FILTERS",
    "OUTCOMES",
    "VFH",
    "BatchStep",
    "DWAClassic",
    "DWAClassicParams",
    "DWAParams",
    "FaultParams",
    "FaultTable",
    "Input",
    "LidarParams",
    "MPCController",
    "MPCParams",
    "MappedFunction",
    "Model",
    "PController",
    "PIDController",
    "PIDParams",
    "PParams",
    "PotentialField",
    "PotentialFieldParams",
    "PurePursuit",
    "PurePursuitParams",
    "QPParams",
    "RobotParams",
    "RunResult",
    "SafetyFilter",
    "Scan",
    "Scenario",
    "SimParams",
    "State",
    "StateMachine",
    "StateMachineParams",
    "VFHParams",
    "ZoneParams",
    "__version__",
    "approach_equilibrium",
    "approach_model",
    "box_fraction",
    "build_model",
    "channel_gains",
    "channel_plant",
    "clamp",
    "clearance",
    "clutter",
    "collides",
    "controller_tf",
    "corrupt",
    "cross_track_error",
    "curvature",
    "default_model",
    "emergency_stop",
    "euler",
    "fault_streams",
    "fault_table",
    "figure_eight",
    "gain_box",
    "lidar_scan",
    "linearize",
    "linearize_discrete",
    "load_scenario",
    "lookahead_index",
    "loop_tf",
    "make_controller",
    "make_filter",
    "margins_control",
    "margins_sweep",
    "nearest_on_curve",
    "pid_stable",
    "rk4",
    "scenario_names",
    "simulate",
    "speed_profile",
    "step_size",
    "tracking_errors",
    "validate",
    "validate_scenario",
    "wrap_angle",
]


class _Package(types.ModuleType):
    """The package's module: a submodule named like a public name does not hide the name.

    ``toolbox.simulate`` is the function, as ``from toolbox import simulate`` gives it, even
    after the module ``toolbox.simulate`` is imported (the import system would set the
    package's attribute to the module; ``import toolbox.simulate`` and ``from
    toolbox.simulate import ...`` still find the module in ``sys.modules``).
    """

    def __setattr__(self, name: str, value: Any) -> None:
        if isinstance(value, types.ModuleType) and name in _EXPORTS:
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def __getattr__(name: str) -> Any:
    """Import a public name's module on its first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'toolbox' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # the next use is a plain lookup
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
