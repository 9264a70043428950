"""MetaWorld adapter against the real simulator (small images, short episodes)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from geomanip.envs.base import BACKGROUND, EnvAdapter
from geomanip.envs.metaworld import (
    EMPTY_CLOSED_OPENING,
    GRASP_MARGIN,
    GRIPPER_ROTATION,
    TASKS,
    MetaWorldEnv,
)
from geomanip.errors import EnvError
from geomanip.geometry.pose import Pose
from geomanip.perception.backproject import backproject_observation

CAMERAS = ("corner", "corner2", "corner3")


def sphere_fit(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Algebraic least-squares sphere: |p|² = 2 c·p + (r² − |c|²)."""
    A = np.c_[2.0 * points, np.ones(len(points))]
    b = (points**2).sum(axis=1)
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = x[:3]
    return c, float(np.sqrt(x[3] + c @ c))


@pytest.fixture(scope="module")
def basketball() -> Iterator[MetaWorldEnv]:
    env = MetaWorldEnv("basketball", camera_size=(320, 240))
    yield env
    env.close()


def test_unknown_task_lists_valid_names() -> None:
    with pytest.raises(EnvError) as info:
        MetaWorldEnv("juggle")
    for name in TASKS:
        assert name in str(info.value)


def test_a_closed_environment_says_so_and_what_to_do() -> None:
    """After close() every use raises, naming the task and the remedy; close() is idempotent."""
    env = MetaWorldEnv("handle-press", camera_size=(64, 48))
    env.reset(0)
    env.close()
    env.close()
    with pytest.raises(EnvError, match="handle-press environment is closed; build a new MetaWorldEnv"):
        env.observe("corner")
    with pytest.raises(EnvError, match="is closed"):
        env.reset(1)


def test_is_an_env_adapter(basketball: MetaWorldEnv) -> None:
    assert isinstance(basketball, EnvAdapter)
    assert basketball.translation_only


def test_same_seed_same_layout_different_seed_different_layout() -> None:
    a = MetaWorldEnv("shelf-place", camera_size=(64, 48))
    b = MetaWorldEnv("shelf-place", camera_size=(64, 48))
    try:
        a.reset(5)
        b.reset(5)
        obj_a, goal_a = a.ground_truth.object_positions()[0], a.ground_truth.goal_position()
        np.testing.assert_array_equal(obj_a, b.ground_truth.object_positions()[0])
        np.testing.assert_array_equal(goal_a, b.ground_truth.goal_position())
        b.reset(6)
        assert np.linalg.norm(b.ground_truth.object_positions()[0] - obj_a) > 1e-3
        assert np.linalg.norm(b.ground_truth.goal_position() - goal_a) > 1e-3
        a.reset(6)
        a.reset(5)  # an intervening episode does not change seed 5's layout
        np.testing.assert_array_equal(a.ground_truth.object_positions()[0], obj_a)
    finally:
        a.close()
        b.close()


def test_same_seed_same_actions_identical_trajectory(basketball: MetaWorldEnv) -> None:
    finals = []
    for _ in range(2):
        basketball.reset(3)
        start = basketball.ee_pose().translation
        basketball.execute([Pose(GRIPPER_ROTATION, start + [0.05, 0.03, -0.04])], gripper_closed=False)
        finals.append(basketball.ee_pose().translation.copy())
    np.testing.assert_array_equal(finals[0], finals[1])


@pytest.mark.parametrize("camera", CAMERAS)
def test_basketball_sphere_fit_matches_simulator(basketball: MetaWorldEnv, camera: str) -> None:
    basketball.reset(0)
    obs = basketball.observe(camera)
    ball = next(c for c in obs.candidates if c.label == "basketball")
    points = backproject_observation(obs, obs.segmentation == ball.segment_id)
    assert len(points) > 20
    centre, radius = sphere_fit(points)
    truth = basketball.ground_truth.body_position("bsktball")
    assert np.linalg.norm(centre - truth) < 0.002
    assert radius == pytest.approx(0.03, abs=0.002)
    # The raw centroid sees only the near surface: it is biased towards the camera.
    towards_camera = obs.T_world_camera[:3, 3] - truth
    assert (points.mean(axis=0) - truth) @ towards_camera > 0


