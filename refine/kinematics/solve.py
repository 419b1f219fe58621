"""The kinematic fit: one nonlinear least-squares problem over the whole sequence.

Unknowns q per frame: the skeleton's root and one direction d_k per bone (:mod:`refine.kinematics.skeleton`);
the joint positions are linear in the root and the unit directions, x_t = lever u_t. Residuals, each divided by
a scale in its own units (:class:`KinematicsConfig`):

    shape     c_tj ((x_tj - x_t,pelvis) - (y_tj - y_t,pelvis)) / sigma_data    Huber-weighted (IRLS), confidence c
    place     absolute_weight c_tj (x_tj - y_tj) / sigma_data   (not for root-relative input: its path is free; nor for
                                                              camera-frame input held to its bearings)
    height    height_weight c_tj n . (x_tj - y_tj) / sigma_data   (not for root-relative input; n the floor's normal, +Z
                                                              before it)
    smooth    (x_t+1,j - 2 x_tj + x_t-1,j) fps^2 / a_sigma,   a_sigma = sigma_data (2 pi f_c)^2
    planted   horizontal (x_t+1,p - x_tp) fps / v_sigma       for a point in contact at t and t+1
              (x landing_weight when in contact at only one of them: feet land and leave slowly;
              x flight_landing_weight where no other point stands through the step, when asked: the
              first pass of a root-relative input, refine.kinematics.fit)
    on floor  (n . (x_tp - p0) - s_tp) / floor_sigma          for a point in contact, s_tp its support's height
                                                              (0, or a raised level of the floor: a box top)
    above     min(0, n . (x_tp - p0)) / pen_sigma             for every foot point
    image     c_tj (pi(x_tj) - u_tj) / sigma_px               when image keypoints u and intrinsics are given, or
                                                              the input is camera-frame (u: its own bearings)
                                                              (pi: the camera's projection, refine.kinematics.camera;
                                                              after the first solve, at the depths it started from)
    foot      (|x_t,heel - x_t,toe| - L) / rigid_foot_sigma     where the input's foot is rigid (its heel-toe distance
                                                              spreads less than rigid_foot_spread_m): L its median
                                                              (the skeleton's heel and toe hang from the ankle at
                                                              a free angle, which the other terms bent)
    gauge     (|d| - 1) / 1                                    bone directions near unit length

Levenberg-Marquardt steps solve (J'J + mu diag(J'J) + 1e-9) dq = -J'r, without ever forming J. Positions
depend on d_k only through d_k / |d_k|, so each direction step splits into a tangent pair (an orthonormal basis
B_k normal to d_k, moving u_k by B_k / |d_k|) and a radial part that only the gauge and the damping see; the
radial unknowns are eliminated in closed form (a 3x3 Schur complement per bone and frame), leaving 37 unknowns
per frame (root + tangent pairs). Their J'J couples frames t and t + d, d <= 2 (the smooth term), blockwise:

    J'J_(t,i),(t+d,i') = G_t,t+d[k(i), k(i')] (b_t,i . b_t+d,i')  +  foot terms

with b the displacement of u per unit of unknown i and k(i) its lever column. The shape, place and smooth terms
(and planted's horizontal projector, split as I - e_z e_z') weigh x, y, z alike, so in u they are G (x) I_3 with
G = lever' W lever (W: joint weights of each frame pair), formed once per solve; what is left is rank one per
point (or joint) and frame: the foot terms along e_z (planted), n (on floor, above) and the heel-toe line (foot),
the heights along n; and
rank two per joint and frame, the image term's rows d pi / dx.
Ordered so that unknowns of bones sharing a joint sit close together, frame after frame, J'J is banded with
bandwidth 2 * 37 + 20; its Cholesky factorization makes an iteration cost O(T). Without the smooth and planted
terms (the dynamics' full-body recovery) frames do not couple: J'J is built and factorized one frame block at
a time, its band one frame wide (36).

The tangent step is a linearization: it holds for small turns of a bone. A frame whose step would turn any
bone by more than ``max_turn_rad`` has its whole step scaled down to that turn (a trust region per frame), so
that one frame far from its fit (a flipped foot, a planted point the input moves) does not raise the damping
of the whole sequence. On ../shared/data/forceplate_noisy it took the fit from 0.40 to 0.23 s per second of
motion (the 13.5 s squat fits from 30 + 30 + 10 iterations to 12 + 7 + 2), final costs within 3 %.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import solveh_banded

from ..skeletons import CONTACT_POINTS
from ..validate import check_numbers
from .camera import Keypoints
from .skeleton import CHAIN, IDX, N_DIRS, Skeleton, unit_directions

log = logging.getLogger(__name__)
FOOT = [IDX[n] for n in CONTACT_POINTS]
HEELS, TOES = np.array(FOOT[0::2]), np.array(FOOT[1::2])  # per foot, left then right
J = len(IDX)
PELVIS = IDX["pelvis"]
# The unknowns of a frame in band order, named by lever column (the root, the hip axis, a bone by its child):
# each leg beside the hip axis, the root in the middle, each arm beside the neck bone. Unknowns couple across
# frames where their bones share a joint, so this keeps every coupled pair within 20 places of each other.
_LAYOUT = ("l_knee", "l_ankle", "l_heel", "l_toe", "hips", "r_knee", "r_ankle", "r_heel", "r_toe", "root",
           "l_shoulder", "l_elbow", "l_wrist", "neck", "head", "r_shoulder", "r_elbow", "r_wrist")
_COLUMN = {"root": 0, "hips": 1} | {c: k for k, (_p, c) in enumerate(CHAIN, start=2)}
GROUP = np.array([_COLUMN[n] for n in _LAYOUT for _ in range(3 if n == "root" else 2)])  # lever column per unknown
N_Q = len(GROUP)  # unknowns per frame: the root and a tangent pair per direction
_BY_COLUMN = np.argsort(GROUP, kind="stable")
ROOT_Q, PAIR_Q = _BY_COLUMN[:3], _BY_COLUMN[3:].reshape(N_DIRS, 2)  # positions of the root, of each direction
LEGS = 1 + int(np.max(ROOT_Q))  # the unknowns that move the feet lead the layout: legs, hip axis, root
SECOND_DIFFERENCE = (1.0, -2.0, 1.0)
CHUNK = 32  # frames per block of the assembly: its temporaries stay in cache, so long motions cost no more per frame


@dataclass(frozen=True)
class KinematicsConfig:
    """Scales of the terms (metres, m/s, Hz) and solver limits."""

    sigma_data_m: float = 0.03
    absolute_weight: float = 0.1  # absolute positions beside the shape: the planted feet carry the path
    absolute_weight_precise: float = 1.0  # on precise input (below) as firm as the shape: its path is as exact as its
    # joints, and the planted feet would bend it (clean mocap's path drifted 3 cm along the walk, W-MPJPE 25 mm)
    absolute_weight_bearings: float = 0.0  # on a camera-frame estimate held to its own bearings (``bearings``): they
    # hold it across the camera's rays (3 cm), the heights up and down, and along the rays, where its depth drifts,
    # the planted feet carry its path (noisy camera-frame trials: W-MPJPE 0.736 -> 0.716 of the input's). Not with
    # image keypoints: their perspective puts the depth at the body's image size, which a bone-length scale error
    # misplaces (the sample walk's keypoints of its clean joints: 43.0 -> 68.8 mm without the absolute term)
    precise_noise_m: float = 0.005  # a first pass leaving a vertical residual under this: precise input (mocap)
    height_weight: float = 1.0  # heights on top, as firm as the shape: the vertical path carries the body's
    # vertical acceleration (what the forces are made of) and drifts less than the horizontal one
    huber_m: float = 0.05
    reprojection_sigma_px: float = 5.0  # the image term's scale (image keypoints with intrinsics, or bearings): pixel
    reprojection_model_m: float = 0.02  # noise, and the model's error in metres seen at each point's depth
    huber_px: float = 15.0  # its Huber threshold (each solve, from the pose it starts at)
    image_mismatch_diagonals: float = 0.5  # keypoints this far (median) from the starting pose are not used
    bearings: bool = True  # a camera-frame input without keypoints: hold its joints' bearings from the camera
    # (firm across the camera's rays, loose along them; refine.kinematics.camera.bearings_of)
    image_depth_solves: int = 1  # solves whose image term sees depth through perspective; later ones project at
    # the depths they start from (the image's scale cue to depth is coarse: it sets the depths once)
    smooth_cutoff_hz: float = 6.0
    planted_speed_mps: float = 0.02
    landing_weight: float = 0.3  # planted weight of the steps into and out of contact
    flight_landing_weight: float = 0.0  # the same, in the first pass of a root-relative input, for the steps into
    # and out of a flight (no other point standing through the step; refine.kinematics.fit.fit_kinematics)
    floor_sigma_m: float = 0.005
    rigid_foot_spread_m: float = 0.0005  # an input foot whose heel-toe distance spreads less than this (robust sd) is
    rigid_foot_sigma_m: float = 0.001  # rigid (a BVH's, a body model's) and stays so, to this scale: the free
    # heel-toe angle let the floor, planted and smooth terms bend it (cmu_131_03: the distance's sd 0 -> 11.7 mm, 50
    # mm peak to peak; bandai walk 0 -> 14 mm). Markers on a shoe spread 5-6 mm, the joints of an OpenSim model's IK
    # 1.4-3 mm (sd; held rigid, their W-MPJPE rose 0.3-1.3 mm), an estimate's by its noise: free
    penetration_sigma_m: float = 0.002
    drop_contact_above_m: float = 0.10  # labels this far above the floor of the first pass are dropped,
    drop_contact_noise: float = 6.0  # or, for input with its global path, this many times the fit's own
    drop_contact_min_m: float = 0.03  # vertical residual (robust sigma), at least this: clean input's labels
    # are held to its precision
    drop_held_above_m: float = 0.03  # and those that a pass with the floor term leaves this far above it
    edge_lift_min_m: float = 0.015  # and, for input with its path, a stance's end frames whose input point is
    # drop_contact_noise x the residual, at least this, above its own level in that stance: a heel rising into
    # push-off, a toe coming down, while the label lingers (the classifier's, 1.5-3 cm up on bmclab_walk1). On
    # the 8 clean force-plate trials per-foot vGRF RMSE 12.0 / 9.8 -> 11.7 / 9.1 % BW (running 13.5 / 11.1 ->
    # 11.0 / 8.2; at 1 cm, measured with the estimate's path weight, running kept 13.3 / 11.3)
    max_iterations: int = 30
    precision_probe_iterations: int = 6  # the first pass stops here to measure the input's precision (its
    # vertical residual then is within 0.3 mm of the converged pass's on the clean mocap of ../shared/data, 0.2-3.4
    # mm there against 21-32 mm on its noisy copies): a precise input with its path goes on from that path, any
    # other input's first pass goes on to convergence
    irls_rounds: int = 2
    tolerance: float = 1e-3  # stop when an iteration lowers the cost by less than this fraction
    max_turn_rad: float = 0.5  # the most one step may turn a bone (per frame; see the module docstring)
    window_s: float = 30.0  # longer inputs are fitted in overlapping windows (refine.kinematics.windows)
    overlap_s: float = 1.0  # how far each window runs past the next one's start

    def __post_init__(self) -> None:
        """A scale of 0 or below would divide by zero: say which (a weight may be 0: that term off)."""
        check_numbers(self, "kinematics", ("absolute_weight", "absolute_weight_precise", "absolute_weight_bearings",
                                           "height_weight", "rigid_foot_spread_m",
                                           "landing_weight", "flight_landing_weight", "image_depth_solves",
                                           "irls_rounds", "overlap_s"))


@dataclass
class Terms:
    """What the residuals are built from (fixed during one solve)."""

    y: np.ndarray  # (T, J, 3) input joints
    w: np.ndarray  # (T, J) data weights (confidence x Huber)
    root_relative: bool
    fps: float
    contacts: np.ndarray  # (T, 4)
    normal: np.ndarray | None = None
    point: np.ndarray | None = None
    config: KinematicsConfig = field(default_factory=KinematicsConfig)
    held: int = 0  # the first frames stay at q0 (the seam of a windowed fit)
    support: np.ndarray | None = None  # (T, 4) height above the floor of each point's support (None: all 0)
    image: Keypoints | None = None  # image keypoints and their camera: the image term
    free_flights: bool = False  # the steps into and out of a flight weigh config.flight_landing_weight

    def window(self, a: int, b: int, held: int = 0) -> Terms:
        """The terms of frames [a, b), the first ``held`` of them held."""
        support = None if self.support is None else self.support[a:b]
        image = None if self.image is None else self.image.window(a, b)
        return dataclasses.replace(self, y=self.y[a:b], w=self.w[a:b], contacts=self.contacts[a:b], held=held,
                                   support=support, image=image)


@dataclass(frozen=True)
class _Weights:
    """1 / scale of every residual of one solve, zero where a term is off."""

    shape: np.ndarray  # (T, J)
    place: np.ndarray  # (T, J)
    height: np.ndarray  # (T, J)
    smooth: float
    planted: np.ndarray  # (T-1, 4), per step t -> t+1
    stay: np.ndarray  # (T, 4): sum of planted^2 over the steps into and out of each frame
    floor: np.ndarray  # (T, 4)
    above: float
    image: np.ndarray  # (T, J): 0 for every point without image keypoints and intrinsics
    foot: np.ndarray  # (2,) per foot (left, right): 1 / rigid_foot_sigma where the input's foot is rigid, else 0
    foot_length: np.ndarray  # (2,) L, m

    @staticmethod
    def of(terms: Terms) -> _Weights:
        c = terms.config
        shape = terms.w / c.sigma_data_m
        place = (c.absolute_weight if not terms.root_relative else 0.0) * shape
        height = (c.height_weight if not terms.root_relative else 0.0) * shape
        step = terms.contacts[1:] | terms.contacts[:-1]  # into and out of contact too: the foot lands still
        both = terms.contacts[1:] & terms.contacts[:-1]
        landing = np.full(both.shape, c.landing_weight)
        if terms.free_flights:
            others = both.sum(axis=1, keepdims=True) - both  # the other points standing through each step
            landing[others == 0] = c.flight_landing_weight
        planted = terms.fps / c.planted_speed_mps * np.where(both, 1.0, landing) * step
        stay = np.zeros(terms.contacts.shape)
        stay[1:] += planted**2
        stay[:-1] += planted**2
        floor = (terms.contacts / c.floor_sigma_m) if terms.normal is not None else np.zeros(terms.contacts.shape)
        smooth = terms.fps**2 / (c.sigma_data_m * (2 * np.pi * c.smooth_cutoff_hz) ** 2)
        image = np.zeros(terms.w.shape) if terms.image is None else terms.image.weight / c.reprojection_sigma_px
        length, spread = _heel_toe_statistics(terms.y, terms.w)
        foot = np.where(spread < c.rigid_foot_spread_m, 1.0 / c.rigid_foot_sigma_m, 0.0)
        return _Weights(shape, place, height, smooth, planted, stay, floor, 1.0 / c.penetration_sigma_m, image,
                        foot, length)


def _heel_toe_statistics(y: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per foot, the median heel-toe distance of the frames where both points are seen (weight > 0), and its
    robust spread 1.4826 MAD (inf where fewer than 10 frames show it: no term)."""
    d = np.linalg.norm(y[:, HEELS] - y[:, TOES], axis=2)  # (T, 2)
    seen = (w[:, HEELS] > 0) & (w[:, TOES] > 0) & np.isfinite(d)
    length, spread = np.zeros(2), np.full(2, np.inf)
    for f in range(2):
        v = d[seen[:, f], f]
        if len(v) >= 10:
            length[f] = np.median(v)
            spread[f] = 1.4826 * np.median(np.abs(v - length[f]))
    return length, spread


