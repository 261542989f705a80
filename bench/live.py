"""The live loop of `arbiter serve` with clients connected: its tick rate and jitter."""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def live_loop(clients: int = 4, seconds: float = 10.0) -> dict[str, Any]:
    """Serve (``--port 0``), stream to ``clients`` WebSockets for ``seconds``, read the loop.

    The server measures its own periods (the last 10 s of wake-ups): rate, standard
    deviation, 99th percentile of the distance from 20 ms and the longest; each client
    counts the states it received.
    """
    import aiohttp

    proc = subprocess.Popen(
        [sys.executable, "-m", "toolbox.cli", "serve", "--port", "0", "--out", "/tmp"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )
    assert proc.stdout is not None
    try:
        url = proc.stdout.readline().strip()
        time.sleep(1.0)  # past the first tick's compile

        async def stream() -> tuple[list[int], dict[str, Any]]:
            counts = [0] * clients
            async with aiohttp.ClientSession() as http:
                sockets = [await http.ws_connect(url.replace("http", "ws") + "ws") for _ in counts]
                end = time.monotonic() + seconds

                async def read(i: int) -> None:
                    while (left := end - time.monotonic()) > 0:
                        try:
                            await asyncio.wait_for(sockets[i].receive(), left)
                        except asyncio.TimeoutError:
                            return
                        counts[i] += 1

                await asyncio.gather(*(read(i) for i in range(clients)))
                with urllib.request.urlopen(url + "api/state") as r:
                    loop = json.loads(r.read())["loop"]
                for s in sockets:
                    await s.close()
            return counts, loop

        counts, loop = asyncio.run(stream())
    finally:
        proc.terminate()
        proc.wait()
        proc.stdout.close()
    return {**loop, "stream_hz_min": min(counts) / seconds, "clients_connected": clients}
