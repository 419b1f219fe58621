"""Training the contact model: noisy versions of clean motion with measured contacts, a structured
max-margin objective, subgradient descent; and held-out evaluation.

Objective per key k (heel/toe x global/root-relative), over chains (y*, phi) of that key::

    min_theta  lambda/2 |theta|^2 + 1/N sum_chains [ max_y (S_theta(y) + Delta(y, y*)) - S_theta(y*) ]

with S the chain score of :mod:`refine.contacts.decode`, theta = (w, p_on, p_off), Delta the Hamming
loss and N the number of frames. The inner max is loss-augmented Viterbi (contact unary u + 1 - 2 y*),
the subgradient lambda theta + (Phi(y_hat) - Phi(y*)) / N (frames without a measured label take
y_hat as their target, so they add no loss), steps eta_0 / sqrt(1 + i), and the result the
average of the iterates of the second half. Every random choice is seeded: the same data give the
same weights.
"""

from __future__ import annotations

import logging
import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..io.load import load as load_motion
from ..io.load import motion_from_raw
from ..metrics.accuracy import f1
from ..motion import Motion
from ..noise import FRAMES, NoiseConfig, add_monocular_noise, to_raw
from ..skeletons import CANONICAL_JOINTS
from .decode import viterbi
from .features import FeatureConfig, contact_features, has_image
from .labels import rule_feet, split_heel_toe, truth_feet
from .model import ContactModel, DecodeConfig, model_key

if TYPE_CHECKING:
    from ..metrics.truth import Truth

log = logging.getLogger(__name__)
GROUPS = ("forceplate", "mocap_clean")


@dataclass(frozen=True)
class TrainConfig:
    """Data augmentation and optimiser settings."""

    seeds: tuple[int, ...] = (101, 102, 103)
    frames: tuple[str, ...] = FRAMES
    resample_fps: tuple[float, ...] = (30.0,)  # extra copies of each clip at these rates (when lower)
    noise: NoiseConfig = field(default_factory=lambda: NoiseConfig(ramp_speed_mps=(0.0, 1.0)))
    epochs: int = 12
    lam: float = 1e-4
    eta0: float = 0.5
    features: FeatureConfig = field(default_factory=FeatureConfig)
    decode: DecodeConfig = field(default_factory=DecodeConfig)


@dataclass
class Clip:
    """A clean clip with point labels (T, 4) and where they count (T, 4): force plates only see a foot
    while it stands on them, so off-plate frames are left to the model (partial labels)."""

    name: str
    motion: Motion
    labels: np.ndarray
    known: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.known is None:
            self.known = np.ones(self.labels.shape, dtype=bool)


@dataclass
class Batch:
    """Noisy chains of one clip at one rate, all of length T: features (B, T, F), labels (B, T), where
    the labels count (B, T), keys."""

    clip: str
    X: np.ndarray
    y: np.ndarray
    known: np.ndarray
    keys: list[str]
    fps: float


def clean_clips(data_dir: Path, exclude: tuple[str, ...] = ()) -> list[Clip]:
    """Force-plate trials (measured contact, kinematic label off the plates) and clean mocap clips."""
    clips = []
    for group in GROUPS:
        for path in sorted((data_dir / group).glob("*.npz")):
            if path.stem in exclude:
                continue
            motion = load_motion(path)
            with np.load(path) as d:
                valid = d["grf_valid"] if "grf_valid" in d.files else None
                kinematic = d["contact_kinematic"] if "contact_kinematic" in d.files else None
                # clean mocap: the force-plate-calibrated rule, not the file's own (it halves running stances)
                feet = truth_feet(d["contact"], valid, kinematic) if group == "forceplate" else rule_feet(motion)
            known = np.repeat(valid, 2, axis=1) if valid is not None else None
            clips.append(Clip(path.stem, motion, split_heel_toe(motion, feet), known))
    return clips


