"""The learned contact model: linear unary scores over contact features, switching costs, and
minimum durations, decoded exactly (:mod:`refine.contacts.decode`).

For foot point p at frame t the contact score is u_t = w_k . phi_t(p), with one weight vector
per key k = (point type heel/toe) x (input kind global / root-relative, with or without image
keypoints), and switching costs
p_on, p_off >= 0 per key. Weights live in a small JSON file in ``models/`` (see its model card).
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..errors import RefineError
from ..io.atomic import write_text_atomic
from ..motion import Motion
from ..resources import model_file
from .ballistic import BallisticPrior
from .decode import viterbi
from .features import FeatureConfig, contact_features, has_image
from .ground_line import GroundLinePrior
from .schedule import ContactSchedule

log = logging.getLogger(__name__)
MODEL_FILE = "contacts_v1.json"
POINT_TYPES = ("heel", "toe", "heel", "toe")  # CONTACT_POINTS order: l_heel, l_toe, r_heel, r_toe


@dataclass(frozen=True)
class DecodeConfig:
    """Minimum run lengths in seconds (interior runs; the clip may cut the first and last)."""

    min_contact_s: float = 0.06
    min_flight_s: float = 0.06

    def frames(self, fps: float) -> tuple[int, int]:
        return max(1, round(self.min_contact_s * fps)), max(1, round(self.min_flight_s * fps))


def model_key(point: int, root_relative: bool, image: bool = False) -> str:
    """'heel/global', 'toe/rootrel+image', ...: point type / input kind."""
    return f"{POINT_TYPES[point]}/{'rootrel' if root_relative else 'global'}{'+image' if image else ''}"


def motion_key(point: int, motion: Motion, keys) -> str:
    """The key for a motion's point: with image features when the motion has them and the model knows them."""
    key = model_key(point, motion.root_relative, has_image(motion))
    return key if key in keys else model_key(point, motion.root_relative)


@dataclass
class ContactModel:
    """Weights per key: ``w`` (F,), ``p_on``, ``p_off``; plus the configs they were trained with."""

    weights: dict[str, dict[str, np.ndarray | float]]
    features: FeatureConfig = field(default_factory=FeatureConfig)
    decode: DecodeConfig = field(default_factory=DecodeConfig)
    version: str = "1"
    card: dict = field(default_factory=dict)

    def scores(self, motion: Motion, X: np.ndarray | None = None) -> np.ndarray:
        """Unary contact scores (T, 4): > 0 favours contact."""
        keys = [motion_key(p, motion, self.weights) for p in range(4)]
        use_image = keys[0].endswith("+image")
        X = contact_features(motion, self.features, use_image) if X is None else X
        n_weights = len(self.weights[keys[0]]["w"])
        if X.shape[-1] != n_weights:
            raise RefineError(f"the contact model ({keys[0]}) has {n_weights} weights but this version of refine "
                              f"computes {X.shape[-1]} features: the model file is from another version; retrain it "
                              f"(refine train-contacts) or reinstall refine")
        return np.stack([X[:, p] @ self.weights[keys[p]]["w"] for p in range(4)], axis=1)

    def predict(self, motion: Motion, ground: GroundLinePrior | None = None,
                ballistic: BallisticPrior | None = None, com: np.ndarray | None = None) -> ContactSchedule:
        """Labels decoded from the learned scores plus two fixed rules: ``ground`` (default
        :class:`GroundLinePrior`: feet far above a static camera's floor row are not on the floor) and
        ``ballistic`` (default :class:`BallisticPrior`: the flight of a jump that the first decoding's stances
        cannot make, :mod:`refine.contacts.ballistic`; when it finds one, the scores are decoded again). ``com``:
        the body model's COM of the motion's joints, if the caller has it."""
        offsets = (ground or GroundLinePrior()).offsets(motion)
        u = self.scores(motion) + offsets
        labels = self._decode(u, motion)
        rules = [" + image floor-row rule"] if offsets.any() else []
        flight = (ballistic or BallisticPrior()).offsets(motion, labels, com)
        if flight.any():
            u = u + flight
            labels = self._decode(u, motion)
            rules.append(" + jump-flight rule")
        margin = 1.0 / (1.0 + np.exp(-np.clip(u, -30, 30)))
        return ContactSchedule(labels, margin, f"learned model v{self.version} (structured, Viterbi){''.join(rules)}")

    def _decode(self, u: np.ndarray, motion: Motion) -> np.ndarray:
        """Viterbi labels (T, 4) of the scores ``u`` with this model's switching costs and minimum durations."""
        d_c, d_f = self.decode.frames(motion.fps)
        labels = np.empty(u.shape, dtype=bool)
        for p in range(4):
            wk = self.weights[motion_key(p, motion, self.weights)]
            labels[:, p] = viterbi(u[None, :, p], float(wk["p_on"]), float(wk["p_off"]), d_c, d_f)[0]
        return labels

    # ----------------------------------------------------------------------------------------------
    def to_json(self) -> str:
        doc = {"version": self.version, "features": asdict(self.features), "decode": asdict(self.decode),
               "card": self.card,
               "weights": {k: {"w": np.round(np.asarray(v["w"]), 6).tolist(), "p_on": float(v["p_on"]),
                               "p_off": float(v["p_off"])} for k, v in self.weights.items()}}
        return json.dumps(doc, indent=1)

    def save(self, path: str | Path) -> None:
        write_text_atomic(path, self.to_json())

    @staticmethod
    def from_json(text: str) -> ContactModel:
        doc = json.loads(text)
        feats = doc["features"]
        feats["offsets_s"] = tuple(feats["offsets_s"])
        weights = {k: {"w": np.asarray(v["w"]), "p_on": v["p_on"], "p_off": v["p_off"]}
                   for k, v in doc["weights"].items()}
        return ContactModel(weights, FeatureConfig(**feats), DecodeConfig(**doc["decode"]), doc["version"],
                            doc.get("card", {}))

    @staticmethod
    def load(path: str | Path | None = None) -> ContactModel:
        """The shipped model (``models/contacts_v1.json``) or a file written by ``refine train-contacts``."""
        text = Path(path).read_text() if path is not None else model_file(MODEL_FILE).read_text()
        return ContactModel.from_json(text)
