"""The closed loop of SPEC §7 for one robot, one tick per call: the live page's loop.

:class:`Stepper` composes the stages :func:`~toolbox.simulate.simulate` composes (the scan
schedule of :class:`~toolbox.simulate.scans._Scanner`, the tick's CasADi Functions of
:mod:`toolbox.simulate.tick`, the filter's ``step``, the collision and divergence checks of
:class:`~toolbox.simulate.batch._Batch`) for a batch of one, but hands control back after
every tick, so that the target, the controller, the filter, their gains and the world can
change between ticks. Left alone it runs what ``simulate`` runs, bit for bit, until the run
ends (the tests hold it to that).

Every change is recorded as an event with the tick it was made before (:attr:`Stepper.events`,
JSON-ready), so a live session is a start configuration and an event list, and
:func:`replay` runs it again offline, bit for bit (``arbiter rerun``).

Live, a run does not time out or stall: reaching the target holds the robot until a new
target is set, and a collision or divergence holds it until a reset.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance.base import PassThrough
from toolbox.controllers.base import clamp
from toolbox.model import check_model
from toolbox.params import FaultParams, LidarParams, RobotParams, SimParams
from toolbox.sensors import Scan
from toolbox.simulate.batch import _Batch
from toolbox.simulate.checks import _check_filter_matches, _check_step_size, _check_types
from toolbox.simulate.result import OUTCOMES, RunResult
from toolbox.simulate.scans import _Scanner
from toolbox.simulate.tick import _tick_functions
from toolbox.trajectories import lookahead_index
from toolbox.world import Scenario, validate_scenario

__all__ = ["EVENT_KINDS", "Stepper", "replay"]

#: The kinds of a recorded event: a new target, a new configuration, a reset to the start.
EVENT_KINDS = ("target", "config", "reset")
_OUTCOME_CODE = {name: i for i, name in enumerate(OUTCOMES)}


def _params(obj: Any) -> dict[str, Any] | None:
    params = getattr(obj, "params", None)
    if params is None:
        return None
    if isinstance(params, (list, tuple)):  # a controller's parameter sets
        return dataclasses.asdict(params[0])
    return dataclasses.asdict(params)


class Stepper:
    """The closed loop of SPEC §7 for one robot, one :meth:`step` per tick.

    Parameters
    ----------
    scenario : Scenario
        The world, the start and the first target (its goal, or its path).
    controller : Controller
        From :func:`toolbox.controllers.make_controller`, one gain set.
    avoidance : Filter, optional
        From :func:`toolbox.avoidance.make_filter`; the identity filter when omitted.
    robot : RobotParams, optional
        SPEC defaults when omitted.
    lidar : LidarParams, optional
        SPEC defaults when omitted.
    sim : SimParams, optional
        Tick and backend; SPEC defaults when omitted.

    Attributes
    ----------
    tick : int
        Ticks run so far, over resets and changes.
    outcome : str
        ``running``, ``goal`` (held at the target), ``collision`` or ``diverged``.
    events : list of dict
        Each change made: ``{"tick": k, "kind": KIND, ...}``, JSON-ready.

    Examples
    --------
    >>> from toolbox.controllers import make_controller
    >>> from toolbox.world import load_scenario
    >>> live = Stepper(load_scenario("open_field"), make_controller("p"))
    >>> live.set_target(1.0, 0.0)
    >>> while live.outcome == "running":
    ...     _ = live.step()
    >>> live.outcome, bool(np.hypot(*(live.state[:2] - [1.0, 0.0])) < 0.15)
    ('goal', True)
    """

    def __init__(
        self,
        scenario: Scenario,
        controller: Any,
        avoidance: Any = None,
        *,
        robot: RobotParams | None = None,
        lidar: LidarParams | None = None,
        sim: SimParams | None = None,
    ) -> None:
        self.robot = robot or RobotParams()
        self.lidar = lidar or LidarParams()
        self.sim = sim or SimParams()
        self.model = check_model(None, "Stepper")
        self.tick = 0
        self.events: list[dict[str, Any]] = []
        self._rows: list[NDArray[np.float64]] = []  # per tick: target, raw, filtered, command
        self._states: list[NDArray[np.float64]] = []
        self._outcomes: list[int] = []
        self._scan_ticks: list[int] = []
        self._controller = controller
        #: The start configuration, which a session's record begins with.
        self.initial = (scenario, controller, PassThrough() if avoidance is None else avoidance)
        self._configure(scenario, controller, PassThrough() if avoidance is None else avoidance)
        self._start()
        self._states.append(self.x[0].copy())

    # ------------------------------------------------------------------ configuration

    def _configure(self, scenario: Scenario, controller: Any, avoidance: Any) -> None:
        """Check and take a world, controller and filter; the loop's Functions for them."""
        sim, robot = self.sim, self.robot
        _check_types(scenario, controller, avoidance, robot, sim, self.lidar, FaultParams())
        one = getattr(controller, "batch_size", None) in (None, 1)
        if isinstance(scenario, Sequence) or not one:
            raise ValueError("Stepper runs one robot: one scenario and one gain set")
        if abs(controller.dt - sim.dt) > 1e-12:
            raise ValueError(
                f"controller {controller.name!r} is discretised for dt={controller.dt!r}, "
                f"the loop runs at dt={sim.dt!r}"
            )
        _check_filter_matches(avoidance, [robot], sim.dt)
        _check_step_size(sim.dt, [robot])
        validate_scenario(scenario, robot)
        if scenario.path is not None and hasattr(controller, "with_path"):
            controller = controller.with_path(scenario.path)
        self.scenario, self.controller, self.avoidance = scenario, controller, avoidance
        self.symbolic = hasattr(controller, "law_key")
        self.fused = self.symbolic and isinstance(avoidance, PassThrough)
        self.fns = _tick_functions(
            controller if self.symbolic else None,
            sim.dt,
            sim.clamp_before_filter,
            sim.backend,
            self.model,
        )
        self.limits = np.array([[robot.v_max, robot.omega_max]])
        self.p_model = np.array([robot.model_parameters])
        self.obstacles = scenario.obstacles
        scan_every = round(1.0 / (self.lidar.rate * sim.dt))
        rngs = [np.random.default_rng(scenario.seed)] if self.lidar.noise_std > 0 else None
        self.scanner = _Scanner(
            self.obstacles, self.lidar, rngs, max(scan_every, 1), True, False, sim.dt
        )
        self.batch = _Batch(
            size=1,
            ticks=0,
            start=np.zeros((1, 5)),
            goals=np.zeros((1, 2)),
            p_model=self.p_model,
            limits=self.limits,
            radius=np.array([robot.robot_radius]),
            tolerance=np.array([robot.goal_tolerance]),
            limit_ticks=np.zeros(1, dtype=int),
            obstacles=self.obstacles,
            path=None,
            lookahead=np.array([scenario.lookahead]),
            window=1,
            sim=sim,
            scanner=self.scanner,
        )
        self._bind()

    def _bind(self) -> None:
        """The mapped Functions of a batch of one, their constant inputs filled."""
        self.pre = self.fns.mapped("fused" if self.fused else "pre", 1) if self.symbolic else None
        self.post = None if self.fused else self.fns.mapped("post", 1)
        if self.symbolic:
            g = self.controller.gain_matrix
            self.gains = np.ascontiguousarray(np.broadcast_to(g, (1, g.shape[-1])))
        for fn in (self.pre, self.post):
            if fn is None:
                continue
            for name, value in (("limits", self.limits), ("p", self.p_model)):
                if name in fn.inputs:
                    fn.inputs[name][...] = value
            if "gains" in fn.inputs:
                fn.inputs["gains"][...] = self.gains

    def _start(self) -> None:
        """The robot at rest at the scenario's start; fresh memories; its first target."""
        self.x = np.zeros((1, 5))
        self.x[0, :3] = self.scenario.start
        self._init_controller()
        self.f_mem = self.avoidance.init(1)
        self.path = self.scenario.path
        self.index = np.zeros(1, dtype=int)
        self.goal = np.array([self.scenario.final_point], dtype=float)
        self.outcome = "running"
        if np.hypot(*(self.goal[0] - self.x[0, :2])) < self.robot.goal_tolerance:
            self.outcome = "goal"
        self.scanner.first(self.x)
        self.last = np.zeros((4, 2))  # target, raw, filtered, command of the last tick

    def _init_controller(self) -> None:
        if self.symbolic:
            self.memory = self.controller.pack(self.controller.init(1), 1)
            self.c_mem = None
        else:
            self.memory = np.zeros((1, 0))
            self.c_mem = self.controller.init(1)

    def _record(self, kind: str, **payload: Any) -> None:
        self.events.append({"tick": self.tick, "kind": kind, **payload})

    def set_target(self, x: float, y: float) -> None:
        """Steer to the point ``(x, y)`` from the next tick on (a path is dropped).

        Parameters
        ----------
        x, y : float
            The target [m], finite and within ``SimParams.position_bound``.

        Raises
        ------
        ValueError
            On a value that is not a finite number within the bound.
        """
        point = []
        for name, value in (("x", x), ("y", y)):
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float, np.floating, np.integer))
                or not math.isfinite(value)
                or abs(value) > self.sim.position_bound
            ):
                raise ValueError(
                    f"target {name} must be a finite number of metres within "
                    f"±{self.sim.position_bound:g}, got {value!r}"
                )
            point.append(float(value))
        self._record("target", x=point[0], y=point[1])
        self.path = None
        self.goal = np.array([point])
        if self.outcome == "goal":
            self.outcome = "running"

    def configure(
        self,
        *,
        scenario: Scenario | None = None,
        controller: Any = None,
        avoidance: Any = None,
    ) -> None:
        """Change the world, the controller or the filter between two ticks.

        A new scenario starts its run (as :meth:`reset`); a new controller starts with a
        fresh memory, unless it is the same law with other gains (its memory carries on);
        a new filter starts with a fresh memory. The robot's state carries on otherwise.

        Parameters
        ----------
        scenario : Scenario, optional
            The new world and task.
        controller : Controller, optional
            The new controller (one gain set).
        avoidance : Filter, optional
            The new filter.

        Raises
        ------
        ValueError, TypeError
            As :func:`~toolbox.simulate.simulate` refuses them; nothing changes then.
        """
        old = (self.scenario, self.controller, self.avoidance, self.scanner, self.batch)
        new_s = self.scenario if scenario is None else scenario
        new_c = self._controller if controller is None else controller
        new_f = self.avoidance if avoidance is None else avoidance
        try:
            self._configure(new_s, new_c, new_f)
        except BaseException:
            # Refused (or failed while building): everything as it was.
            self._configure(old[0], self._controller, old[2])
            self.scanner, self.batch = old[3], old[4]
            raise
        same_law = controller is None or (
            self.symbolic
            and getattr(old[1], "law_key", None) == getattr(self.controller, "law_key", "")
        )
        self._controller = new_c
        self._record(
            "config",
            scenario=None if scenario is None else scenario.to_dict(),
            controller=None
            if controller is None
            else {"name": controller.name, "params": _params(controller)},
            filter=None
            if avoidance is None
            else {"name": avoidance.name, "params": _params(avoidance)},
        )
        if scenario is not None:
            self._start()
            return
        # The held scan, the target and the state carry on.
        self.scanner.latest, self.scanner.scan = old[3].latest, old[3].scan
        if not same_law:
            self._init_controller()
        if avoidance is not None:
            self.f_mem = self.avoidance.init(1)

    def reset(self) -> None:
        """The robot back at rest at the scenario's start, its memories fresh."""
        self._record("reset")
        self._start()

    # ------------------------------------------------------------------ the tick

    @property
    def state(self) -> NDArray[np.float64]:
        """``[x, y, θ, v, ω]`` now, shape (5,)."""
        return np.array(self.x[0])

    @property
    def target(self) -> NDArray[np.float64]:
        """The point steered to next [m], shape (2,): the target, or the path's look-ahead."""
        if self.path is not None:
            return np.array(self.path[self.index[0]])
        return np.array(self.goal[0])

    @property
    def scan(self) -> Scan | None:
        """The held LiDAR scan (a batch of one)."""
        return self.scanner.scan

    def step(self) -> str:
        """Run one tick of SPEC §7 (a held robot's clock runs, it stays where it is).

        Returns
        -------
        str
            The outcome after the tick.
        """
        k = self.tick
        x = self.x
        if self.outcome != "running":
            self.tick += 1
            if k % self.scanner.every == 0:
                self.scanner.at(k, x)
                self._scan_ticks.append(k)
            self.last = np.zeros((4, 2))
            self.last[0] = self.goal[0] if self.path is None else self.path[self.index[0]]
            self._log()
            return self.outcome
        scan = self.scanner.at(k, x)
        if k % self.scanner.every == 0:
            self._scan_ticks.append(k)
        if self.path is not None:
            self.index = lookahead_index(self.path, x, self.index, self.batch.lookahead)
            target = self.path[self.index]
            goal = self.path[-1:]
        else:
            target = goal = self.goal
        if self.symbolic:
            pre = self.pre
            assert pre is not None
            pre.inputs["x"][...] = x
            pre.inputs["memory"][...] = self.memory
            pre.inputs["target"][...] = target
            if "goal" in pre.inputs:
                pre.inputs["goal"][...] = goal
            pre.evaluate()
            raw, seen = np.array(pre.outputs["raw"]), pre.outputs["seen"]
            mem_next = np.array(pre.outputs["memory_next"])
        else:
            raw, self.c_mem = self.controller.step(x, target, self.c_mem)
            seen = clamp(raw, self.limits[:, 0], self.limits[:, 1])
            if not self.sim.clamp_before_filter:
                seen = raw
            mem_next = self.memory
        if self.fused:
            assert self.pre is not None
            filtered, post = np.array(seen), self.pre.outputs
        else:
            assert self.post is not None
            filtered, self.f_mem = self.avoidance.step(np.array(seen), scan, x, target, self.f_mem)
            self.post.inputs["filtered"][...] = filtered
            self.post.inputs["x"][...] = x
            self.post.inputs["goal"][...] = goal
            self.post.evaluate()
            post = self.post.outputs
        command, new_x = np.array(post["command"]), np.array(post["x_next"])
        d_goal = float(post["d_goal"][0, 0])
        self.tick += 1
        outcome = "running"
        div = self.batch.diverged(raw, None if self.fused else filtered, new_x, slice(None))
        if div is not None and bool(div[0][0]):
            raw, filtered, command = np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2))
            new_x, mem_next, outcome = x, self.memory, "diverged"
        elif self.obstacles.shape[0] and self.batch.clearance(new_x, slice(None))[0] < 0:
            outcome = "collision"  # SPEC §7's collision check, on the new state
        elif d_goal < self.robot.goal_tolerance and (
            self.path is None or self.index[0] == self.path.shape[0] - 1
        ):
            outcome = "goal"
        self.x, self.memory, self.outcome = new_x, mem_next, outcome
        self.last = np.stack([target[0], raw[0], filtered[0], command[0]])
        self._log()
        return outcome

    def _log(self) -> None:
        self._rows.append(self.last.copy())
        self._states.append(self.x[0].copy())
        self._outcomes.append(_OUTCOME_CODE[self.outcome])

    # ------------------------------------------------------------------ records

    def config(self) -> dict[str, Any]:
        """What runs now: scenario name, controller and filter names and their gains.

        Returns
        -------
        dict
            ``scenario``, ``controller``, ``filter``, ``gains`` (the controller's parameter
            set as a dict), ``filter_params`` (the filter's, or None).
        """
        return {
            "scenario": self.scenario.name,
            "controller": self.controller.name,
            "filter": self.avoidance.name,
            "gains": _params(self.controller),
            "filter_params": _params(self.avoidance),
        }

    def result(self) -> RunResult:
        """The session so far as a run of one robot (logs of every tick, no memories).

        ``states[k + 1]`` is the state after tick ``k``; a reset or a new scenario between
        ticks is an event (:attr:`events`), not a tick. ``outcome`` is the outcome now and
        ``end_tick`` the ticks run; ``controller_memory`` holds the outcome after each tick
        as ``outcome_code`` (into :data:`~toolbox.simulate.OUTCOMES`).

        Returns
        -------
        RunResult
            A batch of one.
        """
        rows = np.array(self._rows).reshape(-1, 1, 4, 2)
        t = np.arange(len(self._states), dtype=float) * self.sim.dt
        scan = self.scanner.final(self.x)
        return RunResult(
            t=t,
            states=np.array(self._states).reshape(-1, 1, 5),
            targets=rows[:, :, 0],
            commands_raw=rows[:, :, 1],
            commands_filtered=rows[:, :, 2],
            commands=rows[:, :, 3],
            controller_memory={"outcome_code": np.array(self._outcomes, dtype=np.int8)[:, None]},
            filter_memory={},
            target_index=np.zeros((rows.shape[0], 1), dtype=int),
            scan_ticks=np.array(self._scan_ticks, dtype=int),
            scans=None,
            final_scan=scan,
            outcome=np.array([self.outcome]),
            end_tick=np.array([self.tick]),
            obstacles=self.obstacles,
            goals=self.goal.copy(),
            robot_radius=np.array([self.robot.robot_radius]),
            limits=self.limits,
            clamp_before_filter=self.sim.clamp_before_filter,
            tick_seconds=np.zeros(self.tick),
            scenario_names=(self.scenario.name,),
            controller=str(self.controller.name),
            filter=str(self.avoidance.name),
            dt=self.sim.dt,
            range_max=self.lidar.range_max,
            backend=self.fns.path,
        )


