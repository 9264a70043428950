"""A simulated frame exported as upload files and loaded back is the same scene: the same
depth, camera and clouds, the same part words, the same solved goals (real MuJoCo)."""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy.spatial import cKDTree

from geomanip.agent.frame_export import FrameFiles, export_frame, upload_labels
from geomanip.agent.preview import Previewer
from geomanip.agent.scene import (
    Scene,
    SceneSpec,
    _vocabulary,
    load_scene,
    load_uploaded_scene,
    parse_labels,
)
from geomanip.agent.session import AgentSession, SessionConfig
from geomanip.envs.base import CandidatePart
from geomanip.errors import AgentError, ConfigError, UploadError
from geomanip.perception.backproject import backproject
from geomanip.planning.library import library_tasks, load_program

pytestmark = pytest.mark.timeout(180)

ROOT = Path(__file__).resolve().parents[2]
BASKETBALL = (ROOT / "programs" / "metaworld" / "basketball.txt").read_text()


@dataclass(frozen=True)
class Frame:
    sim: Scene
    files: FrameFiles
    upload: Scene


@pytest.fixture(scope="module")
def frame(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Frame]:
    sim = load_scene(SceneSpec("metaworld", "basketball", seed=0, camera="corner"))
    try:
        files = export_frame(sim, tmp_path_factory.mktemp("frame"))
        upload = load_uploaded_scene(**files.upload_arguments())
        yield Frame(sim, files, upload)
    finally:
        sim.close()


def _median_nearest(a: np.ndarray, b: np.ndarray) -> float:
    """The median distance from each point of ``a`` to its nearest point of ``b``."""
    assert len(a) and len(b)
    return float(np.median(cKDTree(b).query(a)[0]))


# --------------------------------------------------------------------------- the files


def test_files_are_in_the_documented_formats(frame: Frame) -> None:
    obs, f = frame.sim.observation, frame.files
    assert all(p.is_file() and p.parent == f.rgb.parent for p in f.all())
    with Image.open(f.rgb) as im:
        assert (im.format, im.mode, im.size) == ("PNG", "RGB", (320, 240))
        rgb = np.asarray(im)
    # the camera's own orientation (what depth and segmentation refer to), not the display's:
    # the corner camera is upside down, so the two differ
    assert frame.sim.flipped
    np.testing.assert_array_equal(rgb, obs.rgb)
    assert not np.array_equal(rgb, frame.sim.display_rgb)
    with Image.open(f.depth_png) as im:
        assert im.format == "PNG" and im.mode.startswith("I")
        mm = np.asarray(im)
    assert mm.shape == (240, 320) and int(mm.max()) <= 65535
    depth = np.load(f.depth_npy)
    assert depth.dtype == np.float32 and depth.shape == (240, 320)
    with Image.open(f.segmentation) as im:
        seg = np.asarray(im)
    assert seg.shape == (240, 320)
    ids = sorted(int(i) for i in np.unique(seg) if i != 0)
    assert ids == list(range(1, len(obs.candidates) + 1))
    lines = f.labels.read_text().splitlines()
    assert [int(line.split(":")[0]) for line in lines] == ids
    assert len(f.intrinsics.read_text().split()) == 4


def test_labels_are_in_the_scene_vocabulary_words(frame: Frame) -> None:
    names = dict(line.split(": ", 1) for line in frame.files.labels.read_text().splitlines())
    by_label = {c.label: names[str(k)] for k, c in enumerate(frame.sim.observation.candidates, 1)}
    assert by_label == {"basketball": "basketball", "hooplink": "hoop",
                        "backboardlink.pole": "hoop.pole",
                        "backboardlink.backboard": "hoop.backboard", "tablelink": "table.top"}


