"""geomanip.agent: the interactive embodied agent behind ``geomanip serve``.

One :class:`~geomanip.agent.session.AgentSession` per browser session holds a scene, the
current program, its per-stage preview (masks, compiled cost terms, solved poses and paths),
the runs made and the conversation. The web page (:mod:`geomanip.web`) only draws what the
session computes; everything here is plain Python, testable without a browser.
"""
