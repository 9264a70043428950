"""The page's event handlers: each reads the browser session's agent, calls it once, and
returns what changes on the page as ``{element name: value}``.

Names are those of :data:`geomanip.web.app.ELEMENTS`; :func:`geomanip.web.app.build_app`
maps them to components and wraps each handler so that a
:class:`~geomanip.errors.GeomanipError` shows its message in the status box and any other
exception shows ``internal error: <type>: <message> (logged)``, never a traceback.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import gradio as gr

from geomanip.agent.types import ProgramDiff, Validation
from geomanip.errors import AgentError, UploadError
from geomanip.web import views
from geomanip.web.sessions import BrowserSession

log = logging.getLogger(__name__)

Update = dict[str, Any]

PROGRAM_VIEWS = ("program", "issues", "diff", "stages", "pose", "terms", "code", "overlay",
                 "stage_pick", "plot")
"""The elements that follow the current program (blocks ii to v)."""

VIDEO_SUFFIXES = (".mp4", ".webm", ".avi", ".mov", ".mkv", ".gif")


def stage_views(bs: BrowserSession, stage_value: str | None) -> Update:
    """Blocks (iii) to (v) for the selected stage."""
    agent = bs.agent
    preview = agent.preview
    stage = views.parse_stage(stage_value, preview)
    return {
        "terms": views.term_table(preview, stage),
        "code": views.code_text(preview),
        "overlay": views.overlay(agent.scene, preview, stage),
        "plot": views.trajectory(preview, stage),
    }


def program_views(bs: BrowserSession, *, diff: ProgramDiff | None, what: str,
                  stage_value: str | None, set_text: bool = True,
                  validation: Validation | None = None) -> Update:
    """Every block after a program change: the text (unless the user is typing in it), its
    check (``validation``, else the current text checked now), the diff, the stage table,
    the poses, and the selected stage's views."""
    agent = bs.agent
    preview = agent.preview
    stage = views.parse_stage(stage_value, preview)
    if validation is None and agent.program_text:
        validation = agent.validate(agent.program_text)
    out: Update = {
        "issues": views.issues_text(validation),
        "diff": views.diff_text(diff, what),
        "stages": views.stage_table(preview),
        "pose": views.pose_readout(preview),
        "stage_pick": gr.Dropdown(choices=views.stage_choices(preview),
                                  value=str(stage) if stage is not None else views.ALL_STAGES),
        **stage_views(bs, str(stage) if stage is not None else None),
    }
    if set_text:
        out["program"] = agent.program_text
    return out


def check_upload(path: str | None, what: str, max_bytes: int,
                 suffixes: tuple[str, ...] = ()) -> str | None:
    """``path`` if it is a readable file within ``max_bytes`` with one of ``suffixes``.

    Raises:
        UploadError: too large, unreadable, or of the wrong kind.
    """
    if not path:
        return None
    from geomanip.agent.scene import check_upload_file

    p = check_upload_file(path, what, max_bytes)
    if suffixes and p.suffix.lower() not in suffixes:
        raise UploadError(f"the {what} {p.name!r} is not a video file; upload one of "
                          f"{', '.join(suffixes)}")
    return str(p)


# --------------------------------------------------------------------------- block (i)


def on_suite(suite: str, catalogue: Any) -> Update:
    """The task and camera choices of the picked suite; the upload fields for "upload"."""
    if suite == "libero":
        tasks = [(f"{k}: {words}", k) for k, words in catalogue.libero_tasks]
        cams = list(catalogue.libero_cameras)
        label = "init state"
    else:
        tasks = [(f"{t}: {words}" if words else t, t) for t, words in catalogue.metaworld_tasks]
        cams = list(catalogue.metaworld_cameras)
        label = "seed"
    sim = suite != "upload"
    return {
        "task": gr.Dropdown(choices=tasks, value=tasks[0][1] if tasks else None, visible=sim),
        "camera": gr.Dropdown(choices=cams, value=cams[0] if cams else None, visible=sim),
        "seed": gr.Number(label=label, visible=sim),
        "upload_group": gr.Group(visible=not sim),
    }