def test_every_library_program_part_resolves_as_in_simulation() -> None:
    """For every MetaWorld library program, each part maps onto the same candidates with the
    same mask operation in the upload's vocabulary as in the simulator's — except where the
    format cannot say it: a default label's own part word ("the rim of the hoop": the hoop's
    label in both, the geometry word "rim" only in the upload)."""
    from geomanip.envs.metaworld_scene import SCENES, metaworld_vocabulary
    from geomanip.perception.selection import LabelSelector

    known = {("basketball", "the rim of the hoop")}
    seen: set[tuple[str, str]] = set()
    for task in library_tasks("metaworld"):
        cands = tuple(CandidatePart(i, p.label) for i, p in enumerate(SCENES[task].parts))
        vocab = metaworld_vocabulary(task, cands)
        names, _ = parse_labels("\n".join(f"{k}: {v}"
                                          for k, v in upload_labels(vocab, cands).items()))
        upload_vocab, label_of = _vocabulary(names)
        sim, up = LabelSelector.from_vocabulary(vocab), LabelSelector.from_vocabulary(upload_vocab)
        for part in load_program("metaworld", task).program.parts:
            if part.is_robot:
                continue
            a, b = sim.resolve_part(part), up.resolve_part(part)
            ids_a = sorted(k for k, c in enumerate(cands, 1) if c.label in a.labels)
            ids_b = sorted(k for k, lbl in label_of.items() if lbl in b.labels)
            assert ids_a == ids_b, (task, part.key, a.text, b.text)
            if (task, part.key) in known:
                seen.add((task, part.key))
                assert (a.op, b.op) == (None, "rim"), (a.text, b.text)
            else:
                assert a.op == b.op, (task, part.key, a.text, b.text)
    assert seen == known


# --------------------------------------------------------------------------- the observation


def test_depth_camera_and_gripper_come_back(frame: Frame) -> None:
    a, b = frame.sim.observation, frame.upload.observation
    valid = np.isfinite(a.depth_m) & (a.depth_m > 0)
    np.testing.assert_array_equal(b.depth_m, np.where(valid, a.depth_m, 0.0))
    for k in ("fx", "fy", "cx", "cy", "width", "height"):
        assert getattr(b.intrinsics, k) == pytest.approx(getattr(a.intrinsics, k), abs=1e-12)
    np.testing.assert_allclose(b.T_world_camera, a.T_world_camera, atol=1e-12)
    np.testing.assert_allclose(b.ee_pose.translation, a.ee_pose.translation, atol=1e-12)
    np.testing.assert_allclose(b.ee_pose.rotation, a.ee_pose.rotation, atol=1e-12)
    # the 16-bit millimetre PNG: within 1 mm wherever there is depth, and the same holes
    png = load_uploaded_scene(**frame.files.upload_arguments(depth_png=True)).observation
    both = valid & (a.depth_m < 65.535)
    assert np.array_equal(png.depth_m > 0, both)
    assert float(np.abs(png.depth_m[both] - a.depth_m[both]).max()) <= 0.5e-3 + 1e-6


def test_each_candidate_cloud_comes_back(frame: Frame) -> None:
    a = frame.sim.observation
    png = load_uploaded_scene(**frame.files.upload_arguments(depth_png=True)).observation
    for obs in (frame.upload.observation, png):
        for k, cand in enumerate(a.candidates, start=1):
            ref = backproject(a.segmentation == cand.segment_id, a.depth_m, a.intrinsics,
                              a.T_world_camera)
            got = backproject(obs.segmentation == k, obs.depth_m, obs.intrinsics,
                              obs.T_world_camera)
            assert len(ref) > 0 and abs(len(got) - len(ref)) <= 0.01 * len(ref)
            assert _median_nearest(got, ref) < 2e-3 and _median_nearest(ref, got) < 2e-3, cand


def test_preview_solves_the_same_goals(frame: Frame) -> None:
    program = load_program("metaworld", "basketball").program
    sim_p, up_p = Previewer(frame.sim), Previewer(frame.upload)
    # an upload is solved as MetaWorld is: position only, the executor's defaults
    assert sim_p.config.solver.translation_only and up_p.config.solver.translation_only
    assert up_p.config.solver == sim_p.config.solver
    a, b = sim_p.preview(program), up_p.preview(program)
    assert a.errors == () and b.errors == ()
    assert set(a.clouds) == set(b.clouds)
    for part in a.clouds:
        # the parsed parts' clouds: the rim of the hoop is the hoop's mask in simulation and its
        # boundary band in the upload, a subset of it (test above)
        assert _median_nearest(b.clouds[part], a.clouds[part]) < 2e-3, part.key
        if part.key != "the rim of the hoop":
            assert _median_nearest(a.clouds[part], b.clouds[part]) < 2e-3, part.key
    assert [s.kind for s in a.stages] == [s.kind for s in b.stages] == \
        ["grasp", "move", "move", "release"]
    for sa, sb in zip(a.stages, b.stages, strict=True):
        assert sa.error is None and sb.error is None
        assert sa.satisfied and sb.satisfied
        assert float(np.linalg.norm(sa.goal.translation - sb.goal.translation)) < 0.01, sa.number
        np.testing.assert_allclose(sa.goal.rotation, sb.goal.rotation, atol=1e-9)


# --------------------------------------------------------------------------- the session


