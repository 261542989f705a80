"""The replay in a real browser: headless Chromium driven by Playwright.

Debian's ``chromium`` (``.ci/run`` installs it where it is missing) is launched by Playwright's
client with ``executable_path``; Playwright's own browser download is never used. The tests skip,
saying why, only when Playwright is not installed or the browser cannot be launched.

``ARBITER_SCREENSHOT=1`` makes the batch test also write the README's screenshot,
``docs/img/replay.png``; without it the screenshot goes to the test's temporary folder only,
so running the tests leaves the work tree as it was.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from toolbox.avoidance import make_filter
from toolbox.controllers import make_controller
from toolbox.replay import replay_data, replay_html
from toolbox.simulate import simulate
from toolbox.world import load_scenario

#: Launch options that work in a container without a display or a GPU, and keep the browser
#: off the network (no component updates, sync or QUIC).
CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
README_SCREENSHOT = Path(__file__).resolve().parents[2] / "docs" / "img" / "replay.png"
BACKGROUND = (255, 255, 255)
#: The grid lines' colour: a pixel of it is no sign of a robot or an obstacle.
GRID = (236, 239, 242)


#: The filters of the batch replay: PID beside itself under each (one robot per filter).
BATCH_FILTERS = ("none", "pf", "vfh", "qp", "dwa")


def _chromium() -> str | None:
    found = os.environ.get("ARBITER_CHROMIUM") or shutil.which("chromium")
    if found:
        return found
    return "/usr/bin/chromium" if Path("/usr/bin/chromium").is_file() else None


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="playwright is not installed (pip install -e '.[dev]')"
    )
    executable = _chromium()
    if executable is None:
        pytest.skip("no chromium on this machine (.ci/run installs Debian's chromium package)")
    manager = sync_api.sync_playwright().start()
    try:
        try:
            browser = manager.chromium.launch(
                executable_path=executable, args=list(CHROMIUM_ARGS), timeout=30_000
            )
        except Exception as exc:  # the browser is there but cannot start here
            pytest.skip(f"chromium at {executable} cannot be launched: {exc}".splitlines()[0])
        yield browser
        browser.close()
    finally:
        manager.stop()


@pytest.fixture(scope="module")
def batch_runs():
    """PID through the slalom under five filters: five runs of one world."""
    scenario = load_scenario("slalom")
    return [simulate(scenario, make_controller("pid"), make_filter(f)) for f in BATCH_FILTERS]


class Page:
    """A replay opened in a fresh page, with every console error and page error collected."""

    def __init__(self, browser, html: str, folder: Path, **context) -> None:
        path = folder / "replay.html"
        path.write_text(html, encoding="utf-8")
        self.context = browser.new_context(**context)
        self.page = self.context.new_page()
        self.errors: list[str] = []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        # Anything but the file itself would be a fetch from outside: refuse and record it.
        self.requests: list[str] = []

        def route(r) -> None:
            if r.request.url == path.as_uri():
                r.continue_()
            else:
                self.requests.append(r.request.url)
                r.abort()

        self.page.route("**/*", route)
        self.page.goto(path.as_uri())
        self.page.wait_for_function("window.replay !== undefined")

    def text(self, selector: str) -> str:
        return self.page.locator(selector).text_content().strip()

    def pixel(self, x_m: float, y_m: float) -> tuple[int, int, int]:
        """The canvas colour at a point of the world [m]."""
        return tuple(
            self.page.evaluate(
                """([x, y]) => {
                    const c = document.getElementById('view');
                    const [px, py] = window.replay.toPixel(x, y);
                    const d = c.getContext('2d').getImageData(Math.round(px), Math.round(py), 1, 1);
                    return [d.data[0], d.data[1], d.data[2]];
                }""",
                [x_m, y_m],
            )
        )

    def background_share(self) -> float:
        return self.page.evaluate(
            """() => {
                const c = document.getElementById('view');
                const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
                let bg = 0;
                for (let i = 0; i < d.length; i += 4) {
                    if (d[i] === 255 && d[i + 1] === 255 && d[i + 2] === 255) bg++;
                }
                return bg / (d.length / 4);
            }"""
        )

    def close(self) -> None:
        self.context.close()


@pytest.fixture
def open_page(browser, tmp_path):
    pages: list[Page] = []

    def opener(html: str, **context) -> Page:
        pages.append(Page(browser, html, tmp_path, **context))
        return pages[-1]

    yield opener
    for p in pages:
        p.close()


def _pose_text(state) -> str:
    x, y, theta = state[:3]
    return f"x {x:.3f} m, y {y:.3f} m, θ {theta:.3f} rad"


def test_a_replay_draws_the_run_and_ends_on_its_outcome_and_final_pose(open_page, slalom_run):
    page = open_page(replay_html(slalom_run), viewport={"width": 1200, "height": 760})
    # The robot at its start and every obstacle are drawn where the world puts them; the
    # rest of the canvas is mostly background (a canvas never cleared would fail this).
    start = slalom_run.states[0, 0]
    assert page.pixel(start[0], start[1]) not in (BACKGROUND, GRID)
    for x, y, _ in slalom_run.obstacles:
        assert sum(page.pixel(x, y)) < 300  # the obstacles' dark fill
    assert 0.3 < page.background_share() < 0.99
    assert page.text("#outcome-0") == "running"
    end = int(slalom_run.end_tick[0])
    page.page.keyboard.press("End")
    assert page.text("#outcome-0") == slalom_run.outcome[0]
    assert page.text("#pose-0") == _pose_text(slalom_run.states[end, 0])
    assert page.text("#f-outcome") == f"{slalom_run.outcome[0]} at {end * slalom_run.dt:.2f} s"
    final = slalom_run.states[end, 0]
    assert page.pixel(final[0], final[1]) not in (BACKGROUND, GRID)  # drawn where it ended
    assert page.text("#time").endswith(f"{end * slalom_run.dt:.2f} s / {end * slalom_run.dt:.2f} s")
    assert page.errors == [] and page.requests == []


def test_the_scrubber_seeks_and_the_controls_play_at_every_speed(open_page, slalom_run):
    page = open_page(replay_html(slalom_run), viewport={"width": 1000, "height": 700})
    scrub = page.page.locator("#scrub")
    frames = page.page.evaluate("window.replay.frames")
    assert scrub.get_attribute("max") == str(frames - 1)
    scrub.fill(str(frames - 1))  # as a user drags it to the end
    assert page.text("#outcome-0") == slalom_run.outcome[0]
    assert page.text("#pose-0") == _pose_text(slalom_run.states[int(slalom_run.end_tick[0]), 0])
    scrub.fill("0")
    assert page.text("#outcome-0") == "running"
    assert page.text("#pose-0") == _pose_text(slalom_run.states[0, 0])
    options = page.page.locator("#speed option").evaluate_all("o => o.map(x => Number(x.value))")
    assert options == [0.25, 0.5, 1, 2, 4, 8]
    page.page.select_option("#speed", "8")
    assert page.page.evaluate("window.replay.speed()") == 8
    page.page.keyboard.press("-")
    assert page.page.evaluate("window.replay.speed()") == 4
    page.page.click("#play")
    page.page.wait_for_function("window.replay.frame() > 10", timeout=5000)
    assert page.text("#play") == "Pause"
    page.page.keyboard.press(" ")
    assert not page.page.evaluate("window.replay.playing()")
    shown = page.page.evaluate("window.replay.frame()")
    page.page.keyboard.press("ArrowRight")
    assert page.page.evaluate("window.replay.frame()") == shown + 1
    keys = page.text("#keys")
    for key in ("Space", "Home", "End", "←", "→", "+", "-"):
        assert key in keys
    # The panel shows the filter's internals: the safety filter's status and active rows.
    assert page.text("#filter-status") in {"nominal", "solved", "slack", "stop", "backtracked"}
    assert page.text("#filter-active").endswith("rows")
    assert page.errors == [] and page.requests == []


def test_a_batch_replay_has_one_legend_entry_per_robot(open_page, batch_runs, tmp_path):
    labels = [f"pid/{f}" for f in BATCH_FILTERS]
    html = replay_html(batch_runs, labels=labels, title="slalom: PID under five filters")
    page = open_page(html, viewport={"width": 1280, "height": 760})
    entries = page.page.locator(".legend-entry")
    assert entries.count() == len(batch_runs)
    assert entries.locator(".name").all_text_contents() == labels
    # Mid-run, as the README shows it; the VFH robot in focus shows its histogram.
    page.page.evaluate("window.replay.seek(Math.round(window.replay.frames * 0.3))")
    page.page.keyboard.press(str(BATCH_FILTERS.index("vfh") + 1))
    assert page.text("#focus-title") == "Focus: pid/vfh"
    assert page.page.locator("#histogram-wrap").is_visible()
    drawn = page.page.evaluate(
        """() => { const c = document.getElementById('histogram');
                   const w = document.getElementById('histogram-wrap');
                   const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
                   let ink = 0;
                   for (let i = 0; i < d.length; i += 4) { if (d[i] < 200) ink++; }
                   return [c.width / w.clientWidth, ink]; }"""
    )
    assert drawn[0] == 1 and drawn[1] > 100  # sized to its box, bars and labels drawn
    assert page.text("#filter-gap")
    shot = tmp_path / "replay.png"
    page.page.screenshot(path=str(shot))
    assert shot.stat().st_size > 10_000
    if os.environ.get("ARBITER_SCREENSHOT") == "1":
        README_SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(shot, README_SCREENSHOT)
    page.page.keyboard.press("End")
    for i, run in enumerate(batch_runs):
        end = int(run.end_tick[0])
        assert page.text(f"#outcome-{i}") == run.outcome[0]
        assert page.text(f"#pose-{i}") == _pose_text(run.states[end, 0])
    assert page.errors == [] and page.requests == []


def test_the_canvas_is_sharp_at_any_density_and_follows_the_window(open_page, slalom_run):
    page = open_page(
        replay_html(slalom_run), viewport={"width": 1200, "height": 800}, device_scale_factor=2
    )

    def sizes():
        return page.page.evaluate(
            """() => { const c = document.getElementById('view');
                       return [c.width, c.height, c.clientWidth, c.clientHeight]; }"""
        )

    w, h, cw, ch = sizes()
    assert (w, h) == (2 * cw, 2 * ch)  # one canvas pixel per device pixel
    page.page.set_viewport_size({"width": 640, "height": 900})  # a narrow window
    page.page.wait_for_function(f"document.getElementById('view').clientWidth < {cw}")
    w2, h2, cw2, ch2 = sizes()
    assert (w2, h2) == (2 * cw2, 2 * ch2) and cw2 < cw
    box = page.page.locator("#view").bounding_box()
    panel = page.page.locator(".panel").bounding_box()
    assert box["x"] + box["width"] <= 640 and panel["y"] >= box["y"] + box["height"]  # stacked
    start = slalom_run.states[0, 0]
    assert page.pixel(start[0], start[1]) not in (BACKGROUND, GRID)  # redrawn at the new size
    assert np.isclose(page.page.evaluate("window.devicePixelRatio"), 2.0)
    assert page.errors == [] and page.requests == []


def test_the_panel_shows_the_state_machines_mode_and_the_mpcs_plan(open_page):
    from toolbox.controllers.state_machine import Mode

    run = simulate(load_scenario("goal_behind"), make_controller("sm"))
    page = open_page(replay_html(run), viewport={"width": 1100, "height": 700})
    ticks = page.page.evaluate("JSON.parse(document.getElementById('replay-data').textContent)")[
        "frame_ticks"
    ]
    seen = set()
    for frame in (1, len(ticks) // 2):
        page.page.evaluate(f"window.replay.seek({frame})")
        mode = Mode(int(run.controller_memory["mode"][ticks[frame], 0])).name
        assert page.text("#controller-mode") == mode
        seen.add(mode)
    assert seen == {"TURN", "DRIVE"}  # the goal is behind: it turns, then drives
    mpc = simulate(load_scenario("open_field"), make_controller("mpc"))
    page = open_page(replay_html(mpc), viewport={"width": 1100, "height": 700})
    page.page.evaluate("window.replay.seek(5)")
    horizon = mpc.controller_memory["plan_x"].shape[2]
    assert page.text("#controller-plan").startswith(f"{horizon} steps to (")
    assert page.text("#controller-status") == "solved"
    assert page.errors == [] and page.requests == []


def test_a_replay_draws_polygons_walls_maps_and_movers_where_they_are(open_page):
    # Points inside each geometry are drawn dark (a world of circles drew nothing there).
    dark = lambda rgb: sum(rgb) < 400  # noqa: E731
    office = simulate(load_scenario("office"), make_controller("pid"), make_filter("qp"))
    page = open_page(replay_html(office), viewport={"width": 1200, "height": 800})
    assert dark(page.pixel(4.05, 1.0))  # the wall between the first two south rooms
    assert dark(page.pixel(1.0, 3.45))  # the corridor's south wall, beside the door
    assert not dark(page.pixel(1.95, 3.45))  # the door itself is open
    assert page.errors == []
    world = load_scenario("polygons")
    run = simulate(world, make_controller("pid"), make_filter("qp"))
    page = open_page(replay_html(run), viewport={"width": 1200, "height": 800})
    assert dark(page.pixel(2.3, 1.5))  # the L's upright
    assert dark(page.pixel(6.0, 1.0))  # the star's centre
    assert not dark(page.pixel(8.0, -1.6))  # inside the C's opening
    world = load_scenario("corridor_crossing")
    run = simulate(world, make_controller("pid"), make_filter("qp"))
    page = open_page(replay_html(run), viewport={"width": 1200, "height": 800})
    assert dark(page.pixel(2.0, 1.0)) and dark(page.pixel(4.6, 2.0))  # walls
    # The first mover starts at (4, -3): drawn there at frame 0, gone from there later.
    assert sum(page.pixel(4.0, -3.0)) < 600  # the mover's grey
    frame = page.page.evaluate("Math.round(window.replay.frames / 2)")
    page.page.evaluate(f"window.replay.seek({frame})")
    assert sum(page.pixel(4.0, -3.0)) > 700  # background or grid line
    # ... and drawn where its path puts it at that frame's time.
    assert page.page.evaluate("window.replay.frame()") == frame
    t = replay_data(run)["frame_ticks"][frame] * run.dt
    x, y, _ = world.movers[0].circle(t)
    assert sum(page.pixel(x, y)) < 600
    assert page.errors == [] and page.requests == []
