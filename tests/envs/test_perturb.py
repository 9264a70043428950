"""Camera perturbations: the spec language, and the wrapper against the real simulator."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geomanip.envs.base import EnvAdapter
from geomanip.envs.metaworld import GRIPPER_ROTATION, MetaWorldEnv
from geomanip.envs.perturb import CameraPerturbation, PerturbedEnv, canonical_spec
from geomanip.errors import ConfigError, EnvError
from geomanip.geometry.pose import Pose
from geomanip.perception.backproject import backproject

SIZE = (160, 120)


# --------------------------------------------------------------------------- spec strings


def _decimals(lo: int, hi: int, places: int) -> st.SearchStrategy[str]:
    """Decimal strings k / 10^places for k in [lo, hi]."""
    return st.integers(lo, hi).map(lambda k: str(k / 10**places))


@settings(max_examples=200, deadline=None)
@given(
    noise=st.none() | _decimals(0, 1000, 4),
    dropout=st.none() | _decimals(0, 95, 2),
    scale=st.none() | _decimals(500, 2000, 3),
    rot=st.none() | _decimals(0, 450, 1),
    trans=st.none() | _decimals(0, 5000, 2),
)
def test_parse_print_is_identity(noise: str | None, dropout: str | None, scale: str | None,
                                 rot: str | None, trans: str | None) -> None:
    """parse(print(p)) == p and print(parse(print(p))) == print(p), for every valid spec."""
    items = [("depth-noise", noise), ("depth-dropout", dropout), ("depth-scale", scale),
             ("extrinsic-rot-deg", rot), ("extrinsic-trans-cm", trans)]
    spec = ",".join(f"{k}={v}" for k, v in reversed(items) if v is not None)
    p = CameraPerturbation.parse(spec)
    assert CameraPerturbation.parse(p.spec) == p
    assert canonical_spec(p.spec) == p.spec
    if trans is not None:
        assert p.extrinsic_trans_m == pytest.approx(float(trans) / 100, abs=1e-15)


@settings(max_examples=200, deadline=None)
@given(
    noise=st.floats(0.0, 0.1), dropout=st.floats(0.0, 0.95), scale=st.floats(0.5, 2.0),
    rot=st.floats(0.0, 45.0), trans=st.floats(0.0, 0.5),
)
def test_print_parse_is_identity_for_any_float(noise: float, dropout: float, scale: float,
                                               rot: float, trans: float) -> None:
    """Every valid value, however many digits, survives print then parse exactly."""
    p = CameraPerturbation(noise, dropout, scale, rot, trans)
    assert CameraPerturbation.parse(p.spec) == p


def test_the_issue_spec_reads_as_written() -> None:
    """The issue's example spec gives those magnitudes, in metres for the centimetre key."""
    p = CameraPerturbation.parse(
        "depth-noise=0.01,depth-dropout=0.3,depth-scale=1.03,extrinsic-rot-deg=3,extrinsic-trans-cm=2")
    assert p == CameraPerturbation(0.01, 0.3, 1.03, 3.0, 0.02)
    assert p.spec == "depth-noise=0.01,depth-dropout=0.3,depth-scale=1.03,extrinsic-rot-deg=3,extrinsic-trans-cm=2"


@pytest.mark.parametrize("spec", ["", "none", " none "])
def test_no_perturbation_spellings(spec: str) -> None:
    """'' and 'none' are the identity, printed as '' (label 'none')."""
    p = CameraPerturbation.parse(spec)
    assert p.is_identity and p.spec == "" and p.label == "none"


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("depth-nois=0.01", "unknown key 'depth-nois'"),
        ("depth-scale=3", "out of range"),
        ("depth-scale=0", "out of range"),
        ("depth-noise=-0.01", "out of range"),
        ("depth-dropout=1", "out of range"),
        ("extrinsic-rot-deg=nan", "out of range"),
        ("depth-noise=abc", "not a number"),
        ("depth-noise", "not KEY=VALUE"),
        ("depth-noise=0.01,depth-noise=0.02", "given twice"),
    ],
)
def test_bad_specs_name_the_valid_keys_and_ranges(spec: str, needle: str) -> None:
    """A bad spec is a ConfigError saying what was wrong and what is valid."""
    with pytest.raises(ConfigError, match=needle) as info:
        CameraPerturbation.parse(spec)
    assert "depth-" in str(info.value) or "extrinsic-" in str(info.value)
    if "unknown key" in needle:
        for key in ("depth-noise", "depth-dropout", "depth-scale", "extrinsic-rot-deg",
                    "extrinsic-trans-cm"):
            assert key in str(info.value)


