"""A run as the contents of a file: its arrays, and the metadata that rebuilds it.

:func:`run_arrays` is what ``arbiter simulate --out`` saves of a
:class:`~toolbox.simulate.RunResult`; :func:`run_meta` is the record beside them (saved as
the JSON string array ``meta.json``): the scenario as a dict that rebuilds it, seed
included, every parameter set (controller, filter, robot, LiDAR, simulation) as
``dataclasses.asdict`` gives it, the model (``"default"`` for SPEC's, else its
:func:`~toolbox.model.model_key`), the backend the tick ran on and the toolbox version.
A model is code, not data: the record names it but cannot rebuild it, so :func:`rebuild`
refuses a record of another model unless that model is handed to it (``arbiter rerun``
reruns runs of SPEC's model only, and says so).
:func:`rebuild` turns the record back into the objects of the run and :func:`differing`
compares two sets of arrays bit for bit, so that ``arbiter rerun FILE`` can say whether a
saved run reproduces. Nothing here reads or writes a file: the command line does.

Examples
--------
>>> import json
>>> from toolbox.controllers import make_controller
>>> from toolbox.simulate import simulate
>>> from toolbox.world import load_scenario
>>> world, ctrl = load_scenario("open_field"), make_controller("pid")
>>> result = simulate(world, ctrl)
>>> meta = run_meta(world, ctrl, None, result=result)
>>> again = rebuild(json.loads(json.dumps(meta))).run()
>>> differing(run_arrays(result), run_arrays(again))
([], [])
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.model import Model, check_model, default_model, model_key
from toolbox.params import FaultParams, LidarParams, RobotParams, SimParams
from toolbox.simulate import RunResult, simulate
from toolbox.world import Scenario

__all__ = [
    "DEFAULT_MODEL",
    "FORMAT",
    "META_KEY",
    "SESSION_FORMAT",
    "WALL_TIME_FIELDS",
    "Rebuilt",
    "differing",
    "rebuild",
    "run_arrays",
    "run_meta",
    "session_meta",
    "toolbox_version",
]

#: The record's format; :func:`rebuild` refuses another.
FORMAT = "arbiter-run/1"
#: The record of a live session (``arbiter serve``): a run's record, its start configuration,
#: with the events the user made (targets, configurations, resets) and the ticks it ran.
SESSION_FORMAT = "arbiter-session/1"
#: Name of the record among the arrays (a 0-d string array holding JSON).
META_KEY = "meta.json"
#: The record's ``model`` for SPEC's model (:func:`toolbox.model.default_model`); any other
#: model is recorded as ``"sha256:"`` and its :func:`~toolbox.model.model_key`. A record
#: without the entry (written before models were passed in) ran on SPEC's.
DEFAULT_MODEL = "default"
#: Memory fields that hold wall time (the OSQP solve time of the MPC and the safety filter):
#: saved, but a rerun cannot reproduce them, so :func:`differing` reports them apart.
WALL_TIME_FIELDS = ("solve_time",)


def toolbox_version() -> str:
    """The installed version of ``arbiter-toolbox``, or ``"unknown"`` when not installed.

    Returns
    -------
    str
        The version the package metadata gives (``"0.1.0"``), or ``"unknown"``.

    Examples
    --------
    >>> toolbox_version().count(".") >= 1 or toolbox_version() == "unknown"
    True
    """
    try:
        return importlib.metadata.version("arbiter-toolbox")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def run_arrays(result: RunResult) -> dict[str, NDArray[Any]]:
    """The arrays of a run that a file keeps, by name.

    Parameters
    ----------
    result : RunResult
        The run.

    Returns
    -------
    dict of str to ndarray
        Logs (``t``, ``states``, ``targets``, the three commands, ``target_index``), scan
        ticks and scans (with their poses) when recorded, outcomes and end ticks, worlds and
        goals, and each memory field as ``controller_memory.NAME`` and
        ``filter_memory.NAME``. The wall time per tick is left out: it is measured, not
        computed.
    """
    arrays: dict[str, NDArray[Any]] = {
        "t": result.t,
        "states": result.states,
        "targets": result.targets,
        "commands_raw": result.commands_raw,
        "commands_filtered": result.commands_filtered,
        "commands": result.commands,
        "target_index": result.target_index,
        "scan_ticks": result.scan_ticks,
        "outcome": result.outcome,
        "end_tick": result.end_tick,
        "obstacles": result.obstacles,
        "goals": result.goals,
    }
    if result.scans is not None:
        arrays["scans"] = result.scans
    if result.scan_poses is not None:
        arrays["scan_poses"] = result.scan_poses
    arrays |= {f"controller_memory.{k}": v for k, v in result.controller_memory.items()}
    arrays |= {f"filter_memory.{k}": v for k, v in result.filter_memory.items()}
    return arrays


def _params_dict(params: Any) -> dict[str, Any] | None:
    return None if params is None else dataclasses.asdict(params)


def run_meta(
    scenario: Scenario,
    controller: Any,
    avoidance: Any = None,
    *,
    robot: RobotParams | None = None,
    lidar: LidarParams | None = None,
    sim: SimParams | None = None,
    faults: FaultParams | None = None,
    result: RunResult | None = None,
    source: str | None = None,
    model: Model | None = None,
) -> dict[str, Any]:
    """The record that rebuilds ``simulate(scenario, controller, avoidance, ...)``.

    Parameters
    ----------
    scenario : Scenario
        The world (one scenario for the batch).
    controller : Controller
        A registry controller (its ``name`` and its parameter sets are recorded).
    avoidance : Filter, optional
        A registry filter; the identity filter when omitted.
    robot, lidar, sim : optional
        The parameter sets of the run; SPEC defaults when omitted, as :func:`simulate`.
    faults : FaultParams, optional
        The run's sensor faults (SPEC §8); none when omitted.
    result : RunResult, optional
        The run: its backend (``"c"`` or ``"vm"``) is recorded so that the rerun steps the
        same code, and the time limit it ran to.
    source : str, optional
        Where the scenario came from (a shipped name or a file), for humans.
    model : Model, optional
        The model the run was simulated with; SPEC's when omitted.

    Returns
    -------
    dict
        JSON-ready: ``format``, ``toolbox_version``, ``scenario`` (:meth:`Scenario.to_dict`),
        ``scenario_source``, ``seed``, ``controller`` and ``filter`` (``name`` and
        ``params``), ``robot``, ``lidar``, ``sim``, ``faults``, ``model``
        (:data:`DEFAULT_MODEL` or ``"sha256:<model_key>"``).
    """
    sim = sim or SimParams()
    sim_dict = dataclasses.asdict(sim)
    if result is not None:
        sim_dict["backend"] = result.backend  # "auto" chose one; the rerun takes the same
    return {
        "format": FORMAT,
        "toolbox_version": toolbox_version(),
        "scenario": scenario.to_dict(),
        "scenario_source": source,
        "seed": scenario.seed,
        "controller": {
            "name": controller.name,
            "params": [dataclasses.asdict(p) for p in controller.params],
        },
        "filter": {
            "name": "none" if avoidance is None else avoidance.name,
            "params": None
            if avoidance is None
            else _params_dict(getattr(avoidance, "params", None)),
        },
        "robot": dataclasses.asdict(robot or RobotParams()),
        "lidar": dataclasses.asdict(lidar or LidarParams()),
        "sim": sim_dict,
        "faults": dataclasses.asdict(faults or FaultParams()),
        "model": _model_entry(check_model(model, "run_meta")),
    }


def _model_entry(model: Model) -> str:
    """The record's name of a model: :data:`DEFAULT_MODEL`, or its key."""
    key = model_key(model)
    return DEFAULT_MODEL if key == model_key(default_model()) else f"sha256:{key}"