@pytest.mark.parametrize("camera", CAMERAS)
def test_cube_bounding_box_centre_matches_simulator(camera: str) -> None:
    env = MetaWorldEnv("shelf-place", camera_size=(320, 240))
    try:
        env.reset(1)
        obs = env.observe(camera)
        cube = next(c for c in obs.candidates if c.label == "obj")
        points = backproject_observation(obs, obs.segmentation == cube.segment_id)
        centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
        truth = env.ground_truth.object_positions()[0]
        assert np.linalg.norm(centre - truth) < 0.007
        assert np.all(np.abs(centre - truth) < 0.005)
    finally:
        env.close()


def test_observation_frames_and_proprioception(basketball: MetaWorldEnv) -> None:
    basketball.reset(2)
    obs = basketball.observe("corner")
    R = obs.T_world_camera[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # The ball's true centre projects inside (or next to) its mask.
    p_cam = R.T @ (basketball.ground_truth.body_position("bsktball") - obs.T_world_camera[:3, 3])
    assert p_cam[2] > 0  # in front of the camera
    u, v = (obs.intrinsics.K @ (p_cam / p_cam[2]))[:2]
    ball = next(c for c in obs.candidates if c.label == "basketball")
    assert obs.segmentation[int(round(v)), int(round(u))] == ball.segment_id
    assert obs.depth_m.shape == (240, 320) and obs.rgb.shape == (240, 320, 3)
    present = set(np.unique(obs.segmentation).tolist()) - {BACKGROUND}
    assert present == {c.segment_id for c in obs.candidates}
    np.testing.assert_allclose(obs.ee_pose.rotation[:, 2], [0.0, 0.0, -1.0])
    np.testing.assert_allclose(obs.ee_pose.translation, basketball.ground_truth.hand_position())
    assert obs.gripper_opening == pytest.approx(1.0, abs=0.05)
    assert obs.step == 0


def test_robot_pixels_are_not_candidates(basketball: MetaWorldEnv) -> None:
    basketball.reset(0)
    labels = {c.label for c in basketball.observe("corner").candidates}
    assert labels <= {p.label for p in basketball.candidate_parts()}
    assert not any("right_" in label or "claw" in label or "pad" in label for label in labels)


def test_unknown_camera_lists_cameras(basketball: MetaWorldEnv) -> None:
    basketball.reset(0)
    with pytest.raises(EnvError, match="corner2"):
        basketball.observe("behindGripper")


def test_execute_reaches_target_and_counts_steps(basketball: MetaWorldEnv) -> None:
    basketball.reset(1)
    start = basketball.ee_pose().translation
    targets = [start + [0.08, 0.05, -0.05], start + [-0.06, 0.0, 0.02]]
    report = basketball.execute([Pose(GRIPPER_ROTATION, t) for t in targets], gripper_closed=False)
    assert report.reached
    assert report.final_error_m <= 0.01
    assert np.linalg.norm(basketball.ee_pose().translation - targets[-1]) == pytest.approx(
        report.final_error_m
    )
    assert 0 < report.steps == basketball.steps
    assert not report.truncated


def test_step_budget_is_never_exceeded() -> None:
    env = MetaWorldEnv("basketball", camera_size=(64, 48), max_steps=30)
    try:
        env.reset(0)
        far = env.ee_pose().translation + [0.3, 0.2, 0.0]
        report = env.execute([Pose(GRIPPER_ROTATION, far)], gripper_closed=False)
        assert report.truncated and not report.reached
        assert env.steps == 30 == report.steps
        again = env.execute([Pose(GRIPPER_ROTATION, far)], gripper_closed=False)
        assert again.truncated and again.steps == 0
        assert env.grasp() is False
        assert env.steps == 30
    finally:
        env.close()


def test_max_steps_beyond_horizon_is_refused() -> None:
    with pytest.raises(EnvError, match="1..500"):
        MetaWorldEnv("basketball", max_steps=501)


def test_grasp_detects_the_ball_and_not_air(basketball: MetaWorldEnv) -> None:
    basketball.reset(0)
    assert basketball.grasp() is False
    basketball.release()
    ball = basketball.ground_truth.body_position("bsktball")
    basketball.execute(
        [Pose(GRIPPER_ROTATION, ball + [0, 0, 0.1]), Pose(GRIPPER_ROTATION, ball)],
        gripper_closed=False,
    )
    assert basketball.grasp() is True
    lift = basketball.ee_pose().translation + [0, 0, 0.1]
    basketball.execute([Pose(GRIPPER_ROTATION, lift)], gripper_closed=True)
    assert basketball.ground_truth.body_position("bsktball")[2] > ball[2] + 0.05
    assert basketball.holding()
    basketball.release()
    assert not basketball.holding()


@pytest.mark.parametrize("task", ["basketball", "hammer", "assembly"])
def test_grasp_feels_each_object_the_fingers_stop_on(task: str) -> None:
    """In the library episode of each task that grasps something the fingers can feel (the
    ball, the hammer's handle, the ring's handle), ``grasp()`` — opening only — says True at
    the grasp and False on empty air with the same closing."""
    from geomanip.execution.episode import EpisodeConfig, run_metaworld_episode

    env = MetaWorldEnv(task, camera_size=(320, 240))
    answers: list[bool] = []
    inner = env.grasp

    def recording(*args: object, **kwargs: object) -> bool:
        ok = inner(*args, **kwargs)  # type: ignore[arg-type]
        answers.append(ok)
        return ok

    try:
        env.grasp = recording  # type: ignore[method-assign]
        res = run_metaworld_episode(EpisodeConfig(task=task, seed=0, camera="corner"), env=env)
        assert res.success and answers and answers[0] is True, (task, answers)
        env.reset(0)
        assert inner() is False  # the same close on nothing: the opening reaches empty-closed
        assert env.gripper_opening() < EMPTY_CLOSED_OPENING + GRASP_MARGIN
    finally:
        env.close()


def test_the_small_cube_is_too_thin_to_feel_so_vision_verifies_it() -> None:
    """The 4 cm cube is held by the fingertips with both finger joints at their limits: the
    opening is the empty one, so ``grasp()`` says False and ``holding()`` too — yet the cube
    rises with the hand, which only the image can tell (the executor's check)."""
    env = MetaWorldEnv("shelf-place", camera_size=(64, 48))
    try:
        env.reset(0)
        cube = env.ground_truth.object_positions()[0]
        env.execute(
            [Pose(GRIPPER_ROTATION, cube + [0, 0, 0.1]), Pose(GRIPPER_ROTATION, cube + [0, 0, 0.02])],
            gripper_closed=False,
        )
        assert env.grasp() is False
        assert abs(env.gripper_opening() - EMPTY_CLOSED_OPENING) < 0.02
        env.execute([Pose(GRIPPER_ROTATION, env.ee_pose().translation + [0, 0, 0.1])], gripper_closed=True)
        assert not env.holding()
        assert env.ground_truth.object_positions()[0][2] > cube[2] + 0.05
    finally:
        env.close()


def test_the_adapter_has_no_see_through_render_and_no_contact_sensor(basketball: MetaWorldEnv) -> None:
    """Nothing renders a part alone and nothing reads which bodies the pads touch."""
    import inspect

    from geomanip.envs.render import SceneRenderer

    for name in ("isolated_view", "part_is_static", "_pads_touch_same_object", "_isolated_cache"):
        assert not hasattr(basketball, name), name
    assert set(inspect.signature(SceneRenderer.render).parameters) == {"self", "data", "camera", "rgb"}
    source = inspect.getsource(MetaWorldEnv)
    for word in ("data.contact", ".ncon", "only_geoms"):
        assert word not in source, word


def test_pressing_the_button_raises_success() -> None:
    env = MetaWorldEnv("button-press-topdown", camera_size=(64, 48))
    try:
        env.reset(0)
        assert not env.success()
        button = env.ground_truth.geom_position("button")
        report = env.execute(
            [Pose(GRIPPER_ROTATION, button + [0, 0, 0.08]), Pose(GRIPPER_ROTATION, button - [0, 0, 0.1])],
            gripper_closed=True,
        )
        assert report.success_seen and env.success()
        assert not report.reached  # the button stops the hand: the last waypoint stalls
    finally:
        env.close()


def test_video_frames_are_upright_and_recorded() -> None:
    env = MetaWorldEnv("basketball", camera_size=(64, 48), record_video=True, video_every=5)
    try:
        env.reset(0)
        frame0 = env.frames[0]
        np.testing.assert_array_equal(frame0, np.rot90(env.observe("corner").rgb, 2))
        env.hold(10, gripper_closed=False)
        assert len(env.frames) == 3
    finally:
        env.close()


@pytest.mark.parametrize("task", sorted(TASKS))
def test_every_task_shows_its_parts(task: str) -> None:
    env = MetaWorldEnv(task, camera_size=(160, 120))
    try:
        env.reset(0)
        seen: set[str] = set()
        for camera in CAMERAS:
            seen |= {c.label for c in env.observe(camera).candidates}
        main = {p.label for p in env.candidate_parts()} - {"tablelink"}
        assert len(seen & main) >= len(main) - 1, f"{task}: saw {seen}, parts {main}"
    finally:
        env.close()


def test_observation_without_colour_has_the_same_geometry(basketball: MetaWorldEnv) -> None:
    """``observe(camera, rgb=False)`` skips the colour image (``None``, never a fake one) and
    gives exactly the depth, segmentation and candidates of the full observation."""
    basketball.reset(4)
    full = basketball.observe("corner2")
    bare = basketball.observe("corner2", rgb=False)
    assert full.rgb is not None and full.rgb.any()
    assert bare.rgb is None
    np.testing.assert_array_equal(bare.depth_m, full.depth_m)
    np.testing.assert_array_equal(bare.segmentation, full.segmentation)
    assert bare.candidates == full.candidates


@pytest.mark.parametrize(("task", "label"), [("assembly", "peg"), ("door-open", "doorlockB")])
def test_first_observation_after_reset_shows_the_new_layout(task: str, label: str) -> None:
    """MetaWorld's reset moves some bodies in the model without a forward pass; the adapter's
    reset makes the very first render current: it equals the render after an idle step and
    differs from the previous seed's layout."""
    env = MetaWorldEnv(task, camera_size=(160, 120))
    try:
        sid = env._part_by_label(label).segment_id
        env.reset(1)
        old = env.observe("corner", rgb=False).segmentation == sid
        env.reset(2)
        first = env.observe("corner", rgb=False).segmentation == sid
        env.hold(1, gripper_closed=False)
        after_step = env.observe("corner", rgb=False).segmentation == sid
        assert first.sum() > 20
        assert (first ^ after_step).sum() <= 0.1 * first.sum()  # the same layout
        assert (first ^ old).sum() > 0.5 * first.sum()  # not the previous one
    finally:
        env.close()


def test_tracking_stops_at_the_first_success() -> None:
    """The episode is over at the first step with the success flag: ``execute`` returns there,
    before the rest of the waypoints."""
    env = MetaWorldEnv("button-press-topdown", camera_size=(64, 48))
    try:
        env.reset(0)
        button = env.ground_truth.geom_position("button")
        far = Pose(GRIPPER_ROTATION, env.ee_pose().translation)
        report = env.execute(
            [Pose(GRIPPER_ROTATION, button + [0, 0, 0.08]), Pose(GRIPPER_ROTATION, button - [0, 0, 0.1]), far],
            gripper_closed=True,
        )
        assert report.success_seen and env.success()
        assert any("task success" in n for n in report.notes)
        assert np.linalg.norm(env.ee_pose().translation - far.translation) > 0.1  # never went back
    finally:
        env.close()


def test_a_waypoint_outside_the_mocap_box_stops_at_the_nearest_reachable_point(basketball: MetaWorldEnv) -> None:
    """Below the mocap box's floor the hand stops where the box allows (not after a stall),
    and the report says the waypoint was clipped and not reached."""
    basketball.reset(0)
    start = basketball.ee_pose().translation
    below = Pose(GRIPPER_ROTATION, np.array([start[0], start[1], -0.2]))
    report = basketball.execute([below], gripper_closed=False)
    assert not report.reached
    assert any("clipped" in n for n in report.notes)
    assert not any("stalled" in n for n in report.notes)
    low_z = basketball._mw.mocap_low[2] - basketball._rest_offset[2]
    assert abs(basketball.ee_pose().translation[2] - low_z) <= 0.01
    assert report.steps < 40
