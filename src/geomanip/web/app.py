"""The web agent's page: the paper's five blocks and its five interactive features.

Layout (``elem_id`` of each element in :data:`ELEMENTS`; the browser tests use them)::

    status
    (i) scene and command     | (ii) geometric constraints
        suite, task, seed,    |     program editor (checked live), check, diff,
        camera / uploads,     |     stage table, solved poses
        Load scene, command,  |
        video, Plan           |
    (iii) cost functions      | (iv) geometric components
        stage, terms, code    |     masks of the stage's parts over the image
    (v) trajectory: 3D view, Run, result, video, run archive
    features: chat | learning from failure, demonstration, data collection

Every handler of :mod:`geomanip.web.handlers` is bound with :func:`_bind`, which opens the
browser session's agent on first use (kept in ``gr.State``; never deep-copied), maps the
handler's ``{name: value}`` to components, and turns errors into a status message. Each
event handled writes the session's event count to the hidden ``#event-seq`` (tests and the
benchmark wait on it).
"""

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gradio as gr

from geomanip.errors import GeomanipError
from geomanip.web import handlers, trajectory_view, views
from geomanip.web.server import ServerConfig
from geomanip.web.sessions import BrowserSession, SessionPool

log = logging.getLogger(__name__)

TITLE = "geomanip: the embodied agent"

ELEMENTS: dict[str, str] = {
    "status": "status", "seq": "event-seq",
    "suite": "suite", "task": "task", "seed": "seed", "camera": "camera",
    "upload_group": "upload-group", "upload_rgb": "upload-rgb", "upload_depth": "upload-depth",
    "upload_seg": "upload-seg", "intrinsics": "intrinsics", "extrinsics": "extrinsics",
    "labels": "labels", "load": "load-scene", "scene_image": "scene-image",
    "command": "command", "video": "video-upload", "plan": "plan",
    "program": "program", "issues": "issues", "diff": "diff", "stages": "stage-table",
    "pose": "pose-readout",
    "stage_pick": "stage-pick", "terms": "term-table", "code": "cost-code",
    "overlay": "mask-image",
    "plot": "trajectory-json", "plot_view": "trajectory-plot", "run": "run", "run_summary": "run-summary",
    "run_video": "run-video", "run_archive": "run-archive",
    "chat": "chatbot", "chat_input": "chat-input", "chat_send": "chat-send",
    "analyse": "analyse", "diagnosis": "diagnosis", "accept": "accept",
    "ask_input": "ask-input", "ask": "ask",
    "demo_request": "demo-request", "demo_video": "demo-video", "demo": "demo",
    "collect_seeds": "collect-seeds", "collect": "collect", "collect_file": "collect-file",
}
"""Element name (handlers' keys) → the page's ``elem_id``."""

CSS = """
#status textarea { font-weight: 600; }
#pose-readout textarea, #issues textarea, #diff textarea, #run-summary textarea,
#diagnosis textarea { font-family: ui-monospace, monospace; font-size: 0.85em; }
"""

THEME_FONTS = (["system-ui", "Segoe UI", "Helvetica", "Arial", "sans-serif"],
               ["ui-monospace", "DejaVu Sans Mono", "Menlo", "monospace"])
"""System fonts only: the page fetches no font file (and nothing from the internet)."""

VIDEO_TYPES = list(handlers.VIDEO_SUFFIXES)


@dataclass
class WebApp:
    """The built page with what ``launch`` needs (Gradio 6 takes theme, CSS and the head
    there)."""

    blocks: gr.Blocks
    pool: SessionPool
    theme: gr.themes.Base
    css: str
    head: str = ""


def _bind(fn: Callable[..., handlers.Update], ui: dict[str, Any], pool: SessionPool,
          outputs: tuple[str, ...], counted: bool = True) -> tuple[Callable[..., Any], list[Any]]:
    """A Gradio event function around ``fn(browser_session, *values)`` and its outputs list
    (the state first, then ``outputs``, then the status box). A ``counted`` event advances
    the session's ``#event-seq`` (a follow-up, such as the 3D view after an edit, does not)."""
    names = tuple(dict.fromkeys(("state", *outputs, "status", *(("seq",) if counted else ()))))

    def event(request: gr.Request, state: BrowserSession | None, *values: Any) -> dict[Any, Any]:
        t0 = time.perf_counter()
        bs: BrowserSession | None = None
        try:
            bs = pool.open(state, getattr(request, "session_hash", None))
            update = fn(bs, *values)
        except GeomanipError as exc:
            log.info("%s: %s", fn.__name__, exc)
            update = {"status": f"error: {exc}"}
        except Exception as exc:  # noqa: BLE001 - shown in the page, logged with its traceback
            log.exception("%s failed", fn.__name__)
            update = {"status": f"internal error: {type(exc).__name__}: {exc} (logged)"}
        log.debug("%s took %.0f ms", fn.__name__, (time.perf_counter() - t0) * 1000)
        out: dict[Any, Any] = {ui[k]: v for k, v in update.items() if k in names}
        if bs is not None:
            out[ui["state"]] = bs
            if counted:
                bs.events += 1
                out[ui["seq"]] = str(bs.events)
        return out

    event.__annotations__ = {"request": gr.Request}
    event.__name__ = fn.__name__
    return event, [ui[n] for n in names]


