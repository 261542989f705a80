"""`arbiter serve`: the live loop's server, its JSON API, WebSocket and page (SPEC §11).

The server runs as a subprocess started as a user starts it (``--port 0``; the URL is the
first line on stdout). The browser tests drive Debian's Chromium through Playwright's client
(``executable_path``, as tests/replay/test_replay_browser.py does: no browser download) and
skip, saying why, only where Playwright or Chromium is missing.
"""

from __future__ import annotations

import asyncio
import io
import json
import math
import os
import shutil
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from toolbox.cli import main
from toolbox.runfile import META_KEY, differing, rebuild, run_arrays

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """A server as a user starts it; its stderr must hold no traceback when it is stopped."""
    out = tmp_path_factory.mktemp("sessions")
    log = out.parent / "serve-stderr.txt"
    with log.open("w") as stderr:
        proc = subprocess.Popen(
            [sys.executable, "-m", "toolbox.cli", "serve", "--port", "0", "--out", str(out)],
            stdout=subprocess.PIPE,
            stderr=stderr,
            text=True,
            env=dict(os.environ, PYTHONPATH=str(ROOT)),
        )
    assert proc.stdout is not None
    try:
        url = proc.stdout.readline().strip()  # blocks until the server listens (or ends)
        assert url.startswith("http://127.0.0.1:") and url.endswith("/"), log.read_text()
        yield url, out, proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    text = log.read_text()
    assert "Traceback" not in text and "internal error" not in text, text