def test_session_previews_an_upload_and_refuses_to_run_it(frame: Frame, tmp_path: Path) -> None:
    session = AgentSession(SessionConfig(runs_root=tmp_path))
    try:
        info = session.load_upload(**frame.files.upload_arguments())
        assert not info.can_run and info.image.shape == (240, 320, 3)
        # shown upright like the simulated scene (the corner camera is upside down)
        np.testing.assert_array_equal(info.image, frame.sim.display_rgb)
        edit = session.edit(BASKETBALL)
        assert edit.applied and edit.validation.ok
        assert edit.preview is not None and edit.preview.errors == ()
        assert [s.error for s in edit.preview.stages] == [None] * 4
        with pytest.raises(AgentError, match="no simulator"):
            session.run()
        # the labels without the gripper position (labels.txt): the default start, 0.3 m
        # above the labelled points; the grasp and the later goals do not depend on it
        session.load_upload(**frame.files.upload_arguments(gripper=False))
        start = session.scene.observation.ee_pose.translation
        assert not np.allclose(start, frame.sim.observation.ee_pose.translation)
        again = session.edit(BASKETBALL).preview
        assert again is not None and edit.preview is not None
        for s1, s2 in zip(edit.preview.stages, again.stages, strict=True):
            assert float(np.linalg.norm(s1.goal.translation - s2.goal.translation)) < 0.01
    finally:
        session.close()


def test_a_depth_of_the_wrong_shape_names_both_shapes(frame: Frame, tmp_path: Path) -> None:
    args = frame.files.upload_arguments()
    depth = np.load(frame.files.depth_npy)
    bad = tmp_path / "depth.npy"
    np.save(bad, depth[:, :-1])
    bad_png = tmp_path / "depth.png"
    Image.fromarray(np.zeros((120, 160), dtype=np.uint16)).save(bad_png)
    session = AgentSession(SessionConfig(runs_root=tmp_path / "runs"))
    try:
        with pytest.raises(UploadError, match=r"240×319.*240×320"):
            session.load_upload(**{**args, "depth": bad})
        with pytest.raises(UploadError, match=r"120×160.*240×320"):
            session.load_upload(**{**args, "depth": bad_png})
        assert session.scene is None  # nothing was loaded
    finally:
        session.close()


# --------------------------------------------------------------------------- the command


def _parser() -> argparse.ArgumentParser:
    from geomanip.commands import export_frame as command

    parser = argparse.ArgumentParser(prog="geomanip")
    sub = parser.add_subparsers(dest="command", required=True)
    command.register(sub, None)
    return parser


def test_export_frame_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = _parser().parse_args(["export-frame", "metaworld:basketball", "--seed", "1",
                                 "--camera", "corner2", "--out", str(tmp_path / "bb1")])
    assert args.func(args) == 0
    printed = capsys.readouterr().out.splitlines()
    assert "metaworld:basketball seed 1 camera corner2" in printed[0]
    paths = [Path(p) for p in printed[1:]]
    assert {p.name for p in paths} == {"rgb.png", "depth.npy", "depth.png", "segmentation.png",
                                       "labels.txt", "labels.json", "intrinsics.txt",
                                       "extrinsics.json"}
    assert all(p.is_file() for p in paths)
    scene = load_uploaded_scene(
        tmp_path / "bb1" / "rgb.png", tmp_path / "bb1" / "depth.png",
        (tmp_path / "bb1" / "intrinsics.txt").read_text(),
        (tmp_path / "bb1" / "extrinsics.json").read_text(),
        tmp_path / "bb1" / "segmentation.png", (tmp_path / "bb1" / "labels.txt").read_text())
    assert {c.label for c in scene.observation.candidates} >= {"basketball", "hoop", "table.top"}


def test_export_frame_bad_targets_say_what_run_says() -> None:
    from geomanip.commands.run import parse_target

    parser = _parser()
    for target in ("metaworld:nope", "nowhere:basketball"):
        with pytest.raises(ConfigError) as expected:
            parse_target(target)
        args = parser.parse_args(["export-frame", target, "--out", "unused"])
        with pytest.raises(ConfigError) as got:
            args.func(args)
        assert str(got.value) == str(expected.value)
    args = parser.parse_args(["export-frame", "metaworld:basketball", "--init", "2",
                              "--out", "unused"])
    with pytest.raises(ConfigError, match="--init is the LIBERO init state"):
        args.func(args)
    args = parser.parse_args(["export-frame", "metaworld:basketball", "--camera", "nope",
                              "--out", "unused"])
    with pytest.raises(ConfigError, match="valid cameras"):
        args.func(args)
