"""Rendering: the video decodes with the expected frames, contacts light up, force arrows scale with force."""

from __future__ import annotations

import dataclasses

import cv2
import mujoco
import numpy as np
import pytest
from conftest import SAMPLES

from refine.cli import main
from refine.errors import InputError
from refine.floor import Floor
from refine.io import load
from refine.io.result import read_result
from refine.metrics.forces import GRAVITY_MPS2
from refine.render import (
    ARROW_M_PER_BW,
    ARROW_RGBA,
    CONTACT_ON,
    Panel,
    _scene_xml,
    compare_output,
    headless_gl,
    platforms,
    video_frames,
    view_azimuth,
)

WALK = SAMPLES / "walk_noisy_world.npz"  # 151 frames at 60 fps


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A result.npz of the sample walk (contacts and kinematics: no forces, fast)."""
    out = tmp_path_factory.mktemp("run")
    assert main(["run", str(WALK), "-o", str(out), "--stages", "contacts,kinematics", "-q"]) == 0
    return out / "result.npz"


def _decode(path) -> list[np.ndarray]:
    capture = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    return frames


def test_video_frames_sample_the_motion_at_the_video_rate():
    frames = video_frames(151, 60.0, 30.0)
    assert len(frames) == 76 and frames[0] == 0 and frames[-1] == 150
    assert np.all(np.diff(frames) == 2)
    slow = video_frames(50, 25.0, 30.0)  # upsampling repeats frames, never runs past the last
    assert (len(slow) - 1) / 30 <= 49 / 25 < len(slow) / 30  # covers the motion to within one video frame
    assert np.all(np.diff(slow) >= 0) and np.all(np.diff(slow) <= 1) and slow[-1] <= 49


def test_render_cli_writes_a_decodable_side_by_side_video_and_strip(saved, tmp_path):
    video, strip = tmp_path / "v.mp4", tmp_path / "s.png"
    assert main(["render", str(saved), "-o", str(video), "--compare", str(WALK), "--size", "320x240",
                 "--png", str(strip), "-q"]) == 0
    frames = _decode(video)
    assert len(frames) == len(video_frames(151, 60.0, 30.0))
    assert frames[0].shape == (240, 320, 3)
    assert int(cv2.VideoCapture(str(video)).get(cv2.CAP_PROP_FRAME_COUNT)) == len(frames)
    left, right = frames[40][:, :160].astype(int), frames[40][:, 160:].astype(int)
    assert left.std() > 10 and right.std() > 10  # something drawn in both panels
    # input body orange on the left, refined body blue on the right
    assert np.mean(left[..., 2] > left[..., 0] + 60) > np.mean(right[..., 2] > right[..., 0] + 60) + 0.01
    assert np.mean(right[..., 0] > right[..., 2] + 60) > np.mean(left[..., 0] > left[..., 2] + 60) + 0.01
    image = cv2.imread(str(strip))
    assert image.shape == (2 * 240, 6 * 160, 3)


def test_the_compare_input_is_read_with_the_loader_options_and_the_results_rate(saved, tmp_path):
    """A pose file without joint names or a frame rate (as MediaPipe's landmarks come): --compare reads it with
    --skeleton, at the result's frame rate; without --skeleton the loader's error names the flag."""
    bare = tmp_path / "bare.npz"
    np.savez(bare, joints=load(WALK).joints)  # the canonical 19 joints in order, nothing else
    shown = compare_output(bare, 70.0, 60.0, skeleton="evalpack19")
    assert shown.motion.fps == 60.0 and shown.motion.n_frames == 151
    with pytest.raises(InputError, match="--skeleton"):
        compare_output(bare, 70.0, 60.0)
    assert main(["render", str(saved), "-o", str(tmp_path / "v.mp4"), "--compare", str(bare), "--skeleton",
                 "evalpack19", "--size", "160x120", "-q"]) == 0


def test_render_options_are_checked(saved, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["render", str(saved), "-o", str(tmp_path / "v.mp4"), "--size", "wide"])
    assert exc.value.code == 2
    assert main(["render", str(WALK), "-o", str(tmp_path / "v.mp4")]) == 2  # a pose file, not a result
    assert "not a refine result" in capsys.readouterr().err
    assert not (tmp_path / "v.mp4").exists()


def test_contacts_light_up_and_arrows_scale_with_force(saved):
    result = read_result(saved)
    labels = result.contacts.labels
    weight = result.mass * GRAVITY_MPS2
    forces = labels[..., None] * np.array([0.0, 0.0, 0.5 * weight])  # each planted point carries half the weight
    frames = np.arange(result.motion.n_frames)
    k = int(np.argmax(labels.sum(axis=1) == 2))  # a frame with two points planted
    assert labels[k].sum() == 2
    with headless_gl(320, 240):
        for shown, n_arrows in ((dataclasses.replace(result, forces=forces), 2), (result, 0)):
            panel = Panel(shown, result.mass, frames, (320, 240), 30.0, view_azimuth(result.motion), 1.8)
            try:
                image = panel.draw(k)
                scene = [panel.scene.geoms[i] for i in range(panel.scene.ngeom)]
            finally:
                panel.close()
            arrows = [g for g in scene if g.type == mujoco.mjtGeom.mjGEOM_CAPSULE and np.allclose(g.rgba, ARROW_RGBA)]
            lit = [g for g in scene if g.type == mujoco.mjtGeom.mjGEOM_SPHERE and np.allclose(g.rgba, CONTACT_ON)]
            assert len(lit) == 2 and len(arrows) == n_arrows
            for arrow in arrows:
                assert 2 * arrow.size[2] == pytest.approx(0.5 * ARROW_M_PER_BW, rel=1e-6)  # 0.5 body weights
            yellow = (image[..., 0] > 170) & (image[..., 1] > 140) & (image[..., 2] < 90)
            assert (yellow.sum() > 20) == (n_arrows > 0)
            if n_arrows:  # drawn at that length: 0.3 m against the 1.8 m the camera frames in ~0.6 H
                rows = np.flatnonzero(yellow.any(axis=1))
                assert np.ptp(rows) > 0.06 * image.shape[0], np.ptp(rows)


def test_run_render_writes_the_video_beside_the_report(tmp_path):
    out = tmp_path / "out"
    assert main(["run", str(WALK), "-o", str(out), "--stages", "contacts,kinematics", "--render", "-q"]) == 0
    assert (out / "report.html").is_file()
    frames = _decode(out / "video.mp4")
    assert len(frames) == len(video_frames(151, 60.0, 30.0)) and frames[0].shape == (480, 640, 3)


def test_a_raised_level_is_drawn_as_a_box_under_the_feet_that_stand_on_it():
    floor = Floor(np.array([0.0, 0.0, 1.0]), np.zeros(3), levels=(0.3,))
    points = np.zeros((10, 4, 3))
    points[:5, :, 0] = [0.0, 0.2, 0.0, 0.2]  # on the box for 5 frames, then on the floor 1 m ahead
    points[:5, :, 2] = 0.3
    points[5:, :, 0] = 1.0
    (centre, half), = platforms(floor, points, np.ones((10, 4), bool), margin=0.1)
    np.testing.assert_allclose(centre, [0.1, 0.0, 0.15])
    np.testing.assert_allclose(half, [0.2, 0.1, 0.15])
    body = "<mujoco><default><geom/></default><worldbody/></mujoco>"
    model = mujoco.MjModel.from_xml_string(_scene_xml(body, floor, 5.0, "1 1 1 1", 64, 48, [(centre, half)]))
    box = model.geom("level0")
    assert box.type[0] == mujoco.mjtGeom.mjGEOM_BOX
    np.testing.assert_allclose(box.size, half)


def test_camera_azimuth_from_facing_agrees_with_travel():
    """In place (no net travel) the camera takes the facing direction; for a walk both must agree."""
    walk = load(WALK)
    in_place = walk.with_joints(walk.joints - walk.joints[:, walk.index("pelvis")][:, None])
    travel, facing = view_azimuth(walk), view_azimuth(in_place)
    assert abs((travel - facing + 180) % 360 - 180) < 15
