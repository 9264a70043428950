"""The simulator worker thread, scene loading (MetaWorld, real MuJoCo) and uploaded RGB-D frames."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from geomanip.agent.scene import (
    Scene,
    SceneSpec,
    load_scene,
    load_uploaded_scene,
    scene_catalogue,
)
from geomanip.agent.sim_worker import SimWorker
from geomanip.envs.base import BACKGROUND
from geomanip.errors import AgentError, ConfigError, UploadError
from geomanip.perception.candidates import candidates
from geomanip.program.ir import PartRef

# --------------------------------------------------------------------------- SimWorker


def test_two_workers_run_calls_on_their_own_threads() -> None:
    a, b = SimWorker("a"), SimWorker("b")
    try:
        ta = {a.call(threading.get_ident) for _ in range(5)}
        tb = {b.call(threading.get_ident) for _ in range(5)}
        assert len(ta) == 1 and len(tb) == 1  # every call of one worker: one thread
        assert ta != tb
        assert threading.get_ident() not in ta | tb
        assert ta == {a.thread_id}
        assert a.call(lambda x, y=0: x + y, 2, y=3) == 5
        # calls from many caller threads run one at a time, all on the worker's thread
        seen: list[int] = []
        threads = [threading.Thread(target=lambda: seen.append(a.call(threading.get_ident)))
                   for _ in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert set(seen) == ta and len(seen) == 8
    finally:
        a.close()
        b.close()


def test_exceptions_propagate_and_close_runs_hooks_once() -> None:
    w = SimWorker("boom")

    def fail() -> None:
        raise ValueError("the simulator said no")

    with pytest.raises(ValueError, match="the simulator said no"):
        w.call(fail)
    assert w.call(lambda: 7) == 7  # the worker survives an exception
    ran: list[int] = []
    w.on_close(lambda: ran.append(threading.get_ident()))
    tid = w.thread_id
    w.close()
    w.close()  # idempotent
    assert ran == [tid]
    with pytest.raises(AgentError, match="closed"):
        w.call(lambda: 1)


# --------------------------------------------------------------------------- catalogue


def test_catalogue_lists_library_tasks_without_importing_simulators() -> None:
    code = ("import sys, json; from geomanip.agent.scene import scene_catalogue; c = scene_catalogue();"
            "print(json.dumps([dict(c.metaworld_tasks), dict(c.libero_tasks), "
            "'mujoco' in sys.modules, 'libero' in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    mw, lib, mujoco_imported, libero_imported = json.loads(out.stdout.strip().splitlines()[-1])
    assert not mujoco_imported and not libero_imported
    assert mw["basketball"] == "put the basketball into the hoop"
    assert "libero_goal/0" in lib and lib["libero_goal/0"] == "open the middle drawer of the cabinet"
    c = scene_catalogue()
    assert "corner" in c.metaworld_cameras and "agentview" in c.libero_cameras
    assert set(c.libero_suites) >= {"libero_goal", "libero_spatial"}


# --------------------------------------------------------------------------- simulated scenes


def test_bad_specs_list_the_valid_values() -> None:
    with pytest.raises(ConfigError, match="valid tasks: .*basketball"):
        load_scene(SceneSpec("metaworld", "no-such-task"))
    with pytest.raises(ConfigError, match="valid cameras: corner, corner2"):
        load_scene(SceneSpec("metaworld", "basketball", camera="behind"))
    with pytest.raises(ConfigError, match="seed is an integer ≥ 0"):
        load_scene(SceneSpec("metaworld", "basketball", seed=-1))
    with pytest.raises(ConfigError, match="valid kinds: metaworld, libero, upload"):
        load_scene(SceneSpec("isaac", "basketball"))


def test_two_scenes_hold_their_own_environments() -> None:
    a = load_scene(SceneSpec("metaworld", "basketball-v3", seed=0))  # default camera, size
    assert a.spec == SceneSpec("metaworld", "basketball", 0, "corner", (320, 240))
    b = load_scene(SceneSpec("metaworld", "button-press", seed=2, camera="corner2"))
    assert b.spec == SceneSpec("metaworld", "button-press", 2, "corner2", (320, 240))
    try:
        assert a.env is not b.env and a.worker is not b.worker
        assert a.worker is not None and b.worker is not None
        assert a.worker.thread_id != b.worker.thread_id
        assert a.command == "put the basketball into the hoop"
        assert a.can_run and b.can_run
        obs = a.observation
        assert obs.rgb is not None and obs.rgb.shape == (240, 320, 3)
        assert {c.label for c in obs.candidates} >= {"basketball", "hooplink"}
        # MetaWorld's corner camera is upside down: the display image is turned by π
        assert a.flipped
        np.testing.assert_array_equal(a.display_rgb, np.rot90(obs.rgb, 2))
        pick = a.selector.select(PartRef("body", "basketball"), obs, candidates(obs))
        assert pick.candidate.label == "basketball"
        # both environments stay usable: building the second closed nothing
        assert a.reset().step == 0 and b.reset().step == 0
        assert a.version == 1
    finally:
        a.close()
        b.close()
    assert not a.can_run
    with pytest.raises(AgentError):
        a.reset()


# --------------------------------------------------------------------------- uploads

H, W = 30, 40
FX = FY = 50.0
CX, CY = W / 2, H / 2
# camera 1 m above the origin looking straight down (OpenCV frame: z forward = world −z)
T_DOWN: list[list[float]] = [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]]


def _frame(tmp: Path, **over: Any) -> dict[str, Any]:
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[5:15, 5:15] = (200, 30, 30)
    rgb[15:25, 20:35] = (30, 30, 200)
    Image.fromarray(rgb).save(tmp / "rgb.png")
    depth = np.full((H, W), 1.0, np.float32)
    depth[5:15, 5:15] = 0.9
    depth[15:25, 20:35] = 0.95
    np.save(tmp / "depth.npy", depth)
    seg = np.zeros((H, W), np.uint8)
    seg[:, :] = 3
    seg[5:15, 5:15] = 1
    seg[15:25, 20:35] = 2
    Image.fromarray(seg).save(tmp / "seg.png")
    args: dict[str, Any] = {
        "rgb": tmp / "rgb.png", "depth": tmp / "depth.npy",
        "intrinsics": f"{FX} {FY} {CX} {CY}", "extrinsics": json.dumps(T_DOWN),
        "segmentation": tmp / "seg.png", "labels": "1: red cube\n2: blue box.lid\n3: table",
    }
    args.update(over)
    return args


def test_an_uploaded_frame_is_a_scene(tmp_path: Path) -> None:
    scene = load_uploaded_scene(**_frame(tmp_path))
    assert isinstance(scene, Scene) and not scene.can_run and scene.env is None
    obs = scene.observation
    assert obs.rgb is not None and obs.rgb.shape == (H, W, 3)
    assert obs.depth_m.shape == (H, W) and obs.intrinsics.width == W
    assert {c.label for c in obs.candidates} == {"red cube", "blue box.lid", "table"}
    assert int((obs.segmentation == BACKGROUND).sum()) == 0
    # the default gripper: 0.3 m above the labelled points' centroid, pointing down
    assert obs.ee_pose.translation[2] == pytest.approx(0.3 + np.mean(1.0 - obs.depth_m), abs=0.02)
    assert obs.ee_pose.rotation[2, 2] == -1.0
    sel = scene.selector
    pick = sel.select(PartRef("lid", "blue box"), obs, candidates(obs))
    assert pick.candidate.label == "blue box.lid"
    with pytest.raises(AgentError, match="uploaded frame"):
        scene.sim(lambda: 1)
    # JSON labels, a 3x3 matrix, 16 numbers and a given gripper position
    s2 = load_uploaded_scene(**_frame(
        tmp_path, labels=json.dumps({"1": "red cube", "2": "blue box.lid", "3": "table",
                                     "gripper": [0.1, 0.0, 0.5]}),
        intrinsics=json.dumps([[FX, 0, CX], [0, FY, CY], [0, 0, 1]]),
        extrinsics=" ".join(str(v) for row in T_DOWN for v in row)))
    np.testing.assert_allclose(s2.observation.ee_pose.translation, [0.1, 0.0, 0.5])
    # a 16-bit PNG depth in millimetres
    Image.fromarray((np.load(tmp_path / "depth.npy") * 1000).astype(np.uint16)).save(
        tmp_path / "depth.png")
    s3 = load_uploaded_scene(**_frame(tmp_path, depth=tmp_path / "depth.png"))
    np.testing.assert_allclose(s3.observation.depth_m, np.load(tmp_path / "depth.npy"), atol=1e-3)


def test_not_an_image(tmp_path: Path) -> None:
    fake = tmp_path / "notes.png"
    fake.write_text("this is a text file, not a picture")
    with pytest.raises(UploadError, match=r"'notes.png' is not an image .*PNG or JPEG"):
        load_uploaded_scene(**_frame(tmp_path, rgb=fake))


def test_depth_of_the_wrong_shape(tmp_path: Path) -> None:
    np.save(tmp_path / "small.npy", np.ones((20, 10), np.float32))
    with pytest.raises(UploadError, match="depth has shape 20×10, but the colour image is 30×40"):
        load_uploaded_scene(**_frame(tmp_path, depth=tmp_path / "small.npy"))


def test_a_file_over_the_limit(tmp_path: Path) -> None:
    big = tmp_path / "big.npy"
    np.save(big, np.ones((600, 600), np.float64))  # 2.9 MB
    with pytest.raises(UploadError, match=r"'big.npy' is 2.9 MB, over the 1.0 MB limit"):
        load_uploaded_scene(**_frame(tmp_path, depth=big), max_bytes=1_000_000)


def test_unreadable_numbers(tmp_path: Path) -> None:
    with pytest.raises(UploadError, match="intrinsics .* is not numbers or JSON"):
        load_uploaded_scene(**_frame(tmp_path, intrinsics="fx=fifty fy=?"))
    with pytest.raises(UploadError, match="intrinsics have shape \\(2,\\)"):
        load_uploaded_scene(**_frame(tmp_path, intrinsics="50 50"))
    with pytest.raises(UploadError, match="extrinsics have 9 numbers"):
        load_uploaded_scene(**_frame(tmp_path, extrinsics="1 0 0 0 1 0 0 0 1"))


def test_non_rigid_extrinsics(tmp_path: Path) -> None:
    scaled = [[2, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]]
    with pytest.raises(UploadError, match="not a rigid transform.*orthonormal"):
        load_uploaded_scene(**_frame(tmp_path, extrinsics=json.dumps(scaled)))
    mirrored = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]]
    with pytest.raises(UploadError, match="determinant \\+1 \\(it is -1.000\\)"):
        load_uploaded_scene(**_frame(tmp_path, extrinsics=json.dumps(mirrored)))


def test_segmentation_shape_mismatch(tmp_path: Path) -> None:
    Image.fromarray(np.ones((H, W + 2), np.uint8)).save(tmp_path / "seg_wide.png")
    with pytest.raises(UploadError, match="segmentation has shape 30×42, but the colour image is 30×40"):
        load_uploaded_scene(**_frame(tmp_path, segmentation=tmp_path / "seg_wide.png"))


def test_ids_without_labels(tmp_path: Path) -> None:
    with pytest.raises(UploadError, match=r"segmentation ids \[3\] have no label"):
        load_uploaded_scene(**_frame(tmp_path, labels="1: red cube\n2: blue box.lid"))
    with pytest.raises(UploadError, match="labels line 1 .*expected 'id: object name'"):
        load_uploaded_scene(**_frame(tmp_path, labels="red cube"))
