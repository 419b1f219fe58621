"""Headless video of a result: the body model posed on each motion, panels side by side (before | after).

Each panel is one stage output (a :class:`~refine.pipeline.StageOutput` or a read-back
:class:`~refine.io.result.SavedResult`): its body model (bone lengths of that motion) on a checker
floor placed on that stage's floor plane, its four contact points lit green while in contact, and
its contact forces as arrows from where they act, ARROW_M_PER_BW metres per body weight. The camera
looks from the side of the travel (or facing) direction, 30 degrees towards the front, and follows
the pelvis smoothed over one second; every panel uses the same view, so they compare like for like.

Speed: the motion is sampled at the video fps (nearest frame) and posed once, vectorised; each panel
has one compiled model, one MjData, scene and offscreen buffer, reused for every frame. OpenGL is
headless: EGL, or OSMesa when ``MUJOCO_GL=osmesa``. The context is created here rather than
through ``mujoco.Renderer``, whose backend is fixed by ``MUJOCO_GL`` when mujoco is first imported
(refine imports it before this module).
"""

from __future__ import annotations

import importlib
import logging
import os
import time
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Protocol

import cv2
import mujoco
import numpy as np

from .body import BodyModel, estimate_bone_lengths, qpos_from_joints
from .config import RunConfig
from .contacts import ContactSchedule
from .errors import InputError, RefineError
from .floor import Floor
from .io import motion_from_raw, read_raw
from .io.atomic import atomic_path
from .io.result import is_result_file, read_result
from .metrics.forces import GRAVITY_MPS2
from .motion import Motion
from .pipeline import evaluate_input
from .skeletons import CONTACT_POINTS

log = logging.getLogger(__name__)

ARROW_M_PER_BW = 0.6
MIN_FORCE_BW = 0.01  # smaller forces draw no arrow
CAMERA_OBLIQUE_DEG = 30.0
CAMERA_ELEVATION_DEG = -12.0
CAMERA_DISTANCE_PER_HEIGHT = 2.2
SMOOTH_S = 1.0
KEY_FRAMES = 6
BODY_RGBA = {"input": "0.90 0.45 0.15 0.6"}  # other stages: AFTER_RGBA (the report's colours)
AFTER_RGBA = "0.25 0.45 0.75 0.6"  # translucent: force arrows run up through the legs
CONTACT_ON, CONTACT_OFF = (0.1, 0.85, 0.2, 1.0), (0.25, 0.25, 0.25, 1.0)
ARROW_RGBA = (0.95, 0.8, 0.1, 1.0)
# Forces are drawn as capsules: MuJoCo draws an mjGEOM_ARROW shorter than its connector's length
# (about 0.3-0.5 of it with mujoco 3.x here), a capsule spans exactly from the point to point + F.
FORCE_RADIUS_M = 0.015


class StageLike(Protocol):
    """What a panel shows: a stage output or a result read back from result.npz."""

    name: str
    motion: Motion
    contacts: ContactSchedule
    floor: Floor
    forces: np.ndarray | None
    force_points: np.ndarray | None


def compare_output(path: str | Path, mass: float, fps: float | None = None, skeleton: str | None = None,
                   up: str | None = None, units: str | float | None = None) -> StageLike:
    """What to show beside a result: another result.npz as saved, or a pose file evaluated as loaded
    (the pipeline's 'input' stage: default floor and rule-based contacts), read with the loader's ``skeleton``,
    ``up`` and ``units`` as ``refine run`` took them, at ``fps`` (the result's) when the file does not say."""
    if is_result_file(path):
        return read_result(path)
    raw = read_raw(path)
    motion = motion_from_raw(raw, path, skeleton=skeleton, fps=raw.fps or fps, up=up, units=units)
    return evaluate_input(motion, mass, RunConfig())


@contextmanager
def headless_gl(width: int, height: int) -> Iterator[None]:
    """A current headless OpenGL context (EGL, or OSMesa when ``MUJOCO_GL=osmesa``) for :class:`Panel`."""
    backend = "osmesa" if os.environ.get("MUJOCO_GL", "").lower() == "osmesa" else "egl"
    try:
        context = importlib.import_module(f"mujoco.{backend}").GLContext(width, height)
        context.make_current()
    except Exception as exc:
        raise RefineError(f"headless OpenGL ({backend}) is not available: {exc}; rendering needs EGL "
                          "(a GPU driver or Mesa) or MUJOCO_GL=osmesa") from None
    try:
        yield
    finally:
        context.free()


