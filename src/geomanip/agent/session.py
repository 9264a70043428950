"""One browser session of the embodied agent: a scene, the current program, its preview, the
runs made, the conversation.

The data flows one way::

    scene (cameras) → program text ─validate→ program ─preview→ masks, cost terms, poses, paths
                         ↑                                   └─run→ record, video, archive
        plan / chat / failure / demonstration (model) · edit (user) · accept (analyser)

Every way of changing the program — a plan, a chat turn, a revision from a failure or from a
demonstration, a direct edit, an accepted proposal of the offline failure analyser — goes
through :meth:`AgentSession._apply`: it is validated, diffed against the current program
(:func:`~geomanip.agent.diff.diff_programs`) and made current, and the preview re-solves only
the stages whose inputs changed (:class:`~geomanip.agent.preview.Previewer`'s cache).
Nothing the analyser proposes is applied until :meth:`accept` is called with it.

Thread safety: the web server calls a session from a pool of threads; one lock serialises a
session's calls, and the simulator lives on the scene's own worker thread. Two sessions share
nothing but the process (each builds its own environment).

Files: everything a session writes goes under ``<runs_root>/session-<time>-<id>/``: one
``run_NNN/`` per run (result.json, program.txt, video.mp4, trajectory.npz and its .zip),
``collect_NNN/`` per data collection, ``llm/`` the model's attempts, and ``history.jsonl``, one
line per program change (source, request, diff, text).
"""

from __future__ import annotations

import json
import logging
import threading
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from geomanip.agent.types import ProgramDiff, ProgramPreview, Revision, Validation
from geomanip.errors import AgentError, GeomanipError
from geomanip.llm.config import LLMConfig

log = logging.getLogger(__name__)

DEFAULT_UPLOAD_BYTES = 20 * 1024 * 1024
"""The largest uploaded file the session reads (bytes)."""


@dataclass(frozen=True)
class SessionConfig:
    """Settings every session of one server shares.

    Attributes:
        runs_root: the folder each session's run directory is made in.
        llm: the model endpoint (``None``: offline — the library's programs, direct edits and
            the offline failure analyser only).
        max_upload_bytes: the largest uploaded file accepted.
        max_steps: the environment steps a run may take (``None``: the task's budget).
        demo_frames: frames of a video sent to the model.
        cost_mode: ``"typed"`` (every constraint compiled by the typed compiler), ``"auto"``
            (a constraint it cannot read becomes model-written cost code, run in the sandbox)
            or ``"code"`` (every constraint does); the code modes need ``llm``.
    """

    runs_root: Path = Path("runs/serve")
    llm: LLMConfig | None = None
    max_upload_bytes: int = DEFAULT_UPLOAD_BYTES
    max_steps: int | None = None
    demo_frames: int = 6
    cost_mode: str = "typed"

    def __post_init__(self) -> None:
        from geomanip.errors import ConfigError

        if self.cost_mode not in ("typed", "auto", "code"):
            raise ConfigError(f"unknown cost mode {self.cost_mode!r}; valid modes: typed, "
                              "auto, code")
        if self.cost_mode != "typed" and self.llm is None:
            raise ConfigError(f"cost mode {self.cost_mode!r} asks a model for cost code; give "
                              "an endpoint (--endpoint URL --model NAME) or use --cost-mode typed")


@dataclass(frozen=True)
class SceneInfo:
    """What the page shows of a loaded scene.

    Attributes:
        image: the camera's colour image, upright, (H, W, 3) uint8.
        command: the scene's default task in words.
        can_run: whether the scene has a simulator to run in (an uploaded frame has none).
        description: one line naming the scene.
    """

    image: NDArray[np.uint8]
    command: str
    can_run: bool
    description: str


@dataclass(frozen=True)
class EditResult:
    """The outcome of a program change.

    Attributes:
        validation: the live check of the text.
        diff: what changed against the program before (empty when the text was refused).
        preview: the re-solved preview (the current one when the text was refused; ``None``
            without a scene).
        text: the program's text as it is now current (the refused text is not current).
        applied: whether the text became the current program.
    """

    validation: Validation
    diff: ProgramDiff
    preview: ProgramPreview | None
    text: str
    applied: bool