def resample(clip: Clip, fps: float) -> Clip:
    """The clip at a lower rate: joints linearly interpolated, labels from the nearest frame."""
    m = clip.motion
    t_new = np.arange(0.0, m.duration - 1e-9, 1.0 / fps)
    t_old = m.time
    flat = m.joints.reshape(m.n_frames, -1)
    joints = np.stack([np.interp(t_new, t_old, flat[:, k]) for k in range(flat.shape[1])], axis=1)
    nearest = np.clip(np.round(t_new * m.fps).astype(int), 0, m.n_frames - 1)
    conf = m.confidence[nearest]
    return Clip(clip.name, Motion(joints.reshape(len(t_new), -1, 3), m.joint_names, fps, conf, m.synthesized),
                clip.labels[nearest], clip.known[nearest])


@contextmanager
def _quiet(*names: str) -> Iterator[None]:
    """Hold the per-file loader and noise messages back while hundreds of training copies are made."""
    loggers = [logging.getLogger(n) for n in names]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.ERROR)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)


def noisy_batches(clips: list[Clip], config: TrainConfig) -> list[Batch]:
    """Every clip, at its rate and the lower resample rates, under every seed and frame, loaded like a user file."""
    with _quiet("refine.io", "refine.noise", "refine.inference", "refine.synthesis", "refine.gaps"):
        return [b for clip in clips for b in _clip_batches(clip, config)]


def _clip_batches(clip: Clip, config: TrainConfig) -> list[Batch]:
    batches = []
    versions = [clip] + [resample(clip, f) for f in config.resample_fps if f < clip.motion.fps - 1]
    for version in versions:
        if version.motion.n_frames < 12:
            continue
        X, y, known, keys = [], [], [], []
        for seed in config.seeds:
            for frame in config.frames:
                noisy = add_monocular_noise(version.motion, frame, seed, config.noise)
                loaded = motion_from_raw(to_raw(noisy), f"<{clip.name} {frame} {seed}>")
                for image in (False, True) if has_image(loaded) else (False,):
                    feats = contact_features(loaded, config.features, use_image=image)
                    for p in range(4):
                        X.append(feats[:, p])
                        y.append(version.labels[:, p])
                        known.append(version.known[:, p])
                        keys.append(model_key(p, loaded.root_relative, image))
        for width in sorted({x.shape[-1] for x in X}):  # chains with and without image features differ in width
            sel = [i for i, x in enumerate(X) if x.shape[-1] == width]
            batches.append(Batch(clip.name, np.stack([X[i] for i in sel]), np.stack([y[i] for i in sel]),
                                 np.stack([known[i] for i in sel]), [keys[i] for i in sel], version.motion.fps))
    return batches


def _switches(labels: np.ndarray, direction: int) -> int:
    """Number of 0 -> 1 (direction 1) or 1 -> 0 (direction -1) switches in (B, T) labels."""
    return int(np.sum(np.diff(labels.astype(np.int8), axis=1) == direction))


def _fit_key(chains: list[tuple[np.ndarray, np.ndarray, int, int]], config: TrainConfig, seed: int) -> dict:
    """Subgradient descent on the structured hinge for one key; chains are (X (B,T,F), y (B,T), known (B,T),
    d_c, d_f). Unknown frames carry no loss and take the decoded label as their target."""
    F = chains[0][0].shape[-1]
    theta = np.zeros(F + 2)
    avg, n_avg = np.zeros_like(theta), 0
    rng = np.random.default_rng(seed)
    order = np.concatenate([rng.permutation(len(chains)) for _ in range(config.epochs)])
    for i, idx in enumerate(order):
        X, y, known, d_c, d_f = chains[idx]
        w, p_on, p_off = theta[:F], theta[F], theta[F + 1]
        y_hat = viterbi(X @ w + known * (1.0 - 2.0 * y), p_on, p_off, d_c, d_f)
        y = np.where(known, y, y_hat)  # unknown frames: the model's own completion
        g = np.empty_like(theta)
        g[:F] = np.einsum("bt,btf->f", y_hat - y, X)
        g[F] = -(_switches(y_hat, 1) - _switches(y, 1))
        g[F + 1] = -(_switches(y_hat, -1) - _switches(y, -1))
        g = config.lam * theta + g / y.size
        theta -= config.eta0 / np.sqrt(1.0 + i) * g
        theta[F:] = np.maximum(theta[F:], 0.0)
        if i >= len(order) // 2:
            avg += theta
            n_avg += 1
    theta = avg / max(n_avg, 1)
    return {"w": theta[:F], "p_on": float(theta[F]), "p_off": float(theta[F + 1])}