def _residuals(x: np.ndarray, terms: Terms, wt: _Weights) -> list[np.ndarray]:
    """Every residual of positions x (T, J, 3), term by term (shape, place, smooth, planted, height, image (T, J, 2),
    zero without keypoints, foot (T, 2)[, on floor, above])."""
    y = terms.y
    out = [wt.shape[..., None] * ((x - x[:, [PELVIS]]) - (y - y[:, [PELVIS]])),
           wt.place[..., None] * (x - y),
           wt.smooth * (x[2:] - 2 * x[1:-1] + x[:-2]),
           wt.planted[..., None] * (x[1:, FOOT, :2] - x[:-1, FOOT, :2]),
           wt.height * ((x - y) @ _up(terms)),
           _image_residual(x, terms, wt),
           wt.foot * (np.linalg.norm(x[:, HEELS] - x[:, TOES], axis=2) - wt.foot_length)]
    if terms.normal is not None:
        h = (x[:, FOOT] - terms.point) @ terms.normal
        lift = h if terms.support is None else h - terms.support
        out += [wt.floor * lift, wt.above * np.minimum(h, 0.0)]
    return out


def _image_residual(x: np.ndarray, terms: Terms, wt: _Weights) -> np.ndarray:
    """(T, J, 2): c_tj (pi(x_tj) - u_tj) / sigma_px for imaged points, 0 elsewhere."""
    if terms.image is None:
        return np.zeros(x.shape[:2] + (2,))
    pix, seen = terms.image.camera.project(x, terms.image.depth)
    return (wt.image * seen)[..., None] * (pix - terms.image.uv)