def call(url, path, body=None, *, raw=None, headers=None):
    """(status, JSON reply) of GET (no body) or POST."""
    data = raw if raw is not None else None if body is None else json.dumps(body).encode()
    method = "GET" if data is None and path in ("api/state", "api/world") else "POST"
    req = urllib.request.Request(url + path, data=data, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            status, text = r.status, r.read()
    except urllib.error.HTTPError as e:
        status, text = e.code, e.read()
    try:
        return status, json.loads(text)
    except ValueError:  # aiohttp's own 404 page, for a route that does not exist
        return status, {"text": text.decode("utf-8", "replace")}


def fresh(url, **config):
    """The session back to a known configuration: running at 1x, at its start."""
    for path, body in (("api/pause", {"paused": False}), ("api/speed", {"speed": 1})):
        assert call(url, path, body)[0] == 200
    body = {"scenario": "single_obstacle", "controller": "pid", "filter": "vfh", **config}
    assert call(url, "api/config", body) == (200, {"ok": True})
    assert call(url, "api/reset", {})[0] == 200


def until(url, predicate, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        state = call(url, "api/state")[1]
        if predicate(state):
            return state
        time.sleep(0.05)
    raise AssertionError(f"not reached in {timeout} s: {state}")


# ---------------------------------------------------------------------- the command


def test_a_remote_host_needs_allow_remote(capsys):
    assert main(["serve", "--host", "0.0.0.0", "--port", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--allow-remote" in err[0] and "not a loopback" in err[0]
    assert main(["serve", "--port", "70000"]) == 2


# ---------------------------------------------------------------------- the JSON API


def test_the_toolbox_under_test_is_this_trees():
    import toolbox.serve

    assert Path(toolbox.serve.__file__).resolve().is_relative_to(ROOT)


def test_state_says_what_spec_11_lists(server):
    url, _, _ = server
    status, state = call(url, "api/state")
    assert status == 200
    for key in ("t", "robots", "command", "target", "controller", "filter", "outcome"):
        assert key in state
    assert set(state["robots"][0]) == {"x", "y", "theta", "v", "omega"}
    assert set(state["command"]) == {"raw", "filtered", "applied"}
    r, (tx, ty) = state["robots"][0], state["target"]
    assert abs(state["errors"]["distance"] - math.hypot(tx - r["x"], ty - r["y"])) < 1e-5
    world = call(url, "api/world")[1]
    assert world["choices"]["gains"]["pid"]["kp_lin"]["hi"] == 5.0  # PIDParams' declared range


def test_the_loop_runs_at_50_hz_in_real_time(server):
    url, _, _ = server
    fresh(url)
    a = call(url, "api/state")[1]
    time.sleep(1.0)
    b = call(url, "api/state")[1]
    # 50 ticks a second of wall time (the machine is shared: within 20 %).
    assert 40 <= b["tick"] - a["tick"] <= 60
    assert 45 <= b["loop"]["rate_hz"] <= 55


def test_a_target_is_reached(server):
    url, _, _ = server
    fresh(url)
    assert call(url, "api/speed", {"speed": 4})[0] == 200
    assert call(url, "api/target", {"x": 1.5, "y": -2.0}) == (200, {"ok": True})
    state = until(url, lambda s: s["outcome"] != "running", 30)
    r = state["robots"][0]
    assert state["outcome"] == "goal" and state["target"] == [1.5, -2.0]
    assert math.hypot(r["x"] - 1.5, r["y"] + 2.0) < 0.15


def test_switching_the_filter_live_takes_effect(server):
    url, _, _ = server
    # Straight at the obstacle of single_obstacle: no filter collides, VFH goes round.
    fresh(url, filter="none")
    assert call(url, "api/speed", {"speed": 8})[0] == 200
    assert until(url, lambda s: s["outcome"] != "running", 30)["outcome"] == "collision"
    assert call(url, "api/config", {"filter": "vfh"})[0] == 200
    assert call(url, "api/reset", {})[0] == 200
    state = until(url, lambda s: s["outcome"] != "running", 30)
    assert state["filter"] == "vfh" and state["outcome"] == "goal"


@pytest.mark.parametrize(
    ("path", "body", "field"),
    [
        ("api/target", {"x": "1", "y": 0}, "x"),
        ("api/target", {"x": 1e300, "y": 0}, "x"),
        ("api/target", {"x": 1, "y": None}, "y"),
        ("api/target", {"x": 1, "y": 2, "z": 3}, "z"),
        ("api/target", [1, 2], "body"),
        ("api/config", {"controller": "lqr"}, "controller"),
        ("api/config", {"filter": 3}, "filter"),
        ("api/config", {"scenario": "../../etc/passwd"}, "scenario"),
        ("api/config", {"gains": {"kp_lin": 100}}, "gains.kp_lin"),
        ("api/config", {"gains": {"warp": 1}}, "gains.warp"),
        ("api/config", {"gains": {"kp_lin": True}}, "gains.kp_lin"),
        ("api/speed", {"speed": 0}, "speed"),
        ("api/pause", {"paused": "yes"}, "paused"),
    ],
)
def test_a_malformed_message_is_refused_naming_its_field(server, path, body, field):
    url, _, _ = server
    before = call(url, "api/state")[1]
    status, reply = call(url, path, body)
    assert status == 400 and reply["field"] == field and field in reply["error"]
    after = call(url, "api/state")[1]
    assert after["tick"] >= before["tick"]  # the loop goes on
    assert (after["controller"], after["gains"]) == (before["controller"], before["gains"])


@pytest.mark.parametrize(
    ("raw", "status"),
    [
        (b'{"x": NaN, "y": 0}', 400),
        (b'{"x": Infinity, "y": 0}', 400),
        (b'{"x": 1e999, "y": 0}', 400),
        (b'{"x": 1,', 400),
        (b"\xff\xfe", 400),
        (b"[" * 100000, 413),
        (b'{"x": "' + b"a" * 200000 + b'"}', 413),
    ],
)
def test_nan_and_hostile_bodies_are_refused_and_never_used(server, raw, status):
    url, _, _ = server
    target = call(url, "api/state")[1]["target"]
    got, reply = call(url, "api/target", raw=raw)
    assert got == status and reply["field"] == "body"
    assert call(url, "api/state")[1]["target"] == target


def test_another_sites_page_is_refused(server):
    url, _, _ = server
    host = url.split("/")[2]
    assert call(url, "api/reset", {}, headers={"Origin": "http://evil.example"})[0] == 403
    assert call(url, "api/state", headers={"Host": "evil.example"})[0] == 403
    assert call(url, "api/reset", {}, headers={"Origin": f"http://{host}"})[0] == 200


# ---------------------------------------------------------------------- nothing lost


def test_a_saved_session_reruns_bit_for_bit(server, tmp_path):
    url, out, _ = server
    fresh(url)
    call(url, "api/target", {"x": 2.0, "y": 2.0})
    time.sleep(0.3)
    call(url, "api/config", {"controller": "p", "gains": {"kp_lin": 1.3}})
    call(url, "api/pause", {"paused": True})
    for _ in range(3):
        call(url, "api/step", {})
    call(url, "api/pause", {"paused": False})
    call(url, "api/config", {"filter": "pf"})
    time.sleep(0.3)
    status, reply = call(url, "api/save", {})
    assert status == 200
    path = Path(reply["file"])
    assert path.parent == out and path.suffix == ".npz"
    with np.load(path, allow_pickle=False) as npz:
        saved = {k: npz[k] for k in npz.files}
    meta = json.loads(str(saved[META_KEY][()]))
    kinds = [e["kind"] for e in meta["events"]]
    assert kinds[-5:] == ["config", "reset", "target", "config", "config"]
    assert meta["ticks"] > 3 and saved["states"].shape == (meta["ticks"] + 1, 1, 5)
    differ, _ = differing(saved, run_arrays(rebuild(meta).run()))
    assert differ == []
    rerun = subprocess.run(
        [sys.executable, "-m", "toolbox.cli", "rerun", str(path)],
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        timeout=300,
    )
    assert rerun.returncode == 0, rerun.stderr
    assert "reproduced bit for bit" in rerun.stdout
    # A changed byte is found: the comparison can fail.
    saved["states"][5, 0, 0] += 1e-9
    assert differing(saved, run_arrays(rebuild(meta).run()))[0] == ["states"]


# ---------------------------------------------------------------------- the WebSocket


async def _clients(url, n, seconds, bad_messages=()):
    import aiohttp

    ws_url = url.replace("http://", "ws://") + "ws"
    counts, replies = [0] * n, []
    async with aiohttp.ClientSession() as http:
        sockets = [await http.ws_connect(ws_url) for _ in range(n)]
        for text in bad_messages:
            await sockets[0].send_str(text)
        end = time.monotonic() + seconds

        async def read(i):
            while time.monotonic() < end:
                try:
                    msg = await asyncio.wait_for(sockets[i].receive(), end - time.monotonic())
                except asyncio.TimeoutError:
                    break
                data = json.loads(msg.data)
                if data["type"] == "state":
                    counts[i] += 1
                elif i == 0:
                    replies.append(data)

        await asyncio.gather(*(read(i) for i in range(n)))
        for s in sockets:
            await s.close()
    return counts, replies


def test_four_clients_are_streamed_at_25_hz_and_bad_messages_answered(server):
    url, _, _ = server
    bad = [
        "not json",
        '{"type": "target", "x": NaN, "y": 0}',
        '{"type": "warp"}',
        '{"type": "config", "controller": "lqr"}',
        json.dumps({"type": "target", "x": "a" * 100000, "y": 0}),
        '{"type": "target", "x": 0.5, "y": 0.5}',
    ]
    counts, replies = asyncio.run(_clients(url, 4, 2.0, bad))
    assert min(counts) >= 40, counts  # 25 Hz for 2 s, less start-up
    errors = [r for r in replies if r["type"] == "error"]
    assert [e["field"] for e in errors] == ["body", "body", "type", "controller", "body"]
    assert replies[-1] == {"type": "ok", "of": "target", "ok": True}
    assert call(url, "api/state")[1]["target"] == [0.5, 0.5]


def test_a_client_that_drops_costs_nothing(server):
    url, _, _ = server
    import socket

    fresh(url)
    host, port = url.split("/")[2].split(":")
    for _ in range(3):  # a WebSocket handshake, then the connection cut without a close
        s = socket.create_connection((host, int(port)))
        s.sendall(
            b"GET /ws HTTP/1.1\r\nHost: " + f"{host}:{port}".encode() + b"\r\nUpgrade: websocket"
            b"\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
            b"Sec-WebSocket-Version: 13\r\n\r\n"
        )
        assert b"101" in s.recv(200)
        s.close()
    # One that never reads what it is sent: the loop goes on.
    stuck = socket.create_connection((host, int(port)))
    stuck.sendall(
        b"GET /ws HTTP/1.1\r\nHost: " + f"{host}:{port}".encode() + b"\r\nUpgrade: websocket"
        b"\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
        b"Sec-WebSocket-Version: 13\r\n\r\n"
    )
    a = call(url, "api/state")[1]
    time.sleep(2.0)
    b = call(url, "api/state")[1]
    stuck.close()
    assert b["tick"] - a["tick"] >= 80  # about 100 at 50 Hz
    until(url, lambda s: s["loop"]["clients"] == 0, 10)


# ---------------------------------------------------------------------- fuzz

json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**30), 10**30)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=20)
    | st.sampled_from(["pid", "mpc", "qp", "none", "clutter", "x", "y", "gains", "kp_lin"]),
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(
            st.sampled_from(
                ["x", "y", "type", "scenario", "controller", "filter", "gains", "kp_lin"]
            )
            | st.text(max_size=8),
            inner,
            max_size=5,
        )
    ),
    max_leaves=12,
)
bodies = (
    json_values.map(lambda v: json.dumps(v).encode())
    | st.binary(max_size=64)
    | st.sampled_from([b"NaN", b'{"x": -Infinity}', b"{" * 5000, b'{"x": 1e400, "y": 1}'])
)
KINDS = ["target", "config", "reset", "pause", "speed", "step", "warp"]


