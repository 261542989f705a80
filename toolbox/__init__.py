"""arbiter-toolbox: analysis of the controllers of a differential-drive mobile robot.

One CasADi model (SPEC (1)-(5)) drives the RK4 simulation, the linearisations and the
stability analysis; four navigation controllers, reactive obstacle avoidance (SPEC's three
filters, the textbook sampled DWA and an OSQP safety filter) and a simulated 72-ray LiDAR close
the loop.
"""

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
    PController,
    PIDController,
    PurePursuit,
    StateMachine,
    clamp,
    make_controller,
)
from toolbox.geometry import Input, State, tracking_errors, wrap_angle
from toolbox.linear import approach_model, channel_plant, controller_tf, loop_tf
from toolbox.model import (
    BatchStep,
    MappedFunction,
    Model,
    build_model,
    euler,
    linearize,
    linearize_discrete,
    rk4,
)
from toolbox.params import (
    DWAClassicParams,
    DWAParams,
    LidarParams,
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

__version__ = "0.1.0"

__all__ = [
    "CONTROLLERS",
    "DWA",
    "FILTERS",
    "OUTCOMES",
    "VFH",
    "BatchStep",
    "DWAClassic",
    "DWAClassicParams",
    "DWAParams",
    "Input",
    "LidarParams",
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
    "channel_plant",
    "clamp",
    "clearance",
    "clutter",
    "collides",
    "controller_tf",
    "cross_track_error",
    "curvature",
    "emergency_stop",
    "euler",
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
    "pid_stable",
    "rk4",
    "scenario_names",
    "simulate",
    "speed_profile",
    "tracking_errors",
    "validate",
    "validate_scenario",
    "wrap_angle",
]