def _image_rows(x: np.ndarray, terms: Terms, wt: _Weights) -> np.ndarray | None:
    """d(image residual)/dx (T, J, 2, 3), or None without keypoints."""
    if terms.image is None:
        return None
    return wt.image[..., None, None] * terms.image.camera.jacobian(x, terms.image.depth)


def _up(terms: Terms) -> np.ndarray:
    """The floor's normal once it is fitted, +Z (the loader's up) before."""
    return terms.normal if terms.normal is not None else np.array([0.0, 0.0, 1.0])


def _gradient_x(x: np.ndarray, r: list[np.ndarray], terms: Terms, wt: _Weights, image_rows: np.ndarray | None
                ) -> np.ndarray:
    """d(0.5 |r|^2)/dx (T, J, 3): the residuals of :func:`_residuals` pulled back through their linear maps (the
    image term's through ``image_rows``, :func:`_image_rows`)."""
    shape, place, smooth, planted, height, image, foot = r[:7]
    gs = wt.shape[..., None] * shape
    gx = gs + wt.place[..., None] * place
    gx[:, PELVIS] -= gs.sum(axis=1)
    gx[:-2] += wt.smooth * smooth
    gx[1:-1] -= 2 * wt.smooth * smooth
    gx[2:] += wt.smooth * smooth
    gp = wt.planted[..., None] * planted
    gx[1:, FOOT, :2] += gp
    gx[:-1, FOOT, :2] -= gp
    gx += (wt.height * height)[..., None] * _up(terms)
    if image_rows is not None:
        gx += np.einsum("tjcd,tjc->tjd", image_rows, image)
    pull = (wt.foot * foot)[..., None] * _heel_toe_lines(x)
    gx[:, HEELS] += pull
    gx[:, TOES] -= pull
    if terms.normal is not None:
        floor, above = r[7:]
        gx[:, FOOT] += (wt.floor * floor + wt.above * above)[..., None] * terms.normal
    return gx