def session_meta(stepper: Any, source: str | None = None) -> dict[str, Any]:
    """The record that rebuilds a live session of :class:`~toolbox.simulate.live.Stepper`.

    Parameters
    ----------
    stepper : Stepper
        The session, as it ran.
    source : str, optional
        Where its first scenario came from, for humans.

    Returns
    -------
    dict
        JSON-ready: :func:`run_meta` of its start configuration, ``format`` set to
        :data:`SESSION_FORMAT`, ``events`` (:attr:`Stepper.events`) and ``ticks``.

    Examples
    --------
    >>> import json
    >>> from toolbox.controllers import make_controller
    >>> from toolbox.simulate.live import Stepper
    >>> from toolbox.world import load_scenario
    >>> live = Stepper(load_scenario("open_field"), make_controller("p"))
    >>> live.set_target(1.0, 2.0)
    >>> _ = live.step()
    >>> meta = json.loads(json.dumps(session_meta(live)))
    >>> again = rebuild(meta).run()
    >>> differing(run_arrays(live.result()), run_arrays(again))
    ([], [])
    """
    scenario, controller, avoidance = stepper.initial
    meta = run_meta(
        scenario,
        controller,
        avoidance,
        robot=stepper.robot,
        lidar=stepper.lidar,
        sim=stepper.sim,
        result=stepper.result(),
        source=source,
    )
    meta["format"] = SESSION_FORMAT
    meta["events"] = list(stepper.events)
    meta["ticks"] = int(stepper.tick)
    return meta