def build_app(config: ServerConfig, runs_root: Path) -> WebApp:
    """The page for ``config``; its sessions write under ``runs_root``."""
    from geomanip.agent.scene import scene_catalogue

    catalogue = scene_catalogue()
    pool = SessionPool(runs_root, config.llm, max_upload_bytes=int(config.max_upload_mb * 1e6),
                       cost_mode=config.cost_mode, max_sessions=config.max_sessions)
    theme = gr.themes.Default(font=THEME_FONTS[0], font_mono=THEME_FONTS[1])
    ui: dict[str, Any] = {}
    ids = ELEMENTS
    first = handlers.on_suite("metaworld", catalogue)
    mw_tasks = first["task"].choices
    mw_cams = first["camera"].choices

    with gr.Blocks(title=TITLE, analytics_enabled=False, fill_width=True) as blocks:
        ui["state"] = gr.State(None, delete_callback=pool.discard)
        gr.Markdown(f"# {TITLE}\nPick a scene, type a task, edit the constraints, run.")
        ui["status"] = gr.Textbox(label="status", elem_id=ids["status"], interactive=False,
                                  lines=2, max_lines=6,
                                  value="ready" + ("" if config.llm else
                                                   " (offline: no model endpoint)"))
        ui["seq"] = gr.Textbox("0", visible="hidden", elem_id=ids["seq"], interactive=False)
        with gr.Row(equal_height=False):
            with gr.Column(scale=1, min_width=320):
                gr.Markdown("## (i) scene and command")
                ui["suite"] = gr.Radio([("MetaWorld", "metaworld"), ("LIBERO", "libero"),
                                        ("upload RGB-D", "upload")], value="metaworld",
                                       label="scene", elem_id=ids["suite"])
                ui["task"] = gr.Dropdown(mw_tasks, value=mw_tasks[0][1] if mw_tasks else None,
                                         label="task", elem_id=ids["task"], filterable=True)
                with gr.Row():
                    ui["seed"] = gr.Number(0, precision=0, minimum=0, label="seed",
                                           elem_id=ids["seed"])
                    ui["camera"] = gr.Dropdown(mw_cams, value=mw_cams[0][1] if mw_cams else None,
                                               label="camera", elem_id=ids["camera"])
                with gr.Group(visible=False, elem_id=ids["upload_group"]) as group:
                    ui["upload_group"] = group
                    ui["upload_rgb"] = gr.File(label="colour image (PNG/JPEG)", type="filepath",
                                               elem_id=ids["upload_rgb"])
                    ui["upload_depth"] = gr.File(label="depth (.npy metres / 16-bit PNG mm)",
                                                 type="filepath", elem_id=ids["upload_depth"])
                    ui["upload_seg"] = gr.File(label="segmentation (instance ids)",
                                               type="filepath", elem_id=ids["upload_seg"])
                    ui["intrinsics"] = gr.Textbox(label="intrinsics: fx fy cx cy",
                                                  elem_id=ids["intrinsics"])
                    ui["extrinsics"] = gr.Textbox(label="extrinsics: T_world_camera, 4x4 JSON",
                                                  elem_id=ids["extrinsics"], lines=2)
                    ui["labels"] = gr.Textbox(label="labels: one 'id: object[.part]' a line",
                                              elem_id=ids["labels"], lines=3)
                ui["load"] = gr.Button("Load scene", variant="primary", elem_id=ids["load"])
                ui["scene_image"] = gr.Image(label="scene", type="numpy", interactive=False,
                                             elem_id=ids["scene_image"], height=240)
                ui["command"] = gr.Textbox(label="command", lines=3, elem_id=ids["command"],
                                           placeholder="e.g. put the basketball into the hoop")
                ui["video"] = gr.File(label="video (optional): demonstration or failure",
                                      type="filepath", file_types=VIDEO_TYPES,
                                      elem_id=ids["video"])
                ui["plan"] = gr.Button("Plan", variant="primary", elem_id=ids["plan"])
            with gr.Column(scale=2, min_width=480):
                gr.Markdown("## (ii) geometric constraints")
                ui["program"] = gr.Code(label="program (edit: checked and re-solved as you type)",
                                        language=None, lines=14, max_lines=40,
                                        interactive=True, elem_id=ids["program"])
                ui["issues"] = gr.Textbox(label="check", interactive=False, lines=2,
                                          max_lines=10, elem_id=ids["issues"])
                ui["diff"] = gr.Textbox(label="diff of constraints", interactive=False, lines=3,
                                        max_lines=20, elem_id=ids["diff"])
                ui["stages"] = gr.Dataframe(views.stage_table(None), label="stages",
                                            interactive=False, elem_id=ids["stages"],
                                            wrap=True)
                ui["pose"] = gr.Textbox(label="solved poses (world, m)", interactive=False,
                                        lines=3, max_lines=20, value=views.NO_PROGRAM,
                                        elem_id=ids["pose"])
        with gr.Row(equal_height=False):
            with gr.Column(scale=1):
                gr.Markdown("## (iii) cost functions")
                ui["stage_pick"] = gr.Dropdown(views.stage_choices(None), value=views.ALL_STAGES,
                                               label="stage", elem_id=ids["stage_pick"])
                ui["terms"] = gr.Dataframe(views.term_table(None, None), label="cost terms at "
                                           "the solved pose", interactive=False, wrap=True,
                                           elem_id=ids["terms"])
                ui["code"] = gr.Code(label="model-written cost code", language="python",
                                     interactive=False, lines=4, elem_id=ids["code"])
            with gr.Column(scale=1):
                gr.Markdown("## (iv) geometric components")
                ui["overlay"] = gr.Image(label="masks of the stage's parts", type="numpy",
                                         interactive=False, elem_id=ids["overlay"])
        gr.Markdown("## (v) trajectory")
        with gr.Row(equal_height=False):
            with gr.Column(scale=3):
                ui["plot_view"] = gr.HTML(trajectory_view.VIEW_HTML, label="solved poses and path",
                                          elem_id=ids["plot_view"])
                ui["plot"] = gr.Textbox(visible="hidden", elem_id=ids["plot"])
            with gr.Column(scale=2):
                ui["run"] = gr.Button("Run", variant="primary", elem_id=ids["run"])
                ui["run_summary"] = gr.Textbox(label="result", interactive=False, lines=3,
                                               elem_id=ids["run_summary"])
                ui["run_video"] = gr.Video(label="run video", interactive=False,
                                           elem_id=ids["run_video"])
                ui["run_archive"] = gr.File(label="run archive", interactive=False,
                                            elem_id=ids["run_archive"])
        gr.Markdown("## features")
        with gr.Row(equal_height=False):
            with gr.Column(scale=1):
                gr.Markdown("### chat: adapt on the fly")
                ui["chat"] = gr.Chatbot(label="conversation", height=320, elem_id=ids["chat"])
                with gr.Row():
                    ui["chat_input"] = gr.Textbox(label="message", scale=4,
                                                  placeholder="e.g. the height is too large",
                                                  elem_id=ids["chat_input"])
                    ui["chat_send"] = gr.Button("Send", scale=1, elem_id=ids["chat_send"])
            with gr.Column(scale=1):
                gr.Markdown("### learning from failure")
                with gr.Row():
                    ui["analyse"] = gr.Button("Analyse failure (offline)", elem_id=ids["analyse"])
                    ui["accept"] = gr.Button("Accept proposal", variant="primary",
                                             visible=False, elem_id=ids["accept"])
                ui["diagnosis"] = gr.Textbox(label="diagnosis", interactive=False, lines=3,
                                             max_lines=30, elem_id=ids["diagnosis"])
                with gr.Row():
                    ui["ask_input"] = gr.Textbox(label="question to the model", scale=3,
                                                 placeholder="e.g. the banana slips",
                                                 elem_id=ids["ask_input"])
                    ui["ask"] = gr.Button("Ask the model about the failure", scale=2,
                                          elem_id=ids["ask"])
                gr.Markdown("### learning from a demonstration")
                with gr.Row():
                    ui["demo_request"] = gr.Textbox(label="request", scale=3,
                                                    elem_id=ids["demo_request"],
                                                    value="Follow the demonstration in the video.")
                    ui["demo"] = gr.Button("Follow demonstration", scale=2, elem_id=ids["demo"])
                ui["demo_video"] = gr.File(label="demonstration video (default: the video of "
                                           "block (i), else the last run's recording)",
                                           type="filepath", file_types=VIDEO_TYPES, height=90,
                                           elem_id=ids["demo_video"])
                gr.Markdown("### data collection")
                with gr.Row():
                    ui["collect_seeds"] = gr.Textbox(label="seeds", value="0-4", scale=3,
                                                     elem_id=ids["collect_seeds"])
                    ui["collect"] = gr.Button("Collect data", scale=2, elem_id=ids["collect"])
                ui["collect_file"] = gr.File(label="dataset", interactive=False, height=60,
                                             elem_id=ids["collect_file"])
        _wire(ui, pool, catalogue)
        blocks.unload(_unload(pool))
    blocks.queue(default_concurrency_limit=config.concurrency)
    return WebApp(blocks=blocks, pool=pool, theme=theme, css=CSS,
                  head=trajectory_view.head_html())