def _heel_toe_lines(x: np.ndarray) -> np.ndarray:
    """(T, 2, 3): the unit vector from toe to heel of each foot."""
    d = x[:, HEELS] - x[:, TOES]
    return d / np.maximum(np.linalg.norm(d, axis=2, keepdims=True), 1e-9)


def _second_difference_gram(T: int) -> list[np.ndarray]:
    """Diagonals d = 0, 1, 2 of D'D, D the (T-2, T) second-difference matrix."""
    n = max(T - 2, 0)
    gram = [np.zeros(max(T - d, 0)) for d in range(3)]
    for d in range(3):
        for i in range(3 - d):
            gram[d][i: i + n] += SECOND_DIFFERENCE[i] * SECOND_DIFFERENCE[i + d]
    return gram


def frames_reached(wt: _Weights) -> int:
    """How many frames a row of J'J reaches, its own included: 3 with the smooth term (t .. t+2), 2 with only
    the planted one, 1 (block diagonal) with neither, as in the full-body recovery's IK."""
    return 3 if wt.smooth else 2 if wt.planted.any() else 1


def _isotropic_gram(lever: np.ndarray, wt: _Weights, frames: int = 3) -> np.ndarray:
    """G_t,t+d[k(i), k(i')] as a row band (T, N_Q, frames N_Q), [t, i, N_Q d + i'] for d < ``frames`` (at least
    :func:`frames_reached`): the u-space Hessian of the terms that weigh x, y, z alike, expanded to the unknowns.
    These are shape, place, smooth and the isotropic part of planted (its horizontal projector is I - e_z e_z')."""
    T = len(wt.shape)
    rel = lever - lever[PELVIS]  # x_tj - x_t,pelvis = rel_j u_t
    lev, rel = lever[:, GROUP], rel[:, GROUP]

    def outer(m: np.ndarray) -> np.ndarray:  # (joints, N_Q * N_Q): m_j m_j' per joint
        return (m[:, :, None] * m[:, None, :]).reshape(len(m), -1)

    rel2, lev2, foot2 = outer(rel), outer(lev), outer(lev[FOOT])
    smooth = wt.smooth**2 * lev.T @ lev
    diff = _second_difference_gram(T)
    planted = np.concatenate([wt.planted, np.zeros((1, len(FOOT)))]) ** 2  # step t -> t+1, none after the last
    gram = np.zeros((T, N_Q, frames * N_Q))
    for a in range(0, T, CHUNK):
        b = min(a + CHUNK, T)
        own = wt.shape[a:b] ** 2 @ rel2 + wt.place[a:b] ** 2 @ lev2 + wt.stay[a:b] @ foot2
        gram[a:b, :, :N_Q] = own.reshape(-1, N_Q, N_Q)
        if frames > 1:
            gram[a:b, :, N_Q: 2 * N_Q] = -(planted[a:b] @ foot2).reshape(-1, N_Q, N_Q)
        for d, g in enumerate(diff[:frames]):
            gram[a: min(b, len(g)), :, N_Q * d: N_Q * (d + 1)] += g[a:b, None, None] * smooth
    return gram