class AgentSession:
    """The agent behind one browser session (see the module docstring).

    Args:
        config: the server's settings.
        session_id: a name for the run directory (default: random).
    """

    def __init__(self, config: SessionConfig | None = None, session_id: str | None = None) -> None:
        self.config = config or SessionConfig()
        self.id = session_id or uuid.uuid4().hex[:10]
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.dir = Path(self.config.runs_root) / f"session-{stamp}-{self.id}"
        self._lock = threading.RLock()
        self._scene: Any = None
        self._previewer: Any = None
        self._program: Any = None
        self._text = ""
        self._source = ""
        self._preview: ProgramPreview | None = None
        self._runs: list[Any] = []
        self._collections = 0
        self._reviser: Any = None
        self._compiler: Any = None
        self._closed = False
        self.last_edit: EditResult | None = None
        self.revisions: list[Revision] = []

    # ------------------------------------------------------------------ state

    @property
    def has_model(self) -> bool:
        """A model endpoint is configured."""
        return self.config.llm is not None

    @property
    def scene(self) -> Any:
        """The loaded :class:`~geomanip.agent.scene.Scene` (``None`` before one is loaded)."""
        return self._scene

    @property
    def program(self) -> Any:
        """The current :class:`~geomanip.program.ir.TaskProgram` (``None`` before one)."""
        return self._program

    @property
    def program_text(self) -> str:
        """The current program's text."""
        return self._text

    @property
    def preview(self) -> ProgramPreview | None:
        """The current program's preview (``None`` without a program)."""
        return self._preview

    @property
    def runs(self) -> tuple[Any, ...]:
        """The runs made, oldest first (:class:`~geomanip.agent.runner.RunOutcome` each)."""
        return tuple(self._runs)

    @property
    def last_run(self) -> Any:
        """The latest run (``None`` before any)."""
        return self._runs[-1] if self._runs else None

    def _need_scene(self) -> Any:
        if self._scene is None:
            raise AgentError("no scene is loaded; pick a MetaWorld or LIBERO scene (or upload "
                             "an RGB-D frame) and press 'Load scene' first")
        return self._scene

    def _need_program(self) -> Any:
        if self._program is None:
            raise AgentError("there is no program yet; press 'Plan' (or write one in the "
                             "program editor) first")
        return self._program

    def _need_model(self, what: str) -> Any:
        if self.config.llm is None:
            raise AgentError(f"{what} needs a language model, and this server has none; start "
                             "it with `geomanip serve --endpoint URL --model NAME` (any "
                             "OpenAI-compatible server), or edit the program directly")
        if self._reviser is None:
            from geomanip.agent.revise import Reviser
            from geomanip.llm.client import LLMClient

            self._reviser = Reviser(LLMClient(self.config.llm), run_dir=self.dir / "llm",
                                    cost_mode=self.config.cost_mode)
        return self._reviser

    def _check_open(self) -> None:
        if self._closed:
            raise AgentError("this session was closed; reload the page to start a new one")

    # ------------------------------------------------------------------ scenes

    def load_scene(self, kind: str, task: str, seed: int = 0, camera: str | None = None) -> SceneInfo:
        """Load a simulated scene: ``kind`` ``"metaworld"`` (task, layout seed, camera) or
        ``"libero"`` (``suite/task``, init state ``seed``, camera). The program and preview are
        cleared; the runs made so far stay in the run directory.

        Raises:
            ConfigError: unknown kind, task or camera (the message lists the valid ones).
        """
        from geomanip.agent.scene import SceneSpec, load_scene

        with self._lock:
            self._check_open()
            spec = SceneSpec(kind=kind, task=task, seed=int(seed), camera=camera or "")
            scene = load_scene(spec)
            return self._set_scene(scene)

    def load_upload(self, *, rgb: str | Path | None, depth: str | Path | None,
                    intrinsics: str, extrinsics: str, segmentation: str | Path | None,
                    labels: str) -> SceneInfo:
        """Load an uploaded RGB-D frame (plan and preview only: there is no simulator).

        Raises:
            UploadError: a file or field is not what it must be (the message says what).
        """
        from geomanip.agent.scene import load_uploaded_scene
        from geomanip.errors import UploadError

        with self._lock:
            self._check_open()
            missing = [n for n, v in (("colour image", rgb), ("depth image", depth),
                                      ("segmentation", segmentation)) if not v]
            if missing:
                raise UploadError(f"missing upload: {', '.join(missing)}; an uploaded scene "
                                  "needs a colour image, a depth image (.npy metres or 16-bit "
                                  "PNG millimetres) and a segmentation of instance ids")
            scene = load_uploaded_scene(rgb, depth, intrinsics, extrinsics,  # type: ignore[arg-type]
                                        segmentation, labels,  # type: ignore[arg-type]
                                        max_bytes=self.config.max_upload_bytes)
            return self._set_scene(scene)

    def _set_scene(self, scene: Any) -> SceneInfo:
        from geomanip.agent.preview import Previewer

        if self._scene is not None:
            self._scene.close()
        self._scene = scene
        self._previewer = Previewer(scene)
        self._program, self._text, self._source, self._preview = None, "", "", None
        self.last_edit = None
        spec = scene.spec
        what = {"metaworld": f"MetaWorld {spec.task}, seed {spec.seed}, camera {spec.camera}",
                "libero": f"LIBERO {spec.task}, init {spec.seed}, camera {spec.camera}"}.get(
                    spec.kind, "uploaded RGB-D frame")
        log.info("session %s: scene %s", self.id, what)
        return SceneInfo(image=np.asarray(scene.display_rgb, dtype=np.uint8),
                         command=str(scene.command), can_run=bool(scene.can_run),
                         description=what)

    # ------------------------------------------------------------------ programs

    def validate(self, text: str) -> Validation:
        """The live check of ``text`` against the loaded scene (no scene: syntax and
        relations only)."""
        from geomanip.agent.validate import validate_program

        selector = self._scene.selector if self._scene is not None else None
        return validate_program(text, scene=selector,
                                code_fallback=self.config.cost_mode != "typed")

    def edit(self, text: str) -> EditResult:
        """A direct edit: a valid text becomes the current program and only the stages whose
        inputs changed are re-solved; an invalid one is refused (the validation's issues say
        where) and the current program stays."""
        with self._lock:
            self._check_open()
            return self._apply_text(text, source="edit", request="")

    def accept(self, proposal_text: str) -> EditResult:
        """Apply a proposal of the offline failure analyser (:meth:`diagnose`)."""
        with self._lock:
            self._check_open()
            return self._apply_text(proposal_text, source="analyser", request="accepted proposal")

    def plan(self, command: str, video: str | Path | None = None) -> Revision:
        """The first program for ``command``: the model's when an endpoint is configured
        (a command of several sentences becomes one program of many stages), else the scene's
        library program.

        Raises:
            AgentError: no scene, an empty command, or no model and no library program.
            LLMError: the model gave no usable program.
        """
        with self._lock:
            self._check_open()
            scene = self._need_scene()
            command = (command or "").strip() or str(scene.command)
            if not command:
                raise AgentError("the command is empty; type the task in words, e.g. "
                                 "'put the basketball into the hoop'")
            if self.config.llm is not None:
                reviser = self._need_model("planning")
                rev = reviser.plan(command, scene.display_rgb, video=video, scene=scene.selector)
            else:
                rev = self._library_revision(scene, command)
            self._apply_revision(rev)
            return rev

    def _library_revision(self, scene: Any, command: str) -> Revision:
        from geomanip.agent.diff import diff_programs

        lib = library_program(scene)
        if lib is None:
            raise AgentError("this server has no language model and the scene has no library "
                             "program; write the program in the editor, or start the server "
                             "with --endpoint URL --model NAME")
        program, text = lib
        if command != scene.command:
            log.info("session %s: no model; the scene's library program stands for %r",
                     self.id, command)
        return Revision(source="plan", request=command, text=text, program=program,
                        diff=diff_programs(self._program, program))

    def chat(self, message: str) -> Revision:
        """A chat turn: the model revises the current program (on-the-fly adaptation, e.g.
        "the height is too large"); the revision becomes current."""
        with self._lock:
            self._check_open()
            scene = self._need_scene()
            self._need_program()
            if not (message or "").strip():
                raise AgentError("the message is empty; say what to change, e.g. 'the height "
                                 "is too large'")
            rev = self._need_model("a chat turn").chat(message, self._text, scene.display_rgb,
                                                       scene=scene.selector)
            self._apply_revision(rev)
            return rev

    # ------------------------------------------------------------------ running

    def run(self) -> Any:
        """Execute the current program in the scene's simulator; the run's record, video and
        archive go to ``run_NNN/`` (:class:`~geomanip.agent.runner.RunOutcome`)."""
        from geomanip.agent.runner import run_program

        with self._lock:
            self._check_open()
            scene = self._need_scene()
            program = self._need_program()
            if not scene.can_run:
                raise AgentError("an uploaded frame has no simulator to run in; its program can "
                                 "be planned and previewed, and run on a robot of your own")
            run_dir = self.dir / f"run_{len(self._runs) + 1:03d}"
            out = run_program(scene, program, self._text, run_dir,
                              max_steps=self.config.max_steps, source=self._source or "web",
                              compile_fn=self._compiler)
            self._runs.append(out)
            return out

    def diagnose(self) -> Any:
        """The offline failure analyser's reading of the last run
        (:class:`~geomanip.agent.types.Diagnosis`); its proposal is not applied."""
        from geomanip.agent.failure import diagnose

        with self._lock:
            run = self.last_run
            if run is None:
                raise AgentError("there is no run to analyse yet; press 'Run' first")
            text = str(run.result.get("program", {}).get("text") or self._text)
            return diagnose(run.result, text)

    def ask_failure(self, question: str) -> Revision:
        """Learning from failure with the model: the last run's record and video frames go to
        the model with ``question``; the revision becomes current."""
        with self._lock:
            self._check_open()
            scene = self._need_scene()
            run = self.last_run
            if run is None:
                raise AgentError("there is no run to learn from yet; press 'Run' first")
            question = (question or "").strip() or "Why did it fail, and what should change?"
            rev = self._need_model("learning from a failure").from_failure(
                question, self._text, run.result, list(run.frames), scene=scene.selector)
            self._apply_revision(rev)
            return rev

    def learn_demo(self, request: str, video: str | Path | None = None) -> Revision:
        """Learning from a demonstration: frames of ``video`` (default: the last run's
        recording) go to the model with ``request``; the revision becomes current."""
        from geomanip.llm.images import sample_video

        with self._lock:
            self._check_open()
            scene = self._need_scene()
            self._need_program()
            if video:
                frames = sample_video(Path(video), self.config.demo_frames)
            elif self.last_run is not None and self.last_run.video is not None:
                frames = sample_video(Path(self.last_run.video), self.config.demo_frames)
            else:
                raise AgentError("no demonstration: upload a video (or run once, and its "
                                 "recording is used)")
            request = (request or "").strip() or "Follow the demonstration in the video."
            rev = self._need_model("learning from a demonstration").from_demo(
                request, self._text, frames, scene=scene.selector)
            self._apply_revision(rev)
            return rev

    def collect(self, seeds: Sequence[int]) -> Path:
        """Data collection: run the current program over ``seeds`` (same task and camera);
        returns the dataset archive."""
        from geomanip.agent.runner import collect

        with self._lock:
            self._check_open()
            scene = self._need_scene()
            program = self._need_program()
            if not scene.can_run:
                raise AgentError("an uploaded frame has no simulator: data collection needs a "
                                 "MetaWorld or LIBERO scene")
            seeds = [int(s) for s in seeds]
            if not seeds:
                raise AgentError("no seeds given; e.g. 0-4 or 0,3,7")
            self._collections += 1
            out = self.dir / f"collect_{self._collections:03d}"
            return Path(collect(scene, program, seeds, out, text=self._text,
                                source=self._source or "web"))

    # ------------------------------------------------------------------ applying changes

    def _apply_text(self, text: str, *, source: str, request: str) -> EditResult:
        from geomanip.agent.diff import diff_programs

        validation = self.validate(text)
        if not validation.ok:
            edit = EditResult(validation=validation, diff=ProgramDiff(), preview=self._preview,
                              text=self._text, applied=False)
            self.last_edit = edit
            return edit
        diff = diff_programs(self._program, validation.program)
        return self._make_current(validation.program, text, source=source, request=request,
                                  diff=diff, validation=validation)

    def _apply_revision(self, rev: Revision) -> None:
        self.revisions.append(rev)
        self._make_current(rev.program, rev.text, source=rev.source, request=rev.request,
                           diff=rev.diff, validation=self.validate(rev.text))

    def _make_current(self, program: Any, text: str, *, source: str, request: str,
                      diff: ProgramDiff, validation: Validation) -> EditResult:
        self._program, self._text, self._source = program, text, source
        if self._previewer is not None:
            self._use_compiler(program)
            self._preview = self._previewer.preview(program)
        else:
            self._preview = None
        edit = EditResult(validation=validation, diff=diff, preview=self._preview, text=text,
                          applied=True)
        self.last_edit = edit
        self._log_history(source, request, diff, text)
        return edit

    def _use_compiler(self, program: Any) -> None:
        """In a code mode, the program's own compiler (its stage numbers name the cost
        functions) for the preview and the runs; the previous program's workers closed."""
        if self.config.cost_mode == "typed":
            return
        from geomanip.execution.code_compile import code_fallback_compiler
        from geomanip.llm.client import LLMClient
        from geomanip.planning.code_mode import LLMCodeSource

        if self._compiler is not None:
            self._compiler.close()
        scene = self._need_scene()
        assert self.config.llm is not None  # SessionConfig refuses a code mode without one
        source = LLMCodeSource(LLMClient(self.config.llm), task=program.task or scene.command,
                               image=scene.display_rgb, run_dir=self.dir / "llm")
        self._compiler = code_fallback_compiler(program, source, self.config.cost_mode,
                                                selector=scene.selector)
        self._previewer.compile_fn = self._compiler

    def _log_history(self, source: str, request: str, diff: ProgramDiff, text: str) -> None:
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            entry = {"time": time.time(), "source": source, "request": request,
                     "changed_stages": list(diff.changed_stages),
                     "changes": [c.__dict__ for c in diff.changes], "text": text}
            with (self.dir / "history.jsonl").open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(entry) + "\n")
        except OSError as exc:  # the history is a record, not the session's state
            log.warning("session %s: could not write the history: %s", self.id, exc)

    # ------------------------------------------------------------------ lifetime

    def close(self) -> None:
        """Free the scene's simulator; idempotent. The run directory stays."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            if self._compiler is not None:
                self._compiler.close()
                self._compiler = None
            if self._scene is not None:
                try:
                    self._scene.close()
                except GeomanipError as exc:
                    log.warning("session %s: closing the scene: %s", self.id, exc)
                self._scene = None
            log.info("session %s closed", self.id)


def library_program(scene: Any) -> tuple[Any, str] | None:
    """The library's program for a simulated scene's task, ``(program, text)``; ``None`` for
    an uploaded frame or a task without one."""
    spec = scene.spec
    if spec.kind == "metaworld":
        from geomanip.planning.library import library_tasks, load_program

        task = spec.task.removesuffix("-v3")
        if task not in library_tasks("metaworld"):
            return None
        lib = load_program("metaworld", task)
        return lib.program, lib.text
    if spec.kind == "libero":
        from geomanip.envs.libero_tasks import resolve_task
        from geomanip.execution.libero_episode import libero_library_program

        try:
            libero = libero_library_program(resolve_task(spec.task))
        except GeomanipError:
            return None
        return libero.program, libero.text
    return None
