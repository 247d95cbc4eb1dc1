"""The trained detector: image -> detections; its checkpoint; and the perception it feeds."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch

from langpolicy.data.candidates import CandidateSlots, candidate_slots
from langpolicy.errors import CheckpointError, InvalidInputError
from langpolicy.perception.detection import Detection, match_detections
from langpolicy.perception.network import DetectorNet, NetworkConfig
from langpolicy.perception.preprocess import to_input
from langpolicy.perception.targets import DecodeConfig, decode
from langpolicy.shipped import SHIPPED_DETECTOR
from langpolicy.weights import load_weights, read_meta, save_weights

DETECTOR_VERSION: Final[int] = 1


class Detector:
    """A DetectorNet with its decoding: camera images in, detections (best first) out."""

    def __init__(self, net: DetectorNet, decode_config: DecodeConfig | None = None) -> None:
        self.net = net.eval()
        self.decode_config = decode_config or DecodeConfig()

    @property
    def config(self) -> NetworkConfig:
        return self.net.config

    @torch.inference_mode()
    def detect_batch(self, images: np.ndarray) -> list[list[Detection]]:
        """(B, 320, 569, 3) uint8 camera images -> per image up to 6 detections, best first."""
        cfg = self.config
        x = to_input(images, (cfg.input_height, cfg.input_width))  # (B, 3, h, w)
        device = next(self.net.parameters()).device  # the network's (--device)
        return decode(self.net(x.to(device)).cpu(), self.decode_config)

    def detect(self, image: np.ndarray) -> list[Detection]:
        """One (320, 569, 3) uint8 camera image -> up to 6 detections, best first."""
        if not isinstance(image, np.ndarray) or image.ndim != 3:
            shape = getattr(image, "shape", None)
            raise InvalidInputError(f"detect takes one (H, W, 3) image, got shape {shape}")
        return self.detect_batch(image)[0]


def save_detector(
    detector: Detector, path: str | Path, extra: dict[str, Any] | None = None
) -> None:
    """Write `path` (.safetensors) atomically; the header holds the configs to rebuild it."""
    meta = {
        "detector_version": str(DETECTOR_VERSION),
        "network": json.dumps(detector.config.to_dict()),
        "decode": json.dumps(asdict(detector.decode_config)),
        "extra": json.dumps(extra or {}),
    }
    save_weights(path, detector.net, meta)


def detector_header(path: str | Path) -> dict[str, str]:
    return read_meta(path, "detector")


def load_detector(path: str | Path | None = None) -> Detector:
    """Rebuild a detector from `path` (the shipped one when None)."""
    p = Path(path) if path is not None else SHIPPED_DETECTOR
    meta = detector_header(p)
    if meta.get("detector_version") != str(DETECTOR_VERSION):
        raise CheckpointError(
            f"{p} holds detector version {meta.get('detector_version')!r}; this langpolicy "
            f"reads version {DETECTOR_VERSION}"
        )
    try:
        net_cfg = NetworkConfig.from_dict(json.loads(meta["network"]))
        dec_cfg = DecodeConfig(**json.loads(meta["decode"]))
    except (KeyError, ValueError, TypeError) as err:
        raise CheckpointError(f"{p}: damaged detector header ({err})") from err
    with torch.random.fork_rng(devices=[]):  # initial weights the file replaces: the
        net = DetectorNet(net_cfg)  # caller's global generator is not drawn from
    load_weights(net, p, "detector")
    return Detector(net, dec_cfg)


def detector_extra(path: str | Path | None = None) -> dict[str, Any]:
    p = Path(path) if path is not None else SHIPPED_DETECTOR
    out: dict[str, Any] = json.loads(detector_header(p).get("extra", "{}"))
    return out


_LOADED: dict[tuple[str, int], Detector] = {}


class DetectorPerception:
    """Candidates from the detector, ordered by confidence (the paper's F).

    A candidate's object id comes from matching its box to the scene's objects (IoU >= 0.5,
    Hungarian), not from its predicted class: that says which object the policy attended to.
    A detection that matches nothing gets the id ``unmatched:<predicted class>``.
    """

    name = "detector"

    def __init__(self, detector: Detector) -> None:
        self.detector = detector
        self.last_detections: list[Detection] = []

    @classmethod
    def load(
        cls, path: str | Path | None = None, rng: np.random.Generator | None = None
    ) -> DetectorPerception:
        """`rng` is accepted for parity with the oracle; the detector's order is its
        confidence, so it draws nothing."""
        del rng
        p = Path(path) if path is not None else SHIPPED_DETECTOR
        stat = p.stat() if p.is_file() else None
        key = (str(p.resolve()), stat.st_mtime_ns if stat else 0)
        if key not in _LOADED:  # evaluation builds one perception per episode
            _LOADED.clear()
            _LOADED[key] = load_detector(p)
        return cls(_LOADED[key])

    def candidates(
        self, env: Any, image: np.ndarray | None = None, target_id: str = ""
    ) -> CandidateSlots:
        """The candidate slots of `image` (the env's current camera image when None);
        `target_id` only labels the slot of a known target (training data), "" for none."""
        dets = self.detector.detect(env.render() if image is None else image)
        self.last_detections = dets
        visible = [o for o in env.ground_truth() if o.get("bbox") is not None]
        match = match_detections([d.bbox for d in dets], [o["bbox"] for o in visible])
        ids = [
            str(visible[m]["id"]) if m is not None else f"unmatched:{d.class_id}"
            for d, m in zip(dets, match, strict=True)
        ]
        return candidate_slots(
            ids, [d.class_index for d in dets], [list(d.bbox) for d in dets], target_id, None
        )