def _bandwidth(lever: np.ndarray, frames: int = 3) -> int:
    """Lower bandwidth of J'J over frame-major unknowns: frame t couples with t + frames - 1 where bones share a
    joint (one frame: its own unknowns only)."""
    if frames == 1:
        return N_Q - 1
    used = (lever[:, GROUP] != 0).astype(float)
    i, j = np.nonzero(used.T @ used)
    return (frames - 1) * N_Q + int(np.max(j - i))


def _tangent_pairs(dh: np.ndarray) -> np.ndarray:
    """(..., 2, 3): an orthonormal pair normal to each unit vector of dh (..., 3)."""
    axis = np.eye(3)[np.argmin(np.abs(dh), axis=-1)]  # the axis least aligned with dh
    b1 = np.cross(dh, axis)
    b1 /= np.linalg.norm(b1, axis=-1, keepdims=True)
    return np.stack([b1, np.cross(dh, b1)], axis=-2)


def _normal_equations(lever: np.ndarray, gram: np.ndarray, bases: np.ndarray, x: np.ndarray, r: list[np.ndarray],
                      terms: Terms, wt: _Weights, out: np.ndarray) -> np.ndarray:
    """Gauss-Newton matrix and gradient J'r (T, N_Q) of the position residuals r at the pose x, over unknowns
    that move u along ``bases`` (T, N_Q, 3). J'J goes to ``out`` (T N_Q, kd + 1) in LAPACK's lower band storage,
    transposed: out[(t, i), k] = J'J_(t,i),(t,i)+k. It is built frame block by frame block as a row band,
    row[t, i, N_Q d + i'] = J'J_(t,i),(t+d,i') for d below the frames ``gram`` reaches, then sheared into place."""
    T, kd, frames = len(bases), out.shape[1] - 1, gram.shape[2] // N_Q
    bt = np.concatenate([bases.transpose(0, 2, 1), np.zeros((2, 3, N_Q))])  # frames past the end move nothing
    # the anisotropic rest of the foot terms: rank one along e_z (planted) and n (on floor, above), on the
    # unknowns that move the feet (a leading block of the layout)
    legs = lever[FOOT][:, GROUP[:LEGS]]
    vertical = legs * bases[:, None, :LEGS, 2]  # (T, 4, LEGS): dz_tp/de
    rows, weights = [vertical], [-wt.stay]
    if np.any(wt.foot > 0):  # foot: along each heel-toe line, on the heel's and toe's unknowns
        lines = _heel_toe_lines(x)  # (T, 2, 3)
        spans = lever[HEELS][:, GROUP[:LEGS]] - lever[TOES][:, GROUP[:LEGS]]  # (2, LEGS)
        rows.append(spans * np.einsum("tid,tfd->tfi", bases[:, :LEGS], lines))
        weights.append(np.broadcast_to(wt.foot**2, (len(x), 2)))
    if terms.normal is not None:
        h = (x[:, FOOT] - terms.point) @ terms.normal
        rows.append(legs * (bases[:, :LEGS] @ terms.normal)[:, None])  # d(n . x_tp)/de
        weights.append(wt.floor**2 + wt.above**2 * (h < 0))
    R, W = np.concatenate(rows, axis=1), np.concatenate(weights, axis=1)
    heights = wt.height.any()  # the heights: rank one along n per joint, on all unknowns
    lift_of, up = lever[:, GROUP], _up(terms)  # (J, N_Q): d x_tj / du per unknown's lever column
    image_rows = _image_rows(x, terms, wt)  # the image term: rank two per joint, on all unknowns
    row = np.zeros((CHUNK, N_Q, N_Q + kd))  # columns past frames x N_Q stay zero
    for a in range(0, T, CHUNK):
        b = min(a + CHUNK, T)
        blk = row[: b - a]
        ahead = np.concatenate([bt[a + d: b + d] for d in range(frames)], axis=2)  # frames t .. t + frames - 1
        np.multiply(gram[a:b], bases[a:b] @ ahead, out=blk[:, :, : frames * N_Q])
        blk[:, :LEGS, :LEGS] += (R[a:b] * W[a:b, :, None]).transpose(0, 2, 1) @ R[a:b]
        if heights:
            lift = lift_of * (bases[a:b] @ up)[:, None]  # (b - a, J, N_Q): d(n . x_tj)/de
            blk[:, :, :N_Q] += (lift * wt.height[a:b, :, None] ** 2).transpose(0, 2, 1) @ lift
        if image_rows is not None:  # (b - a, J, 2, N_Q): d r_tj / de, then (b - a, 2 J, N_Q)
            pixel = (image_rows[a:b] @ bases[a:b, None].transpose(0, 1, 3, 2)) * lift_of[None, :, None, :]
            pixel = pixel.reshape(b - a, -1, N_Q)
            blk[:, :, :N_Q] += pixel.transpose(0, 2, 1) @ pixel
        if frames > 1:  # planted: t with t + 1
            nxt = min(b + 1, T)
            blk[: nxt - a - 1, :LEGS, N_Q: N_Q + LEGS] += (
                (vertical[a: nxt - 1] * wt.planted[a: nxt - 1, :, None] ** 2).transpose(0, 2, 1) @ vertical[a + 1: nxt])
        s = blk.strides
        out[a * N_Q: b * N_Q].reshape(b - a, N_Q, kd + 1)[:] = np.lib.stride_tricks.as_strided(
            blk, shape=(b - a, N_Q, kd + 1), strides=(s[0], s[1] + s[2], s[2]))
    gu = lever.T @ _gradient_x(x, r, terms, wt, image_rows)  # (T, 1 + N_DIRS, 3)
    return np.einsum("tia,tia->ti", bases, gu[:, GROUP])