@settings(max_examples=120, deadline=None, suppress_health_check=list(HealthCheck))
@given(kind=st.sampled_from(KINDS), body=bodies)
def test_fuzzed_http_messages_leave_the_server_answering(server, kind, body):
    url, _, proc = server
    status, reply = call(url, f"api/{kind}", raw=body)
    assert status in (200, 400, 404, 405, 413) if kind == "warp" else status in (200, 400, 413)
    if status == 400:
        assert isinstance(reply.get("error"), str) and isinstance(reply.get("field"), str)
    assert proc.poll() is None
    state = call(url, "api/state")[1]
    assert all(math.isfinite(v) for v in state["target"])


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(messages=st.lists(json_values.map(json.dumps) | st.text(max_size=40), max_size=6))
def test_fuzzed_websocket_messages_get_replies(server, messages):
    url, _, proc = server

    async def talk():
        import aiohttp

        async with aiohttp.ClientSession() as http:
            ws = await http.ws_connect(url.replace("http://", "ws://") + "ws")
            for text in messages:
                await ws.send_str(text)
            answered = 0
            while answered < len(messages):
                data = json.loads((await asyncio.wait_for(ws.receive(), 30)).data)
                if data["type"] in ("ok", "error"):
                    answered += 1
            await ws.close()
            return answered

    assert asyncio.run(talk()) == len(messages)  # one reply per message, in order
    assert proc.poll() is None and call(url, "api/state")[0] == 200