def video_frames(n_frames: int, motion_fps: float, fps: float) -> np.ndarray:
    """Motion frame shown in each video frame: round(k fps_motion / fps) for k = 0 .. K - 1, where
    K = floor((T - 1) fps / fps_motion) + 1 covers the motion from its first to its last frame."""
    count = int(np.floor((n_frames - 1) * fps / motion_fps + 1e-9)) + 1
    return np.minimum(np.round(np.arange(count) * motion_fps / fps).astype(int), n_frames - 1)


def _smooth(x: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average along axis 0, edges padded with the end values."""
    if window < 2:
        return x
    pad = np.concatenate([np.repeat(x[:1], window // 2, 0), x, np.repeat(x[-1:], window - 1 - window // 2, 0)])
    kernel = np.ones(window) / window
    return np.stack([np.convolve(pad[:, i], kernel, mode="valid") for i in range(x.shape[1])], axis=1)


def view_azimuth(motion: Motion) -> float:
    """Camera azimuth (deg): perpendicular to the pelvis' net travel d (or, for motion in place,
    the mean facing direction, (r_hip -> l_hip) x up), so that d points right on screen
    (az = atan2(d_x, -d_y)), turned CAMERA_OBLIQUE_DEG towards the front."""
    pelvis = motion.joints[:, motion.index("pelvis"), :2]
    d = pelvis[-1] - pelvis[0]
    if np.linalg.norm(d) < 0.5:
        left = np.nanmean(motion.joints[:, motion.index("l_hip"), :2] - motion.joints[:, motion.index("r_hip"), :2],
                          axis=0)
        d = np.array([left[1], -left[0]])
    return float(np.degrees(np.arctan2(d[0], -d[1])) + CAMERA_OBLIQUE_DEG)


def platforms(floor: Floor, points: np.ndarray, contacts: np.ndarray, margin: float = 0.1
              ) -> list[tuple[np.ndarray, np.ndarray]]:
    """One box per raised level of ``floor`` that contact points (T, 4, 3) with labels (T, 4) stand on: its
    centre and half sizes (along x, y and the normal), from the floor up to the level, over the points'
    horizontal extent plus ``margin``."""
    support = floor.support_under(points)
    boxes = []
    for level in floor.levels:
        pts = points[contacts & (support == level)]
        if len(pts) == 0:
            continue
        lo, hi = pts[:, :2].min(axis=0) - margin, pts[:, :2].max(axis=0) + margin
        base = np.array([*(lo + hi) / 2, floor.z_at((lo + hi) / 2)])
        boxes.append((base + 0.5 * level * floor.normal, np.array([*(hi - lo) / 2, level / 2])))
    return boxes


def _scene_xml(body_xml: str, floor: Floor, extent: float, rgba: str, width: int, height: int,
               boxes: Sequence[tuple[np.ndarray, np.ndarray]] = ()) -> str:
    """The body model's MJCF plus lights, a checker floor on ``floor``, the ``boxes`` (centre, half sizes) of its
    raised levels and an offscreen buffer."""
    root = ET.fromstring(body_xml)
    root.find("default").find("geom").set("rgba", rgba)
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "global", offwidth=str(width), offheight=str(height))
    ET.SubElement(visual, "quality", shadowsize="0", offsamples="0")  # software GL: 4x MSAA costs 4x the time
    ET.SubElement(visual, "headlight", ambient="0.45 0.45 0.45", diffuse="0.5 0.5 0.5", specular="0.1 0.1 0.1")
    asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "texture", name="sky", type="skybox", builtin="gradient", rgb1="0.97 0.97 1",
                  rgb2="0.75 0.82 0.9", width="64", height="64")
    ET.SubElement(asset, "texture", name="grid", type="2d", builtin="checker", rgb1="0.93 0.93 0.91",
                  rgb2="0.80 0.80 0.78", width="64", height="64")
    ET.SubElement(asset, "material", name="grid", texture="grid", texrepeat="1 1", texuniform="true",
                  reflectance="0")
    quat = np.empty(4)
    mujoco.mju_quatZ2Vec(quat, floor.normal)
    world = root.find("worldbody")
    ET.SubElement(world, "light", directional="true", pos="0 0 5", dir="0.3 0.2 -1", diffuse="0.4 0.4 0.4")
    ET.SubElement(world, "geom", name="floor", type="plane", material="grid", rgba="1 1 1 1",
                  size=f"{extent:.3f} {extent:.3f} {max(1.0, extent / 20):.3f}",
                  pos=" ".join(f"{v:.6f}" for v in floor.point), quat=" ".join(f"{v:.8f}" for v in quat))
    for k, (centre, half) in enumerate(boxes):
        ET.SubElement(world, "geom", name=f"level{k}", type="box", rgba="0.62 0.58 0.52 1", contype="0",
                      conaffinity="0", size=" ".join(f"{v:.4f}" for v in half),
                      pos=" ".join(f"{v:.6f}" for v in centre), quat=" ".join(f"{v:.8f}" for v in quat))
    return ET.tostring(root, encoding="unicode")


class Panel:
    """One stage output drawn into its own offscreen buffer: model, data, scene and camera made once.

    Needs a current GL context (:func:`headless_gl`); ``frames`` are the motion frames of the video
    frames, ``fps`` the video's, ``azimuth`` and ``body_height`` set the camera (shared by all panels).
    """

    def __init__(self, out: StageLike, mass: float, frames: np.ndarray, size: tuple[int, int], fps: float,
                 azimuth: float, body_height: float) -> None:
        m = out.motion
        body = BodyModel.build(estimate_bone_lengths(m.joints, m.joint_names), mass)
        self.qpos = qpos_from_joints(body, m.joints[frames], m.joint_names)
        self.contacts = out.contacts.labels[frames]
        self.forces = None if out.forces is None else out.forces[frames] * (ARROW_M_PER_BW / (mass * GRAVITY_MPS2))
        self.force_points = None if out.force_points is None else out.force_points[frames]
        pelvis = self.qpos[:, :3]
        extent = float(np.max(np.abs(pelvis[:, :2] - out.floor.point[:2]))) + 10.0
        rgba = BODY_RGBA.get(out.name, AFTER_RGBA)
        boxes = platforms(out.floor, m.select(CONTACT_POINTS), out.contacts.labels)
        self.model = mujoco.MjModel.from_xml_string(_scene_xml(body.xml, out.floor, extent, rgba, *size, boxes))
        self.data = mujoco.MjData(self.model)
        self.sites = [self.model.site(n).id for n in CONTACT_POINTS]
        self.label = out.name if out.name == "input" else f"refined: {out.name}"
        self.width, self.height = size
        self.context = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100)
        self.scene = mujoco.MjvScene(self.model, maxgeom=self.model.ngeom + 16)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self.option = mujoco.MjvOption()
        self.option.sitegroup[:] = 0
        self.camera = mujoco.MjvCamera()
        self.camera.azimuth, self.camera.elevation = azimuth, CAMERA_ELEVATION_DEG
        self.camera.distance = CAMERA_DISTANCE_PER_HEIGHT * body_height
        self.lookat = _smooth(pelvis, round(SMOOTH_S * fps))  # at 0.45 body heights above the floor below it
        self.lookat[:, 2] = out.floor.z_at(self.lookat[:, :2]) + 0.45 * body_height
        self.viewport = mujoco.MjrRect(0, 0, *size)
        self.rgb = np.empty((self.height, self.width, 3), np.uint8)

    def close(self) -> None:
        """Free the GL resources (while the GL context is still current)."""
        self.context.free()

    def _add(self, kind: int, rgba: tuple[float, ...], pos: np.ndarray | None = None, radius: float = 0.0,
             ends: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        scene = self.scene
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, kind, np.array([radius, 0, 0]), np.zeros(3) if pos is None else pos,
                            np.eye(3).ravel(), np.asarray(rgba, np.float32))
        if ends is not None:
            mujoco.mjv_connector(geom, kind, radius, ends[0], ends[1])
        scene.ngeom += 1

    def draw(self, k: int) -> np.ndarray:
        """RGB image (H, W, 3) of video frame ``k``."""
        d = self.data
        d.qpos[:] = self.qpos[k]
        mujoco.mj_kinematics(self.model, d)
        self.camera.lookat[:] = self.lookat[k]
        mujoco.mjv_updateScene(self.model, d, self.option, None, self.camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        for i, site in enumerate(self.sites):
            point = d.site_xpos[site]
            on = bool(self.contacts[k, i])
            self._add(mujoco.mjtGeom.mjGEOM_SPHERE, CONTACT_ON if on else CONTACT_OFF, point, 0.04 if on else 0.02)
            if self.forces is not None and np.linalg.norm(self.forces[k, i]) > MIN_FORCE_BW * ARROW_M_PER_BW:
                start = point.copy() if self.force_points is None else self.force_points[k, i].copy()
                self._add(mujoco.mjtGeom.mjGEOM_CAPSULE, ARROW_RGBA, radius=FORCE_RADIUS_M,
                          ends=(start, start + self.forces[k, i]))
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)  # the contexts share one GL context
        mujoco.mjr_render(self.viewport, self.scene, self.context)
        mujoco.mjr_readPixels(self.rgb, None, self.viewport, self.context)
        return self.rgb[::-1]


def _caption(image: np.ndarray, text: str, corner: str) -> None:
    y = 22 if corner == "top" else image.shape[0] - 10
    for color, thickness in (((255, 255, 255), 4), ((30, 30, 30), 1)):
        cv2.putText(image, text, (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.55, color, thickness, cv2.LINE_AA)


def render(outputs: Sequence[StageLike], mass: float, path: str | Path, size: tuple[int, int] = (640, 480),
           fps: float = 30.0, png: str | Path | None = None) -> int:
    """Write an mp4 (OpenCV, fourcc mp4v) of ``outputs`` side by side, each panel W/len x H; returns
    the number of video frames (:func:`video_frames` of the last output, which sets the camera).

    ``png``: also a strip of KEY_FRAMES evenly spaced frames, one row per output.
    """
    width, height = size
    if not (fps > 0 and width >= 16 * len(outputs) and height >= 16):
        raise InputError(f"video size {width}x{height} at {fps:g} fps is not usable")
    main = outputs[-1]
    frames = video_frames(main.motion.n_frames, main.motion.fps, fps)
    times = frames / main.motion.fps
    view = (fps, view_azimuth(main.motion), main.motion.body_height())
    edges = np.linspace(0, width, len(outputs) + 1).round().astype(int)
    t0 = time.perf_counter()
    panels: list[Panel] = []
    with headless_gl(width, height):
        try:
            for out, w in zip(outputs, np.diff(edges), strict=True):
                own = np.minimum(np.round(times * out.motion.fps).astype(int), out.motion.n_frames - 1)
                panels.append(Panel(out, mass, own, (int(w), height), *view))
            _write(panels, times, path, (width, height), fps, png)
        finally:
            for panel in panels:
                panel.close()
    log.info("rendered %d frames (%dx%d, %g fps) in %.1f s to %s", len(frames), width, height, fps,
             time.perf_counter() - t0, path)
    return len(frames)


def _write(panels: list[Panel], times: np.ndarray, path: str | Path, size: tuple[int, int], fps: float,
           png: str | Path | None) -> None:
    """Draw every video frame, write the mp4 and the key-frame strip (one row per panel)."""
    keys = set(np.linspace(0, len(times) - 1, KEY_FRAMES).round().astype(int)) if png else set()
    strip: list[list[np.ndarray]] = [[] for _ in panels]
    with atomic_path(path) as tmp:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
        if not writer.isOpened():
            raise RefineError(f"OpenCV cannot write an mp4v video to {path}")
        try:
            for k in range(len(times)):
                images = []
                for i, panel in enumerate(panels):
                    image = np.ascontiguousarray(panel.draw(k)[:, :, ::-1])  # BGR for OpenCV
                    _caption(image, panel.label, "top")
                    if k in keys:
                        strip[i].append(image.copy())
                    images.append(image)
                _caption(images[0], f"t = {times[k]:.2f} s", "bottom")
                writer.write(np.hstack(images))
        finally:
            writer.release()
    if png:
        with atomic_path(png) as tmp:
            if not cv2.imwrite(str(tmp), np.vstack([np.hstack(row) for row in strip])):
                raise RefineError(f"OpenCV cannot write {png}")