class _Linearization:
    """The LM system at q, in tangent-radial coordinates, ready to solve for any damping mu. J'J is kept in
    ``band`` and each solve factorizes a damped copy in ``work`` (buffers (T N_Q, kd + 1), reused by the solve)."""

    def __init__(self, lever: np.ndarray, gram: np.ndarray, q: np.ndarray, x: np.ndarray, r: list[np.ndarray],
                 terms: Terms, wt: _Weights, band: np.ndarray, work: np.ndarray):
        T = len(q)
        d = q[:, 3:].reshape(T, N_DIRS, 3)
        n = np.linalg.norm(d, axis=2, keepdims=True)
        self.dh = d / n
        self.pairs = _tangent_pairs(self.dh)  # (T, N_DIRS, 2, 3)
        bases = np.empty((T, N_Q, 3))
        bases[:, ROOT_Q] = np.eye(3)
        bases[:, PAIR_Q.ravel()] = (self.pairs / n[..., None]).reshape(T, 2 * N_DIRS, 3)  # dx/dd = L P / |d|
        self.g = _normal_equations(lever, gram, bases, x, r[:-1], terms, wt, band)
        self.band, self.work = band, work
        self.kd = band.shape[1] - 1
        self.held = terms.held
        self.gauge = r[-1]  # |d| - 1: its gradient is radial
        # diag(J'J) in q's own (Cartesian) coordinates, for the Marquardt scaling
        diag, sub = band[:, 0].reshape(T, N_Q), band[:, 1].reshape(T, N_Q)
        self.root_diag = diag[:, ROOT_Q]
        first, second, cross = diag[:, PAIR_Q[:, 0]], diag[:, PAIR_Q[:, 1]], sub[:, PAIR_Q[:, 0]]
        blocks = np.stack([np.stack([first, cross], axis=-1), np.stack([cross, second], axis=-1)], axis=-2)
        self.dir_diag = ((blocks @ self.pairs) * self.pairs).sum(axis=2) + self.dh**2

    def step(self, mu: float) -> np.ndarray:
        """dq (T, N_VARS) solving (J'J + mu diag(J'J) + 1e-9) dq = -J'r."""
        T = len(self.g)
        m = mu * self.dir_diag + 1e-9  # damping of each direction's Cartesian components
        pm = self.pairs * m[:, :, None, :]
        a = (pm * self.dh[:, :, None, :]).sum(axis=3)  # tangent-radial coupling
        c = 1.0 + (m * self.dh**2).sum(axis=2)  # radial: gauge + damping
        pair = pm @ self.pairs.transpose(0, 1, 3, 2) - a[..., :, None] * a[..., None, :] / c[..., None, None]
        np.copyto(self.work, self.band)
        diag, sub = self.work[:, 0].reshape(T, N_Q), self.work[:, 1].reshape(T, N_Q)
        diag[:, ROOT_Q] += mu * self.root_diag + 1e-9
        diag[:, PAIR_Q[:, 0]] += pair[..., 0, 0]
        diag[:, PAIR_Q[:, 1]] += pair[..., 1, 1]
        sub[:, PAIR_Q[:, 0]] += pair[..., 1, 0]
        rhs = -self.g
        rhs[:, PAIR_Q] += a * (self.gauge / c)[..., None]
        if self.held:  # held unknowns: rows of the identity, zero step
            self.work[: self.held * N_Q] = 0.0
            self.work[: self.held * N_Q, 0] = 1.0
            rhs[: self.held] = 0.0
        e = solveh_banded(self.work[:, :self.kd + 1].T, rhs.ravel(), lower=True, overwrite_ab=True,
                          check_finite=False)
        e = e.reshape(T, N_Q)
        tangent = e[:, PAIR_Q]
        radial = -(self.gauge + (a * tangent).sum(axis=2)) / c
        radial[: self.held] = 0.0
        dirs = (tangent[..., None] * self.pairs).sum(axis=2) + radial[..., None] * self.dh
        return np.concatenate([e[:, ROOT_Q], dirs.reshape(T, -1)], axis=1)