def on_load(bs: BrowserSession, suite: str, task: str | None, seed: float | None,
            camera: str | None, rgb: str | None, depth: str | None, segmentation: str | None,
            intrinsics: str, extrinsics: str, labels: str) -> Update:
    """Load the picked scene (or the uploaded frame); clears the program."""
    agent = bs.agent
    if suite == "upload":
        info = agent.load_upload(rgb=rgb, depth=depth, segmentation=segmentation,
                                 intrinsics=intrinsics or "", extrinsics=extrinsics or "",
                                 labels=labels or "")
    else:
        if not task:
            raise AgentError("pick a task first")
        if seed is None or float(seed) < 0 or float(seed) != int(seed):
            raise AgentError(f"the seed must be a whole number >= 0, got {seed}")
        info = agent.load_scene(suite, task, seed=int(seed), camera=camera or None)
    bs.outcome, bs.diagnosis = None, None
    return {
        "status": f"loaded {info.description}" + ("" if info.can_run else
                                                   " (no simulator: plan and preview only)"),
        "scene_image": info.image,
        "command": info.command,
        "program": "",
        "issues": "",
        "diff": "",
        "stages": views.stage_table(None),
        "pose": views.NO_PROGRAM,
        "terms": views.term_table(None, None),
        "code": "",
        "overlay": info.image,
        "stage_pick": gr.Dropdown(choices=views.stage_choices(None), value=views.ALL_STAGES),
        "plot": "",
        "run_summary": "",
        "run_video": None,
        "run_archive": None,
        "diagnosis": "",
        "accept": gr.Button(visible=False),
    }


def on_plan(bs: BrowserSession, command: str, video: str | None, stage_value: str | None,
            history: list[Any] | None) -> Update:
    """Plan the command (the model's program, or the scene's library program offline)."""
    video = check_upload(video, "video", bs.agent.config.max_upload_bytes, VIDEO_SUFFIXES)
    rev = bs.agent.plan(command, video=video)
    n = len(rev.program.stages)
    by = "the model" if bs.agent.has_model else "the program library (no model configured)"
    return {
        "status": f"planned {n} stage{'s' if n != 1 else ''} by {by}",
        "chat": _chat(history, f"Plan: {rev.request}", _revision_reply(rev, "plan")),
        **program_views(bs, diff=rev.diff, what="plan", stage_value=stage_value),
    }


# --------------------------------------------------------------------------- block (ii)


def on_edit(bs: BrowserSession, text: str, stage_value: str | None) -> Update:
    """A keystroke in the program editor: check it; a valid text is applied and re-solved."""
    agent = bs.agent
    if agent.scene is None:
        v = agent.validate(text)
        return {"issues": views.issues_text(v, applied=False),
                "status": "load a scene to solve the program"}
    res = agent.edit(text)
    if not res.applied:
        return {"issues": views.issues_text(res.validation, applied=False),
                "status": "the edit has problems; the last valid program stays"}
    resolved = res.preview.resolved if res.preview is not None else ()
    out = program_views(bs, diff=res.diff, what="edit", stage_value=stage_value, set_text=False,
                        validation=res.validation)
    out["status"] = ("edit applied; re-solved stage" + ("s " if len(resolved) != 1 else " ")
                     + ", ".join(map(str, resolved)) if resolved else
                     "edit applied; nothing to re-solve")
    return out


def on_stage(bs: BrowserSession, stage_value: str | None) -> Update:
    """The stage selector: blocks (iii) to (v) for that stage."""
    return stage_views(bs, stage_value)


# --------------------------------------------------------------------------- block (v)


def on_run(bs: BrowserSession) -> Update:
    """Run the current program in the simulator: video, result, archive."""
    out = bs.agent.run()
    bs.outcome, bs.diagnosis = out, None
    return {
        "status": f"run finished: {'success' if out.success else 'failed'} after {out.steps} steps",
        "run_summary": views.run_summary(out),
        "run_video": str(out.video) if out.video is not None else None,
        "run_archive": str(out.archive),
        "diagnosis": "",
        "accept": gr.Button(visible=False),
    }


