"""The live page of SPEC §11: ``arbiter serve``, its loop, JSON API and static files.

:class:`~toolbox.serve.server.LiveSession` holds a :class:`~toolbox.simulate.live.Stepper`
and what the page may change in it; :func:`~toolbox.serve.server.make_app` is the aiohttp
application (the page at ``/``, the API under ``/api/``, the WebSocket at ``/ws``);
:mod:`toolbox.serve.messages` checks every message before it reaches the loop.
"""

from __future__ import annotations

from toolbox.serve.messages import MessageError, check, parse
from toolbox.serve.server import LiveSession, is_loopback, make_app, serve, three_folder

__all__ = [
    "LiveSession",
    "MessageError",
    "check",
    "is_loopback",
    "make_app",
    "parse",
    "serve",
    "three_folder",
]