def _limit_turn(dq: np.ndarray, max_turn: float) -> np.ndarray:
    """dq (T, N_VARS) with each frame's step scaled so that no direction of it moves by more than ``max_turn``
    (directions have unit length near the solution, so that is the bone's turn in radians)."""
    turn = np.linalg.norm(dq[:, 3:].reshape(len(dq), N_DIRS, 3), axis=2).max(axis=1)
    return dq * np.minimum(1.0, max_turn / np.maximum(turn, 1e-12))[:, None]


def _evaluate(lever: np.ndarray, q: np.ndarray, terms: Terms, wt: _Weights) -> tuple[np.ndarray, list, float]:
    """Positions, residuals (the position terms, then the gauge) and cost 0.5 |r|^2 at q."""
    x = lever @ unit_directions(q)
    r = _residuals(x, terms, wt)
    r.append(np.linalg.norm(q[:, 3:].reshape(len(q), N_DIRS, 3), axis=2) - 1.0)
    return x, r, 0.5 * sum(float(np.sum(v * v)) for v in r)


def _count(r: list[np.ndarray], wt: _Weights) -> int:
    """Number of residuals that are on (weight > 0; for the above term, points below the floor)."""
    shape, place, smooth = r[:3]
    n = shape.size + (place.size if wt.place.any() else 0) + smooth.size + 2 * np.count_nonzero(wt.planted)
    n += np.count_nonzero(wt.height) + 2 * np.count_nonzero(wt.image) + len(r[6]) * np.count_nonzero(wt.foot)
    if len(r) > 8:  # on floor and above
        n += np.count_nonzero(wt.floor) + np.count_nonzero(r[8])
    return int(n + r[-1].size)