# --------------------------------------------------------------------------- features


def on_chat(bs: BrowserSession, message: str, history: list[Any] | None,
            stage_value: str | None) -> Update:
    """A chat turn: the model revises the current program; the diff is shown."""
    rev = bs.agent.chat(message)
    return {
        "chat": _chat(history, message, _revision_reply(rev, "chat")),
        "chat_input": "",
        "status": "the model revised the program" if not rev.diff.empty else
                  "the model's revision changes nothing",
        **program_views(bs, diff=rev.diff, what="chat", stage_value=stage_value),
    }


def on_analyse(bs: BrowserSession) -> Update:
    """The offline failure analyser on the last run; its proposal waits for the accept button."""
    d = bs.agent.diagnose()
    bs.diagnosis = d
    return {
        "diagnosis": views.diagnosis_text(d),
        "accept": gr.Button(visible=d.proposal is not None),
        "status": f"diagnosis: {d.failure}" + (", a change is proposed" if d.proposal else ""),
    }


def on_accept(bs: BrowserSession, stage_value: str | None) -> Update:
    """Apply the diagnosis's proposal (only ever on this click)."""
    d = bs.diagnosis
    if d is None or d.proposal is None:
        raise AgentError("there is no proposal to accept; press 'Analyse failure' after a run")
    res = bs.agent.accept(d.proposal)
    if not res.applied:
        raise AgentError("the proposal does not validate against this scene: "
                         + views.issues_text(res.validation, applied=False))
    bs.diagnosis = None
    out = program_views(bs, diff=res.diff, what="accepted proposal", stage_value=stage_value,
                        validation=res.validation)
    out.update({"status": "proposal accepted; press Run to try it",
                "accept": gr.Button(visible=False)})
    return out


def on_ask(bs: BrowserSession, question: str, history: list[Any] | None,
           stage_value: str | None) -> Update:
    """Learning from failure with the model: the last run's record and frames and the question."""
    rev = bs.agent.ask_failure(question)
    return {
        "chat": _chat(history, f"About the failure: {rev.request}", _revision_reply(rev, "failure")),
        "status": "the model revised the program from the failed run",
        **program_views(bs, diff=rev.diff, what="from the failure", stage_value=stage_value),
    }


def on_demo(bs: BrowserSession, request: str, video: str | None, history: list[Any] | None,
            stage_value: str | None) -> Update:
    """Learning from a demonstration: the uploaded video, or the last run's recording."""
    video = check_upload(video, "demonstration video", bs.agent.config.max_upload_bytes,
                         VIDEO_SUFFIXES)
    rev = bs.agent.learn_demo(request, video=video)
    src = Path(video).name if video else "the last run's recording"
    return {
        "chat": _chat(history, f"Follow the demonstration ({src}): {rev.request}",
                      _revision_reply(rev, "demonstration")),
        "status": f"the model revised the program from {src}",
        **program_views(bs, diff=rev.diff, what="from the demonstration", stage_value=stage_value),
    }


def on_collect(bs: BrowserSession, seeds: str) -> Update:
    """Data collection over seeds; the dataset archive to download."""
    chosen = views.parse_seeds(seeds)
    path = bs.agent.collect(chosen)
    return {"collect_file": str(path),
            "status": f"collected {len(chosen)} episode{'s' if len(chosen) != 1 else ''}: "
                      f"{path.name}"}


def _revision_reply(rev: Any, what: str) -> str:
    diff = views.diff_text(rev.diff, what)
    n = len(rev.program.stages)
    return f"Revised program ({n} stage{'s' if n != 1 else ''}).\n\n```diff\n{diff}\n```"


def _chat(history: list[Any] | None, user: str, reply: str) -> list[dict[str, str]]:
    msgs = [m for m in (history or []) if isinstance(m, dict)]
    return [*msgs, {"role": "user", "content": user}, {"role": "assistant", "content": reply}]