def fit(batches: list[Batch], config: TrainConfig) -> ContactModel:
    """One model (four keys) from noisy batches."""
    per_key: dict[str, list] = defaultdict(list)
    for b in batches:
        d_c, d_f = config.decode.frames(b.fps)
        keys = np.array(b.keys)
        for key in sorted(set(b.keys)):
            sel = keys == key
            per_key[key].append((b.X[sel], b.y[sel].astype(float), b.known[sel], d_c, d_f))
    weights = {}
    for j, key in enumerate(sorted(per_key)):
        t0 = time.perf_counter()
        weights[key] = _fit_key(per_key[key], config, seed=1000 + j)
        log.info("trained %s on %d chain groups in %.1f s", key, len(per_key[key]), time.perf_counter() - t0)
    return ContactModel(weights, config.features, config.decode)


def train(data_dir: Path, config: TrainConfig = TrainConfig(), exclude: tuple[str, ...] = ()) -> ContactModel:
    clips = clean_clips(data_dir, exclude)
    log.info("building noisy training data from %d clips (%d seeds x %d frames)", len(clips), len(config.seeds),
             len(config.frames))
    return fit(noisy_batches(clips, config), config)


# --------------------------------------------------------------------------------------------------
def onset_errors(pred: np.ndarray, truth: np.ndarray, valid: np.ndarray) -> list[int]:
    """|frames| from each true onset/offset (inside valid frames) to the nearest predicted one."""
    out = []
    for col in range(truth.shape[1]):
        edges_t = np.flatnonzero(np.diff(truth[:, col].astype(np.int8))) + 1
        edges_p = np.flatnonzero(np.diff(pred[:, col].astype(np.int8))) + 1
        for e in edges_t:
            if valid[e - 1, col] and valid[e, col] and len(edges_p):
                out.append(int(np.min(np.abs(edges_p - e))))
    return out


def evaluate_file(model: ContactModel | None, motion: Motion, truth_contact: np.ndarray, valid: np.ndarray,
                  rule=None) -> dict:
    """Foot-level F1 (valid frames) and onset errors of the model (or of ``rule(motion)``)."""
    sched = model.predict(motion) if model is not None else rule(motion)
    feet = sched.feet
    scores = [f1(feet[valid[:, k], k], truth_contact[valid[:, k], k]) for k in range(2) if valid[:, k].any()]
    return {"f1": float(np.mean(scores)), "onset_errors": onset_errors(feet, truth_contact, valid)}


def heuristic(motion: Motion):
    """The rule baseline, exactly as ``--contacts heuristic`` runs it."""
    from .stage import ContactsConfig, detect_contacts

    return detect_contacts(motion, ContactsConfig(method="heuristic"))


def _summary(rows: list[dict]) -> dict:
    errs = [e for r in rows for e in r["onset_errors"]]
    values, counts = np.unique(np.minimum(errs, 10), return_counts=True) if errs else ([], [])
    ceiling = {"mean_f1_floor_ceiling": float(np.mean([r["f1_floor_ceiling"] for r in rows]))} if (
        rows and "f1_floor_ceiling" in rows[0]) else {}
    return {**ceiling, "mean_f1": float(np.mean([r["f1"] for r in rows])),
            "min_f1": float(np.min([r["f1"] for r in rows])),
            "mean_f1_heuristic": float(np.mean([r["f1_heuristic"] for r in rows])),
            "onset_error_median_frames": float(np.median(errs)) if errs else float("nan"),
            "onset_error_p90_frames": float(np.percentile(errs, 90)) if errs else float("nan"),
            "onset_error_histogram": {str(int(k)): int(v) for k, v in zip(values, counts, strict=True)}}