def levenberg_marquardt(skel: Skeleton, q0: np.ndarray, terms: Terms, mu0: float | None = None
                        ) -> tuple[np.ndarray, dict]:
    """Minimise 0.5 |r(q)|^2 from q0 over all frames at once (memory: three (T, 37, ~100) buffers; long
    inputs go through :func:`refine.kinematics.windows.solve_windows`); returns q and a report (iterations, cost,
    status, and the damping mu it ended with: a run stopped at max_iterations goes on exactly from q and mu)."""
    lever = skel.lever()
    wt = _Weights.of(terms)
    frames = frames_reached(wt)  # without smooth and planted terms J'J is block diagonal: one frame wide
    gram = _isotropic_gram(lever, wt, frames)
    band = np.empty((len(q0) * N_Q, _bandwidth(lever, frames) + 1))
    work = np.empty_like(band)
    q = q0.copy()
    x, r, cost = _evaluate(lever, q, terms, wt)
    mu = 1e-3 if mu0 is None else mu0
    status = "max_iterations"
    it = 0
    for it in range(1, terms.config.max_iterations + 1):
        system = _Linearization(lever, gram, q, x, r, terms, wt, band, work)
        damped = False  # a step shortened by more damping lowers the cost little without being near the minimum
        while True:
            q_new = q + _limit_turn(system.step(mu), terms.config.max_turn_rad)
            x_new, r_new, cost_new = _evaluate(lever, q_new, terms, wt)
            if cost_new < cost:
                break
            mu *= 10
            damped = True
            if mu > 1e8:
                status = "stalled"
                break
        if status == "stalled":
            break
        rel = (cost - cost_new) / max(cost, 1e-12)
        log.debug("LM %d: cost %.6g (-%.2e), mu %.1e", it, cost_new, rel, mu)
        q, x, r, cost = q_new, x_new, r_new, cost_new
        mu = max(mu / 3, 1e-9)
        if rel < terms.config.tolerance and not damped:
            status = "converged"
            break
    return q, {"iterations": it, "cost": float(cost), "status": status, "variables": int(q.size),
               "residuals": _count(r, wt), "mu": mu}
