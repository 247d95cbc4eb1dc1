"""The detector's candidates for every sub-task image of a dataset, as a sidecar file."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from langpolicy.data.candidate_file import CandidateTable, candidate_file_path, write_candidate_file
from langpolicy.data.candidates import candidate_slots
from langpolicy.data.dataset import DatasetConfig, DemonstrationDataset
from langpolicy.data.schema import CANDIDATE_DIM, MAX_CANDIDATES, SUBTASKS
from langpolicy.perception.detection import match_detections
from langpolicy.perception.detector import load_detector
from langpolicy.shipped import SHIPPED_DETECTOR


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def label_dataset(
    root: str | Path,
    detector: str | Path | None = None,
    name: str = "detector",
    progress: bool = True,
) -> tuple[Path, dict[str, float]]:
    """Run the detector on each stored sub-task image of `root`; write DIR/candidates-<name>.h5.

    Candidates are matched to the episode's stored objects (IoU >= 0.5, Hungarian) for their
    ids and the attention label; a target no candidate matches gets label -1 (its attention
    loss is masked). Returns the file and the share of targets matched and of images whose
    candidates all matched.
    """
    from tqdm import tqdm

    model = Path(detector) if detector is not None else SHIPPED_DETECTOR
    det = load_detector(model)
    ds = DemonstrationDataset(root, DatasetConfig(images=True, shuffle_candidates=False))
    n = len(ds)
    features = np.zeros((n, MAX_CANDIDATES, CANDIDATE_DIM), dtype=np.float32)
    mask = np.zeros((n, MAX_CANDIDATES), dtype=bool)
    labels = np.full(n, -1, dtype=np.int16)
    ids = np.full((n, MAX_CANDIDATES), "", dtype=object)
    seeds = np.zeros(n, dtype=np.int64)
    subtasks = np.zeros(n, dtype=np.int8)
    clean = 0
    for i in tqdm(range(n), desc="label", unit="image", disable=not progress):
        item = ds[i]
        image = item["image"].permute(1, 2, 0).numpy()  # (H, W, 3) uint8
        dets = det.detect(image)
        gt_mask = item["candidate_mask"].numpy()
        gt_ids = [str(x) for x, m in zip(item["candidate_ids"], gt_mask, strict=True) if m]
        gt_boxes = item["F"].numpy()[gt_mask, 1:]
        match = match_detections([d.bbox for d in dets], gt_boxes)
        cand_ids = [
            gt_ids[m] if m is not None else f"unmatched:{d.class_id}"
            for d, m in zip(dets, match, strict=True)
        ]
        clean += all(m is not None for m in match) and len(dets) == len(gt_ids)
        slots = candidate_slots(
            cand_ids,
            [d.class_index for d in dets],
            [list(d.bbox) for d in dets],
            str(item["target"]),
            None,
        )
        features[i], mask[i], labels[i] = slots.features, slots.mask, slots.label
        ids[i] = list(slots.ids)
        seeds[i], subtasks[i] = int(item["seed"]), SUBTASKS.index(str(item["subtask"]))
    ds.close()
    stats = {
        "target_matched": float((labels >= 0).mean()) if n else 0.0,
        "all_matched": clean / n if n else 0.0,
        "images": float(n),
    }
    out = candidate_file_path(root, name)
    attrs = {"detector": str(model), "detector_sha256": _sha256(model), **stats}
    write_candidate_file(out, CandidateTable(seeds, subtasks, features, mask, labels, ids, attrs))
    return out, stats