def replay(
    stepper: Stepper,
    events: Sequence[Mapping[str, Any]],
    ticks: int,
) -> Stepper:
    """Run a recorded session again: its events at their ticks, ``ticks`` ticks in all.

    Parameters
    ----------
    stepper : Stepper
        A fresh stepper built from the session's start configuration.
    events : sequence of mapping
        :attr:`Stepper.events` of the session (after a JSON round trip), ticks ascending.
    ticks : int
        Ticks the session ran.

    Returns
    -------
    Stepper
        ``stepper``, run; its :meth:`~Stepper.result` is the session's, bit for bit.

    Raises
    ------
    ValueError
        On an event of an unknown kind, out of order or beyond ``ticks``.
    """
    from toolbox.avoidance import make_filter
    from toolbox.controllers import CONTROLLERS, make_controller
    from toolbox.runfile import _from_dict

    last = 0
    for i, event in enumerate(events):
        if not isinstance(event, Mapping) or event.get("kind") not in EVENT_KINDS:
            raise ValueError(f"events[{i}] must have a kind of {', '.join(EVENT_KINDS)}")
        k = event.get("tick")
        if isinstance(k, bool) or not isinstance(k, int) or not last <= k <= ticks:
            raise ValueError(f"events[{i}].tick must be an integer in [{last}, {ticks}], got {k!r}")
        while stepper.tick < k:
            stepper.step()
        last = k
        kind = event["kind"]
        if kind == "target":
            stepper.set_target(event["x"], event["y"])
        elif kind == "reset":
            stepper.reset()
        else:
            changes: dict[str, Any] = {}
            if event.get("scenario") is not None:
                changes["scenario"] = Scenario(**event["scenario"])
            c = event.get("controller")
            if c is not None:
                params = _from_dict(CONTROLLERS[c["name"]][1], c["params"] or {}, "controller")
                changes["controller"] = make_controller(c["name"], params, dt=stepper.sim.dt)
            f = event.get("filter")
            if f is not None:
                filt = make_filter(f["name"])
                if f.get("params") is not None:
                    filt = make_filter(f["name"], _from_dict(type(filt.params), f["params"], "f"))
                changes["avoidance"] = filt
            stepper.configure(**changes)
    while stepper.tick < ticks:
        stepper.step()
    return stepper
