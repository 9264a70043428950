"""The web agent (``geomanip serve``): a Gradio page over :class:`~geomanip.agent.session.
AgentSession`, one per browser session.

:func:`start_server` serves it on a background thread and returns a :class:`ServerHandle`
(``url``, ``close()``); :func:`serve_forever` blocks until Ctrl-C or SIGTERM. The page's
layout and events are in :mod:`geomanip.web.app`, its handlers in :mod:`geomanip.web.handlers`
and what it shows in :mod:`geomanip.web.views`. Importing this package does not import Gradio.
"""

from geomanip.web.server import ServerConfig, ServerHandle, running, serve_forever, start_server

__all__ = ["ServerConfig", "ServerHandle", "running", "serve_forever", "start_server"]
