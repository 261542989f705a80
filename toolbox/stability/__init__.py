"""Stability analysis of every loop: maps, the coupled approach phase, margins, validation.

Every loop comes from :mod:`toolbox.linear`, so from the CasADi model. One concept per module,
everything public re-exported here (``from toolbox.stability import pid_stable``):

=============  ===============================================================================
polynomials    Routh-Hurwitz and Schur-Cohn-Jury tests and batched roots of polynomial stacks
channels       the decoupled channel loops under PID-form gains, over arrays of gains
fraction       the share of a gain box where an indicator holds, to three significant digits
approach       the coupled approach phase in ``s = v/d``: equilibria and their stability
limits         where a verdict changes along one parameter, located by bisection
crosscheck     the closed-form classifiers against eigenvalues on random gain points
maps           stability maps over two gains or over the plant's parameters
slices         a PID channel's slowest mode along each gain, through the defaults
loci           root loci against parameters other than a loop gain
margins        classical margins by python-control and by a dense sweep
margin_survey  margins of many loops side by side, their extremes, and the limit ``dt → 0``
frequency      ``L``, ``S`` and ``T`` on a frequency grid for Bode and Nyquist plots
prediction     what the linear analysis predicts for the standard run
runs           the standard run of the nonlinear loop, simulated and classified
validation     the prediction against the nonlinear runs, every disagreement explained
=============  ===============================================================================
"""

from toolbox.stability.approach import (
    AT_GOAL,
    ApproachResult,
    approach_equilibrium,
    approach_indicator,
)
from toolbox.stability.channels import (
    pid_characteristic,
    pid_measure,
    pid_stable,
    pid_unstable_indicator,
    static_unstable_indicator,
)
from toolbox.stability.crosscheck import classifier_crosscheck, tick_map_crosscheck
from toolbox.stability.fraction import FractionEstimate, Indicator, box_fraction
from toolbox.stability.frequency import FrequencyData, frequency_data
from toolbox.stability.limits import (
    approach_limit,
    bisect_flag,
    critical_distance,
    integral_gain_limit,
)
from toolbox.stability.loci import Locus, parameter_loci
from toolbox.stability.maps import (
    DRAG_RANGE,
    K_ACT_RANGE,
    LABELS,
    StabilityMap,
    approach_map,
    law_map,
    pid_map,
    robustness_map,
)
from toolbox.stability.margin_survey import (
    MarginCheck,
    check_margins,
    dt_convergence,
    python_control_drift,
    sensitivity_peak,
    spurious_crossovers,
    weakest_delay_margin,
    worst_difference,
)
from toolbox.stability.margins import (
    Margins,
    compare_margins,
    margins_control,
    margins_control_default,
    margins_sweep,
)
from toolbox.stability.nonlinear import HEADINGS, NonlinearMap, agreement, nonlinear_map
from toolbox.stability.polynomials import (
    hurwitz_stable,
    polynomial_roots,
    schur_stable,
    stability_measure,
)
from toolbox.stability.prediction import (
    CLASSES,
    VALIDATED,
    Prediction,
    predict,
    sample_gain_points,
    validation_box,
)
from toolbox.stability.runs import RunClasses, classify_runs, standard_scenario, validation_params
from toolbox.stability.slices import Slice, pid_slices
from toolbox.stability.validation import (
    COUNTERFACTUAL,
    EXPLANATIONS,
    Validation,
    validate,
    validation_summary,
)

__all__ = [
    "AT_GOAL",
    "CLASSES",
    "COUNTERFACTUAL",
    "DRAG_RANGE",
    "EXPLANATIONS",
    "HEADINGS",
    "K_ACT_RANGE",
    "LABELS",
    "VALIDATED",
    "ApproachResult",
    "FractionEstimate",
    "FrequencyData",
    "Indicator",
    "Locus",
    "MarginCheck",
    "Margins",
    "NonlinearMap",
    "Prediction",
    "RunClasses",
    "Slice",
    "StabilityMap",
    "Validation",
    "agreement",
    "approach_equilibrium",
    "approach_indicator",
    "approach_limit",
    "approach_map",
    "bisect_flag",
    "box_fraction",
    "check_margins",
    "classifier_crosscheck",
    "classify_runs",
    "compare_margins",
    "critical_distance",
    "dt_convergence",
    "frequency_data",
    "hurwitz_stable",
    "integral_gain_limit",
    "law_map",
    "margins_control",
    "margins_control_default",
    "margins_sweep",
    "nonlinear_map",
    "parameter_loci",
    "pid_characteristic",
    "pid_map",
    "pid_measure",
    "pid_slices",
    "pid_stable",
    "pid_unstable_indicator",
    "polynomial_roots",
    "predict",
    "python_control_drift",
    "robustness_map",
    "sample_gain_points",
    "schur_stable",
    "sensitivity_peak",
    "spurious_crossovers",
    "stability_measure",
    "standard_scenario",
    "static_unstable_indicator",
    "tick_map_crosscheck",
    "validate",
    "validation_box",
    "validation_params",
    "validation_summary",
    "weakest_delay_margin",
    "worst_difference",
]