# --------------------------------------------------------------------------- the wrapper


@pytest.fixture(scope="module")
def env() -> Iterator[MetaWorldEnv]:
    e = MetaWorldEnv("basketball", camera_size=SIZE)
    yield e
    e.close()


def _points(depth: np.ndarray, obs_like: object, T: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return backproject(mask, depth, obs_like.intrinsics, T)  # type: ignore[attr-defined]


def _rotation_angle(R: np.ndarray) -> float:
    return math.acos(float(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


@pytest.mark.parametrize("camera", ["corner", "corner3", "topview"])
def test_backprojection_differs_by_exactly_the_stated_error(env: MetaWorldEnv, camera: str) -> None:
    """Perturbed back-projected points = D ∘ (scale about the camera centre) of the true ones,
    with D a rotation of exactly 3° about the centre and a shift of exactly 2 cm."""
    p = CameraPerturbation(depth_scale=1.03, extrinsic_rot_deg=3.0, extrinsic_trans_m=0.02)
    wrapped = PerturbedEnv(env, p)
    wrapped.reset(4)
    true = env.observe(camera)
    seen = wrapped.observe(camera)
    err = wrapped.drawn[camera]
    R_true, R_seen = true.T_world_camera[:3, :3], seen.T_world_camera[:3, :3]
    c_true, c_seen = true.T_world_camera[:3, 3], seen.T_world_camera[:3, 3]
    assert math.degrees(_rotation_angle(R_seen @ R_true.T)) == pytest.approx(3.0, abs=1e-9)
    assert float(np.linalg.norm(c_seen - c_true)) == pytest.approx(0.02, abs=1e-12)
    assert np.allclose(R_seen.T @ R_seen, np.eye(3), atol=1e-12)
    mask = true.depth_m > 0
    assert mask.sum() > 1000
    pts_true = _points(true.depth_m, true, true.T_world_camera, mask)
    pts_seen = _points(seen.depth_m, seen, seen.T_world_camera, mask)
    scaled = c_true + 1.03 * (pts_true - c_true)
    D = err.world_transform(true.T_world_camera)
    expected = scaled @ D[:3, :3].T + D[:3, 3]
    assert np.abs(pts_seen - expected).max() < 1e-4  # float32 depth
    # and the error really moves points: far from the true ones at this size
    assert np.linalg.norm(pts_seen - pts_true, axis=1).mean() > 0.02


def test_rgb_segmentation_and_proprioception_are_untouched(env: MetaWorldEnv) -> None:
    """Only depth and the reported pose change; RGB, masks, intrinsics, ee pose do not."""
    wrapped = PerturbedEnv(env, CameraPerturbation.parse("depth-noise=0.01,depth-dropout=0.3,"
                                                          "extrinsic-rot-deg=3"))
    wrapped.reset(2)
    true, seen = env.observe("corner"), wrapped.observe("corner")
    assert true.rgb is not None and seen.rgb is not None
    assert np.array_equal(true.rgb, seen.rgb)
    assert np.array_equal(true.segmentation, seen.segmentation)
    assert true.candidates == seen.candidates and true.intrinsics == seen.intrinsics
    assert np.array_equal(true.ee_pose.translation, seen.ee_pose.translation)
    assert true.gripper_opening == seen.gripper_opening and true.step == seen.step
    assert not np.array_equal(true.depth_m, seen.depth_m)
    assert not np.allclose(true.T_world_camera, seen.T_world_camera)


def test_dropout_fraction_and_noise_sigma_match(env: MetaWorldEnv) -> None:
    """Exactly round(p·n) of the n depth pixels read 0; the rest carry noise of σ ≈ stated."""
    p, sigma = 0.3, 0.01
    wrapped = PerturbedEnv(env, CameraPerturbation(depth_noise_m=sigma, depth_dropout=p))
    wrapped.reset(1)
    true = env.observe("corner2", rgb=False)
    seen = wrapped.observe("corner2", rgb=False)
    valid = true.depth_m > 0
    dropped = valid & (seen.depth_m == 0)
    assert int(dropped.sum()) == round(p * int(valid.sum()))
    assert np.all(seen.depth_m[~valid] == 0)  # no depth stays no depth
    kept = valid & ~dropped
    residual = (seen.depth_m[kept].astype(np.float64) - true.depth_m[kept])
    assert abs(float(residual.mean())) < 4 * sigma / math.sqrt(kept.sum())
    assert float(residual.std()) == pytest.approx(sigma, rel=0.03)


def test_extrinsic_error_is_constant_per_episode_and_frames_are_fresh(env: MetaWorldEnv) -> None:
    """Within an episode the reported pose error stays the same; the noise differs per frame."""
    wrapped = PerturbedEnv(env, CameraPerturbation(depth_noise_m=0.005, extrinsic_rot_deg=2.0))
    wrapped.reset(3)
    a = wrapped.observe("corner", rgb=False)
    wrapped.hold(3, gripper_closed=False)
    b = wrapped.observe("corner", rgb=False)
    assert np.array_equal(a.T_world_camera, b.T_world_camera)
    assert not np.array_equal(a.depth_m, b.depth_m)


def test_reproducible_per_seed_and_camera(env: MetaWorldEnv) -> None:
    """Same seed → same images and poses; another seed or camera → another extrinsic error."""
    p = CameraPerturbation.parse("depth-noise=0.005,depth-dropout=0.1,extrinsic-rot-deg=2,"
                                 "extrinsic-trans-cm=1")
    wrapped = PerturbedEnv(env, p)
    runs = []
    for _ in range(2):
        wrapped.reset(5)
        o1 = wrapped.observe("corner", rgb=False)
        o2 = wrapped.observe("corner", rgb=False)
        runs.append((o1, o2, wrapped.drawn["corner"]))
    (a1, a2, ea), (b1, b2, eb) = runs
    assert np.array_equal(a1.depth_m, b1.depth_m) and np.array_equal(a2.depth_m, b2.depth_m)
    assert np.array_equal(a1.T_world_camera, b1.T_world_camera)
    assert np.array_equal(ea.axis, eb.axis) and np.array_equal(ea.direction, eb.direction)
    wrapped.reset(6)
    wrapped.observe("corner", rgb=False)
    wrapped.observe("corner2", rgb=False)
    assert not np.allclose(wrapped.drawn["corner"].axis, ea.axis)
    assert not np.allclose(wrapped.drawn["corner2"].axis, wrapped.drawn["corner"].axis)


def test_acting_and_scoring_are_the_wrapped_envs(env: MetaWorldEnv) -> None:
    """The same actions give the same trajectory, steps and success flag, wrapped or not."""
    def trace(adapter: object) -> tuple[object, ...]:
        adapter.reset(7)  # type: ignore[attr-defined]
        start = adapter.ee_pose().translation  # type: ignore[attr-defined]
        goal = Pose(GRIPPER_ROTATION, start + np.array([0.05, 0.0, -0.05]))
        rep = adapter.execute([goal], gripper_closed=False)  # type: ignore[attr-defined]
        closed = adapter.grasp()  # type: ignore[attr-defined]
        return (tuple(np.round(adapter.ee_pose().translation, 12)), rep.steps,  # type: ignore[attr-defined]
                rep.final_error_m, closed, adapter.steps, adapter.success(),  # type: ignore[attr-defined]
                adapter.holding())  # type: ignore[attr-defined]

    plain = trace(env)
    wrapped = PerturbedEnv(env, CameraPerturbation.parse("depth-scale=1.03,extrinsic-rot-deg=3"))
    assert trace(wrapped) == plain
    assert isinstance(wrapped, EnvAdapter)
    assert wrapped.cameras == env.cameras and wrapped.name == env.name
    assert wrapped.max_steps == env.max_steps and wrapped.translation_only


def test_identity_perturbation_changes_nothing(env: MetaWorldEnv) -> None:
    """The identity wrapper reports exactly what the camera does."""
    wrapped = PerturbedEnv(env, CameraPerturbation())
    wrapped.reset(0)
    a, b = env.observe("corner"), wrapped.observe("corner")
    assert np.array_equal(a.depth_m, b.depth_m) and np.array_equal(a.T_world_camera, b.T_world_camera)


def test_observe_before_reset_is_an_env_error(env: MetaWorldEnv) -> None:
    """A fresh wrapper has no episode seed: observing is a clear EnvError."""
    with pytest.raises(EnvError, match="reset"):
        PerturbedEnv(env, CameraPerturbation(depth_scale=1.02)).observe("corner")


def test_episode_config_perturb_wraps_the_env_and_shares_the_cached_one() -> None:
    """EpisodeConfig.perturb puts the env behind PerturbedEnv; cached_env reuses one base env
    across perturbations (and hands it out bare when there is none)."""
    from geomanip.execution.episode import EpisodeConfig, cached_env, close_cached_envs

    try:
        base = cached_env(EpisodeConfig("button-press", 0, image_size=SIZE))
        a = cached_env(EpisodeConfig("button-press", 0, image_size=SIZE, perturb="depth-scale=1.03"))
        b = cached_env(EpisodeConfig("button-press", 0, image_size=SIZE,
                                     perturb="extrinsic-rot-deg=2"))
        assert not isinstance(base, PerturbedEnv)
        assert isinstance(a, PerturbedEnv) and isinstance(b, PerturbedEnv)
        assert a.env is base and b.env is base
        assert a.perturbation == CameraPerturbation(depth_scale=1.03)
        assert b.perturbation == CameraPerturbation(extrinsic_rot_deg=2.0)
        with pytest.raises(ConfigError, match="valid keys"):
            cached_env(EpisodeConfig("button-press", 0, image_size=SIZE, perturb="depth=1"))
    finally:
        close_cached_envs()


def test_forwarded_methods_keep_the_wrapped_signatures(env: MetaWorldEnv) -> None:
    """Callers inspect signatures (the executor passes tolerances only to an execute that takes
    them, and rgb=False only to an observe that takes it): the wrapper must not hide them."""
    import inspect

    wrapped = PerturbedEnv(env, CameraPerturbation(extrinsic_trans_m=0.02))
    for name in ("execute", "grasp", "release", "hold", "holding", "ee_pose", "success"):
        assert inspect.signature(getattr(wrapped, name)) == inspect.signature(getattr(env, name))
    assert "rgb" in inspect.signature(wrapped.observe).parameters
    wrapped.reset(0)
    assert wrapped.observe("corner", rgb=False).rgb is None
    assert wrapped.observe("corner").rgb is not None


@pytest.mark.parametrize("task", ["basketball", "door-open"])
def test_an_identity_wrapper_changes_no_episode(task: str) -> None:
    """A whole episode through PerturbedEnv with no perturbation is step-for-step the
    unwrapped one (the wrapper adds nothing of its own to acting or perceiving)."""
    from geomanip.execution.episode import EpisodeConfig, run_metaworld_episode

    base = MetaWorldEnv(task)
    try:
        config = EpisodeConfig(task, 1, camera="corner2")
        plain = run_metaworld_episode(config, env=base).to_json()
        wrapped = run_metaworld_episode(config, env=PerturbedEnv(base, CameraPerturbation())).to_json()
    finally:
        base.close()
    for key in ("success", "steps", "replans", "stages", "flow", "error"):
        assert _untimed(wrapped[key]) == _untimed(plain[key]), key


def _untimed(value: object) -> object:
    """``value`` without its wall-time fields (keys ending in ``_s``), recursively."""
    if isinstance(value, dict):
        return {k: _untimed(v) for k, v in value.items() if not str(k).endswith("_s")}
    if isinstance(value, list):
        return [_untimed(v) for v in value]
    return value