def _from_dict(cls: type, data: Mapping[str, Any], who: str) -> Any:
    """A parameter dataclass from ``dataclasses.asdict`` output, nested sets included.

    A nested set (``zones``, ``robot``) is rebuilt as the class of the field's default.
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"{who} must be a table of {cls.__name__} fields, got {data!r}")
    default = cls()
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{who} has no {cls.__name__} field {unknown[0]!r}")
    kwargs = {}
    for key, value in data.items():
        inner = getattr(default, key)
        if dataclasses.is_dataclass(inner):
            kwargs[key] = _from_dict(type(inner), value, f"{who}.{key}")
        else:
            kwargs[key] = value
    return cls(**kwargs)


@dataclass(frozen=True, eq=False)
class Rebuilt:
    """The objects of a recorded run, ready to run again.

    Attributes
    ----------
    scenario : Scenario
    controller : Controller
    avoidance : Filter
    robot : RobotParams
    lidar : LidarParams
    sim : SimParams
    faults : FaultParams
        None in a record means none (records from before faults).
    version : str
        The toolbox version that recorded the run.
    model : Model, optional
        The model handed to :func:`rebuild` for a record of a user's model; None for SPEC's.
    events : tuple of dict
        A live session's events (:data:`SESSION_FORMAT`); empty for a run.
    ticks : int or None
        The ticks a live session ran; None for a run.
    """

    scenario: Scenario
    controller: Any
    avoidance: Any
    robot: RobotParams
    lidar: LidarParams
    sim: SimParams
    version: str
    faults: FaultParams = dataclasses.field(default_factory=FaultParams)
    model: Model | None = None
    events: tuple[dict[str, Any], ...] = ()
    ticks: int | None = None

    def run(self) -> RunResult:
        """Simulate the run again.

        Returns
        -------
        RunResult
            The run of :func:`toolbox.simulate.simulate` with the recorded scenario,
            controller, filter and parameter sets; for a live session, the session replayed
            tick by tick with its events (:func:`toolbox.simulate.live.replay`).
        """
        if self.ticks is not None:
            from toolbox.simulate.live import Stepper, replay

            live = Stepper(
                self.scenario,
                self.controller,
                self.avoidance,
                robot=self.robot,
                lidar=self.lidar,
                sim=self.sim,
            )
            return replay(live, self.events, self.ticks).result()
        return simulate(
            self.scenario,
            self.controller,
            self.avoidance,
            robot=self.robot,
            lidar=self.lidar,
            sim=self.sim,
            faults=self.faults,
            model=self.model,
        )


def rebuild(meta: Mapping[str, Any], *, model: Model | None = None) -> Rebuilt:
    """The objects of the run a :func:`run_meta` record describes.

    Parameters
    ----------
    meta : mapping
        The record, as :func:`run_meta` made it (after a JSON round trip).
    model : Model, optional
        The model of a record made with a user's model: it must be that model (its
        :func:`~toolbox.model.model_key` is checked against the record's). SPEC's when
        omitted, which a record of another model refuses.

    Returns
    -------
    Rebuilt
        The scenario, controller, filter, parameter sets and recording version of the run;
        :meth:`Rebuilt.run` runs it again.

    Raises
    ------
    ValueError
        On a record of another format, a missing entry, an unknown controller or filter, a
        parameter that is no field of its set or out of its range, or a record whose model
        is not ``model`` (SPEC's when omitted).
    """
    from toolbox.avoidance import make_filter
    from toolbox.controllers import CONTROLLERS, make_controller

    if not isinstance(meta, Mapping) or meta.get("format") not in (FORMAT, SESSION_FORMAT):
        found = meta.get("format") if isinstance(meta, Mapping) else meta
        raise ValueError(
            f"the run record must be of format {FORMAT!r}, got {found!r} (a live session's "
            f"is {SESSION_FORMAT!r})"
        )
    session = meta["format"] == SESSION_FORMAT
    if session and (
        not isinstance(meta.get("events"), list)
        or isinstance(meta.get("ticks"), bool)
        or not isinstance(meta.get("ticks"), int)
        or meta["ticks"] < 0
    ):
        raise ValueError("a session record needs a list of events and a count of ticks >= 0")
    missing = [
        k for k in ("scenario", "controller", "filter", "robot", "lidar", "sim") if k not in meta
    ]
    if missing:
        raise ValueError(f"the run record lacks {missing[0]!r}")
    recorded = meta.get("model", DEFAULT_MODEL)
    given = check_model(model, "rebuild")
    if recorded != _model_entry(given):
        if model is None:
            raise ValueError(
                f"the run was simulated with a model other than SPEC's (model {recorded!r:.30}"
                "...); a model is code the record cannot hold: rerun it from Python with "
                "toolbox.runfile.rebuild(meta, model=that_model)"
            )
        raise ValueError(
            f"the model passed in ({_model_entry(given)[:19]}...) is not the run's "
            f"({str(recorded)[:19]}...)"
        )
    try:
        scenario = Scenario(**meta["scenario"])
    except TypeError as exc:  # a key that is no Scenario field
        raise ValueError(f"the run record's scenario: {exc}") from None
    ctrl, filt = meta["controller"], meta["filter"]
    name = ctrl.get("name")
    if name not in CONTROLLERS:
        raise ValueError(
            f"the run record's controller must be one of {', '.join(CONTROLLERS)}, got {name!r}"
        )
    params_type = CONTROLLERS[name][1]
    sets = [_from_dict(params_type, p, "controller.params") for p in ctrl.get("params") or [{}]]
    sim = _from_dict(SimParams, meta["sim"], "sim")
    robot = _from_dict(RobotParams, meta["robot"], "robot")
    run_model = None if model is None else given
    controller = make_controller(
        name, sets[0] if len(sets) == 1 else sets, dt=sim.dt, robot=robot, model=run_model
    )
    avoidance = make_filter(filt.get("name"), robot=robot, model=run_model)
    if filt.get("params") is not None:
        params = _from_dict(type(avoidance.params), filt["params"], "filter.params")
        avoidance = make_filter(filt["name"], params, robot=robot, model=run_model)
    return Rebuilt(
        scenario=scenario,
        controller=controller,
        avoidance=avoidance,
        robot=robot,
        lidar=_from_dict(LidarParams, meta["lidar"], "lidar"),
        sim=sim,
        version=str(meta.get("toolbox_version", "unknown")),
        faults=_from_dict(FaultParams, meta.get("faults") or {}, "faults"),
        model=run_model,
        events=tuple(meta["events"]) if session else (),
        ticks=int(meta["ticks"]) if session else None,
    )


def differing(
    recorded: Mapping[str, NDArray[Any]], fresh: Mapping[str, NDArray[Any]]
) -> tuple[list[str], list[str]]:
    """Which arrays of two runs differ in any bit, and which were not compared.

    Parameters
    ----------
    recorded, fresh : mapping of str to ndarray
        :func:`run_arrays` of each (the record's :data:`META_KEY` is ignored).

    Returns
    -------
    differ : list of str
        Names whose dtype, shape or bytes differ, or that only one side has (``"name
        (only in the file)"``), sorted.
    skipped : list of str
        Wall-time arrays (:data:`WALL_TIME_FIELDS`), not compared, sorted.

    Examples
    --------
    >>> a = {"x": np.array([0.0, 1.0]), "y": np.arange(3)}
    >>> differing(a, {"x": np.array([-0.0, 1.0]), "y": np.arange(3)})  # -0.0 is another bit
    (['x'], [])
    """
    differ, skipped = [], []
    for key in sorted(set(recorded) | set(fresh)):
        if key == META_KEY:
            continue
        if key.rsplit(".", 1)[-1] in WALL_TIME_FIELDS and "memory." in key:
            skipped.append(key)
            continue
        if key not in fresh:
            differ.append(f"{key} (only in the file)")
            continue
        if key not in recorded:
            differ.append(f"{key} (only in the rerun)")
            continue
        a, b = np.asarray(recorded[key]), np.asarray(fresh[key])
        same = (
            a.dtype == b.dtype
            and a.shape == b.shape
            and np.ascontiguousarray(a).tobytes() == np.ascontiguousarray(b).tobytes()
        )
        if not same:
            differ.append(key)
    return differ, skipped