def evaluate_forceplate_noisy(data_dir: Path, config: TrainConfig = TrainConfig()) -> dict:
    """Leave-one-trial-out: for each force-plate trial, a model trained without it (and without its
    noisy files) is scored on its provided noisy files in all three frames."""
    from ..metrics.truth import load_truth

    rows = []
    for truth_path in sorted((data_dir / "forceplate").glob("*.npz")):
        trial = truth_path.stem
        model = train(data_dir, config, exclude=(trial,))
        truth = load_truth(truth_path)
        for noisy in sorted((data_dir / "forceplate_noisy").glob(f"{trial}__*.npz")):
            motion = load_motion(noisy)
            t0 = time.perf_counter()
            r = evaluate_file(model, motion, truth.contact, truth.contact_valid)
            seconds = time.perf_counter() - t0
            h = evaluate_file(None, motion, truth.contact, truth.contact_valid, rule=heuristic)
            rows.append({"file": noisy.name, "f1": r["f1"], "f1_heuristic": h["f1"], "onset_errors": r["onset_errors"],
                         "seconds_per_second": seconds / motion.duration})
            log.info("%-45s F1 %.3f (heuristic %.3f)", noisy.name, r["f1"], h["f1"])
    return {"rows": rows, **_summary(rows)}


def evaluate_mediapipe(model: ContactModel, data_dir: Path) -> dict:
    """Real MediaPipe estimates (mediapipe33/, 25 fps) against parkour_gt contact where force_valid.
    No parkour clip is used in training, so the shipped model is held out here."""
    from ..metrics.truth import load_truth

    rows = []
    for path in sorted((data_dir / "mediapipe33").glob("*.npz")):
        truth_path = data_dir / "parkour_gt" / path.name
        if not truth_path.exists():
            continue
        motion = load_motion(path, skeleton="mediapipe33", fps=25.0)
        truth = load_truth(truth_path)
        r = evaluate_file(model, motion, truth.contact, truth.contact_valid)
        h = evaluate_file(None, motion, truth.contact, truth.contact_valid, rule=heuristic)
        ceiling = floor_contact_ceiling(truth)
        rows.append({"file": path.name, "f1": r["f1"], "f1_heuristic": h["f1"], "onset_errors": r["onset_errors"],
                     "f1_floor_ceiling": ceiling})
        log.info("%-45s F1 %.3f (heuristic %.3f; floor contacts only, perfect: %.3f)", path.name, r["f1"], h["f1"],
                 ceiling)
    return {"rows": rows, **_summary(rows)}


RAISED_M = 0.3  # a foot whose ankle and toe are both this far above the truth's floor stands on an obstacle


def floor_contact_ceiling(truth: Truth) -> float:
    """The foot-level F1 of labels equal to the truth's contacts except those on a raised surface (a vault box):
    what a classifier that finds every contact with the floor, and only those, scores. (Its labels are the feet's
    contact with the one floor; on the parkour clips a foot on a 1 m box moves in MediaPipe's keypoints.) The floor
    is the truth's lowest foot level: the 5th percentile over frames and feet of the lower of ankle and toe."""
    names = list(CANONICAL_JOINTS)
    z = truth.joints[..., 2]
    low = np.stack([np.fmin(z[:, names.index(f"{s}_ankle")], z[:, names.index(f"{s}_toe")]) for s in "lr"], axis=1)
    raised = low - np.nanpercentile(low, 5) > RAISED_M
    valid, contact = truth.contact_valid, truth.contact.astype(bool)
    best = contact & ~raised
    return float(np.mean([f1(best[valid[:, k], k], contact[valid[:, k], k]) for k in range(2) if valid[:, k].any()]))