def _unload(pool: SessionPool) -> Callable[..., None]:
    def unload(request: gr.Request) -> None:
        pool.close(getattr(request, "session_hash", None))

    unload.__annotations__ = {"request": gr.Request, "return": None}
    return unload


def _wire(ui: dict[str, Any], pool: SessionPool, catalogue: Any) -> None:
    """Connect the events to the handlers."""
    views_out = handlers.PROGRAM_VIEWS

    def suite_changed(suite: str) -> dict[Any, Any]:
        return {ui[k]: v for k, v in handlers.on_suite(suite, catalogue).items()}

    ui["suite"].change(suite_changed, [ui["suite"]],
                       [ui["task"], ui["camera"], ui["seed"], ui["upload_group"]],
                       api_name=False, queue=False)

    fn, out = _bind(handlers.on_load, ui, pool,
                    ("scene_image", "command", *views_out, "run_summary", "run_video",
                     "run_archive", "diagnosis", "accept"))
    ui["load"].click(fn, [ui["state"], ui["suite"], ui["task"], ui["seed"], ui["camera"],
                          ui["upload_rgb"], ui["upload_depth"], ui["upload_seg"],
                          ui["intrinsics"], ui["extrinsics"], ui["labels"]], out,
                     api_name=False)

    fn, out = _bind(handlers.on_plan, ui, pool, ("chat", *views_out))
    ui["plan"].click(fn, [ui["state"], ui["command"], ui["video"], ui["stage_pick"],
                          ui["chat"]], out, api_name=False)

    # a live edit shows the check, diff, stage table, poses and the 3D view in one update
    # (the view is redrawn in place in the browser: geomanip.web.trajectory_view)
    fn, out = _bind(handlers.on_edit, ui, pool, views_out)
    ui["program"].input(fn, [ui["state"], ui["program"], ui["stage_pick"]], out,
                        trigger_mode="always_last", show_progress="hidden", api_name=False,
                        queue=False)
    ui["plot"].change(None, [ui["plot"]], None, js=trajectory_view.DRAW_JS, queue=False,
                      api_name=False, show_progress="hidden")

    # the stage selector redraws blocks (iii)-(v) only (not counted: the dropdown may send
    # its input event twice)
    fn, out = _bind(handlers.on_stage, ui, pool, ("terms", "code", "overlay", "plot"),
                    counted=False)
    ui["stage_pick"].input(fn, [ui["state"], ui["stage_pick"]], out, api_name=False)

    fn, out = _bind(handlers.on_run, ui, pool, ("run_summary", "run_video", "run_archive",
                                                "diagnosis", "accept"))
    ui["run"].click(fn, [ui["state"]], out, api_name=False)

    fn, out = _bind(handlers.on_chat, ui, pool, ("chat", "chat_input", *views_out))
    chat_inputs = [ui["state"], ui["chat_input"], ui["chat"], ui["stage_pick"]]
    ui["chat_send"].click(fn, chat_inputs, out, api_name=False)
    ui["chat_input"].submit(fn, chat_inputs, out, api_name=False)

    fn, out = _bind(handlers.on_analyse, ui, pool, ("diagnosis", "accept"))
    ui["analyse"].click(fn, [ui["state"]], out, api_name=False)

    fn, out = _bind(handlers.on_accept, ui, pool, ("accept", *views_out))
    ui["accept"].click(fn, [ui["state"], ui["stage_pick"]], out, api_name=False)

    fn, out = _bind(handlers.on_ask, ui, pool, ("chat", *views_out))
    ui["ask"].click(fn, [ui["state"], ui["ask_input"], ui["chat"], ui["stage_pick"]], out,
                    api_name=False)

    def demo(bs: BrowserSession, request: str, demo_video: str | None, video: str | None,
             history: list[Any] | None, stage_value: str | None) -> handlers.Update:
        return handlers.on_demo(bs, request, demo_video or video, history, stage_value)

    demo.__name__ = "on_demo"
    fn, out = _bind(demo, ui, pool, ("chat", *views_out))
    ui["demo"].click(fn, [ui["state"], ui["demo_request"], ui["demo_video"], ui["video"],
                          ui["chat"], ui["stage_pick"]], out, api_name=False)

    fn, out = _bind(handlers.on_collect, ui, pool, ("collect_file",))
    ui["collect"].click(fn, [ui["state"], ui["collect_seeds"]], out, api_name=False)
