"""Block (v)'s 3D view: one persistent plotly graph, redrawn in place.

Gradio's own ``gr.Plot`` re-creates its plot element (a keyed block) whenever its value
changes, so every edit paid for a new WebGL context and a first draw (about 1 s in headless
Chromium on 2 cores) and lost the user's camera. Here the page holds one ``<div>`` (an
``gr.HTML`` that is never updated) and a hidden textbox with the figure's JSON; a change of
the textbox calls :data:`DRAW_JS` in the browser, which runs ``Plotly.react`` on the same
element: the GL context is kept, only the traces change (about 0.1 s), and ``uirevision``
keeps the camera where the user turned it.

The plotly.js bundle is the plotly package's own ``plotly.min.js``, served by the app from
its install folder (no network): prefetched while the page loads and parsed only when the
first figure arrives, so the page's own start does not wait for it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

VIEW_ID = "trajectory-view"
"""The ``id`` of the plot's element (plotly marks it ``js-plotly-plot`` once drawn)."""

VIEW_HTML = (f'<div id="{VIEW_ID}" style="width:100%;height:540px" '
             'aria-label="solved poses and path (3D)"></div>')
"""The persistent element the figure is drawn into."""

DRAW_JS = """(text) => {
  const gd = document.getElementById('VIEW_ID');
  if (!gd) { return []; }
  if (!text) { if (window.Plotly) { window.Plotly.purge(gd); } return []; }
  const fig = JSON.parse(text);
  window.geomanipPlotly().then((Plotly) => Plotly.react(gd, fig.data, fig.layout,
                                                       {responsive: true, displaylogo: false}));
  return [];
}""".replace("VIEW_ID", VIEW_ID)
"""Client-side handler of the figure textbox's change: draw (or clear) in place."""


def plotly_js() -> Path:
    """The plotly package's own ``plotly.min.js`` (installed with the ``plotly`` wheel)."""
    import plotly

    path = Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"
    if not path.is_file():
        from geomanip.errors import ConfigError

        raise ConfigError(f"{path} is missing; reinstall the plotly package "
                          "(pip install --force-reinstall plotly)")
    return path


def head_html() -> str:
    """The ``<head>`` addition: plotly.js prefetched (downloaded, not parsed, while the page
    loads) and ``window.geomanipPlotly()``, which loads it once, on the first figure, and
    resolves to ``Plotly``. Parsing its 4.6 MB takes the browser's main thread for most of a
    second, so it must not compete with the page's own start."""
    src = f"/gradio_api/file={plotly_js()}"
    return (f'<link rel="prefetch" href="{src}">'
            "<script>window.geomanipPlotly = () => {"
            "if (window.Plotly) return Promise.resolve(window.Plotly);"
            "if (!window.__geomanipPlotly) {"
            "window.__geomanipPlotly = new Promise((resolve, reject) => {"
            "const s = document.createElement('script');"
            f"s.src = {src!r}; s.async = true;"
            "s.onload = () => resolve(window.Plotly);"
            "s.onerror = () => { window.__geomanipPlotly = null; reject(new Error('plotly.js'));};"
            "document.head.appendChild(s); }); }"
            "return window.__geomanipPlotly; };</script>")


def figure_json(figure: Any) -> str:
    """The figure as the textbox's value (``""`` for none: the view is cleared)."""
    return "" if figure is None else str(figure.to_json())
