"""Replays of a comparison's runs: each run again with its scans logged, one page per world."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from toolbox.params import SimParams, ZoneParams
from toolbox.replay.page import replay_html
from toolbox.world import Scenario

if TYPE_CHECKING:
    from toolbox.compare import Comparison
    from toolbox.reporting import Replay


def comparison_replays(
    worlds: Sequence[Scenario],
    comparison: Comparison,
    controller: str,
    filter: str,
    zones: ZoneParams | None = None,
) -> dict[str, Replay]:
    """Per world, one controller under every filter and every controller under one filter.

    A comparison's runs do not record their scans; these combinations run again with them
    (the same runs: the scans are only logged), and a run whose outcome differs from the
    comparison's is an error, not a replay.

    Parameters
    ----------
    worlds : sequence of Scenario
        The worlds of the comparison, in its order.
    comparison : Comparison
        From :func:`toolbox.compare.compare` with registry names.
    controller : str
        The controller shown under every filter.
    filter : str
        The filter shown behind every controller.
    zones : ZoneParams, optional
        The zones drawn; SPEC's when omitted.

    Returns
    -------
    dict of str to Replay
        ``replay_<world>_filters.html`` and ``replay_<world>_controllers.html`` per world.

    Raises
    ------
    ValueError
        When the worlds are not the comparison's, or ``controller`` or ``filter`` is not one
        of it.
    RuntimeError
        When a run again does not end as the comparison's did.
    """
    from toolbox.compare import compare
    from toolbox.reporting import Replay

    names = tuple(w.name for w in worlds)
    if names != comparison.scenarios:
        raise ValueError(
            f"comparison_replays: worlds={list(names)}; allowed: the comparison's worlds "
            f"{list(comparison.scenarios)}"
        )
    if controller not in comparison.controllers:
        raise ValueError(
            f"comparison_replays: controller={controller!r}; allowed: "
            f"{list(comparison.controllers)}"
        )
    if filter not in comparison.filters:
        raise ValueError(
            f"comparison_replays: filter={filter!r}; allowed: {list(comparison.filters)}"
        )
    sim = SimParams(record_scans=True)
    by_filter = compare(list(worlds), [controller], list(comparison.filters), sim=sim)
    by_controller = compare(list(worlds), list(comparison.controllers), [filter], sim=sim)
    replays: dict[str, Replay] = {}
    for i, w in enumerate(comparison.scenarios):
        for kind, rerun, pairs in (
            ("filters", by_filter, [(controller, f) for f in comparison.filters]),
            ("controllers", by_controller, [(c, filter) for c in comparison.controllers]),
        ):
            runs = [rerun.results[pair].robot(i) for pair in pairs]
            for (c, f), run in zip(pairs, runs, strict=True):
                if run.outcome[0] != comparison.metrics[(c, f)]["outcome"][i]:
                    raise RuntimeError(f"the replay of {c}/{f} on {w} is not the comparison's run")
            caption = (
                f"{w}: {controller} under every filter"
                if kind == "filters"
                else f"{w}: every controller under {filter}"
            )
            replays[f"replay_{w}_{kind}.html"] = Replay(
                caption,
                replay_html(
                    runs,
                    path=worlds[i].path,
                    zones=zones,
                    labels=[f"{c}/{f}" for c, f in pairs],
                    title=caption,
                ),
            )
    return replays