# ---------------------------------------------------------------------- the page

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


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="playwright is not installed (pip install -e '.[dev]')"
    )
    executable = os.environ.get("ARBITER_CHROMIUM") or shutil.which("chromium")
    if executable is None and Path("/usr/bin/chromium").is_file():
        executable = "/usr/bin/chromium"
    if executable is None:
        pytest.skip("no chromium on this machine (.ci/run installs Debian's chromium package)")
    manager = sync_api.sync_playwright().start()
    try:
        try:
            launched = manager.chromium.launch(
                executable_path=executable, args=list(CHROMIUM_ARGS), timeout=30_000
            )
        except Exception as exc:
            pytest.skip(f"chromium at {executable} cannot be launched: {exc}".splitlines()[0])
        yield launched
        launched.close()
    finally:
        manager.stop()


def test_the_page_sets_a_target_by_click_and_switches_the_filter(server, browser):
    from PIL import Image

    from toolbox.serve import three_folder

    url, _, _ = server
    fresh(url)
    call(url, "api/speed", {"speed": 2})
    call(url, "api/pause", {"paused": True})  # until the click: the first goal is not reached
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    problems, requests = [], []
    page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(str(e)))

    def record(route):
        requests.append(route.request.url)
        route.continue_()

    page.route("**/*", record)
    page.goto(url)
    page.wait_for_function("window.arbiterLive && window.arbiterLive.state() !== null")
    # Click the point (1.5, 2.0) of the world on the 2-D canvas.
    px = page.evaluate("window.arbiterLive.toPixel(1.5, 2.0)")
    box = page.locator("#view").bounding_box()
    page.mouse.click(box["x"] + px[0], box["y"] + px[1])
    until(url, lambda s: s["target"] != [6.0, 0.0], 10)
    page.click("#pause")  # the page's Play
    state = until(url, lambda s: s["outcome"] != "running", 30)
    r = state["robots"][0]
    assert state["outcome"] == "goal"
    assert math.hypot(state["target"][0] - 1.5, state["target"][1] - 2.0) < 0.05
    assert math.hypot(r["x"] - state["target"][0], r["y"] - state["target"][1]) < 0.15
    page.select_option("#filter", "pf")
    assert until(url, lambda s: s["filter"] == "pf", 10)["filter"] == "pf"
    page.wait_for_function("window.arbiterLive.state().filter === 'pf'")
    if (three_folder() / "build" / "three.module.min.js").is_file():
        page.wait_for_function("window.arbiterLive.three.frames > 5", timeout=20_000)
        shot = Image.open(io.BytesIO(page.locator("#view3d").screenshot())).convert("RGB")
        pixels = np.asarray(shot).reshape(-1, 3)
        background = np.array([0xF2, 0xF4, 0xF7])
        drawn = np.any(np.abs(pixels.astype(int) - background) > 8, axis=1)
        assert drawn.mean() > 0.2  # the floor, the pillars, the robot
        blue = (pixels[:, 2] > 150) & (pixels[:, 0] < 80)  # the robot's body
        assert blue.sum() > 20
    else:
        assert "Three.js is missing" in page.locator("#three-note").inner_text()
    page.close()
    assert problems == []
    assert requests and all(u.startswith(url) for u in requests), requests


def test_a_tick_that_raises_pauses_the_loop_and_says_so(tmp_path, monkeypatch, capsys):
    from toolbox.serve import LiveSession

    session = LiveSession("open_field", "p", "none", tmp_path)
    session.period(0.0)
    assert session.stepper.tick == 1

    def broken():
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(session.stepper, "step", broken)
    session.period(0.02)
    state = json.loads(session.state_json())
    assert state["paused"] and state["fault"] == "RuntimeError: solver exploded"
    assert "a tick failed, paused" in capsys.readouterr().err
    monkeypatch.undo()
    session.apply("reset", {})
    session.apply("pause", {"paused": False})
    session.period(0.04)
    assert session.fault is None and session.stepper.tick == 2
