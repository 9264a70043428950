"""A small synthetic scene for the vision-language perception tests (not a test module).

A 64 × 96 grey image with a red door (its yellow handle on it) on the left and a blue box on
the right; segmentation ids 1 (door), 2 (handle), 3 (box); depth 1 m everywhere; an upright
camera at the world origin.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from geomanip.envs.base import CameraIntrinsics, CandidatePart, Observation
from geomanip.geometry.pose import Pose
from geomanip.llm.client import LLMClient
from geomanip.perception.candidates import CandidateMask, candidates
from tests.llm.server import ScriptedServer, config_for

HEIGHT, WIDTH = 64, 96
DOOR = (slice(10, 50), slice(10, 40))
HANDLE = (slice(28, 33), slice(33, 38))
BOX = (slice(15, 45), slice(60, 90))


def make_observation(upside_down: bool = False) -> Observation:
    """The scene; with ``upside_down`` the camera is turned by π about its optical axis."""
    rgb = np.full((HEIGHT, WIDTH, 3), 128, np.uint8)
    seg = np.zeros((HEIGHT, WIDTH), np.int32)
    rgb[DOOR] = (200, 30, 30)
    seg[DOOR] = 1
    rgb[HANDLE] = (230, 220, 40)
    seg[HANDLE] = 2
    rgb[BOX] = (30, 40, 210)
    seg[BOX] = 3
    T = np.eye(4)
    if upside_down:
        T[:3, :3] = np.diag([-1.0, -1.0, 1.0]) @ np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    return Observation(
        camera="test",
        rgb=rgb,
        depth_m=np.ones((HEIGHT, WIDTH), np.float32),
        segmentation=seg,
        candidates=(CandidatePart(1, "door"), CandidatePart(2, "handle"), CandidatePart(3, "box")),
        intrinsics=CameraIntrinsics(50.0, 50.0, WIDTH / 2, HEIGHT / 2, WIDTH, HEIGHT),
        T_world_camera=T,
        ee_pose=Pose.identity(),
        gripper_opening=1.0,
    )


def scene_candidates(obs: Observation) -> list[CandidateMask]:
    return candidates(obs)


@pytest.fixture
def server() -> Iterator[ScriptedServer]:
    with ScriptedServer() as s:
        yield s


@pytest.fixture
def client(server: ScriptedServer, tmp_path: Path) -> LLMClient:
    return LLMClient(config_for(server, tmp_path / "cache"))
