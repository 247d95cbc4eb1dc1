"""The detector's training loop: the loss falls, and a resumed run equals an uninterrupted one."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from langpolicy.errors import InvalidInputError
from langpolicy.perception.train import DetectorTrainConfig, DetectorTrainer, augment
from perception.conftest import TINY_NETWORK, synthetic_image_set


def _cfg(**kw: object) -> DetectorTrainConfig:
    base: dict[str, object] = dict(
        steps=40,
        batch_size=8,
        lr=3e-3,
        warmup=5,
        eval_every=20,
        checkpoint_every=10,
        log_every=10,
        threads=1,
        network=TINY_NETWORK,
    )
    base.update(kw)
    return DetectorTrainConfig(**base)  # type: ignore[arg-type]


def test_a_small_training_run_lowers_the_loss(tmp_path: Path) -> None:
    images = synthetic_image_set(24)
    trainer = DetectorTrainer(
        _cfg(augment=False, eval_every=5), images, images, tmp_path, log=lambda _: None
    )
    trainer.run()
    first, last = trainer.history[0]["train_loss"], trainer.history[-1]["train_loss"]
    assert last < 0.6 * first
    assert (tmp_path / "best.safetensors").is_file() and (tmp_path / "history.json").is_file()
    assert "val_detection_rate" in trainer.history[-1]


@pytest.mark.parametrize("arm_view_weight", [1.0, 3.0])
def test_resume_gives_the_same_weights_as_an_uninterrupted_run(
    tmp_path: Path, arm_view_weight: float
) -> None:
    images = synthetic_image_set(16)
    images.kinds[:4] = 1  # some mid-pick views, which arm_view_weight draws more often
    cfg = _cfg(steps=20, arm_view_weight=arm_view_weight)
    full = DetectorTrainer(cfg, images, None, tmp_path / "full", log=lambda _: None)
    full.run()
    part = DetectorTrainer(cfg, images, None, tmp_path / "part", log=lambda _: None)
    part.run(until=10)
    resumed = DetectorTrainer(cfg, images, None, tmp_path / "part", log=lambda _: None)
    resumed.resume()
    assert resumed.step == 10
    resumed.run()
    got = resumed.net.state_dict()
    for name, a in full.net.state_dict().items():
        assert torch.equal(a, got[name]), name


def test_augmentation_is_seeded_and_keeps_images_in_range() -> None:
    x = torch.rand(4, 3, 8, 8)
    a = augment(x, torch.Generator().manual_seed(1))
    b = augment(x, torch.Generator().manual_seed(1))
    assert torch.equal(a, b) and a.min() >= 0 and a.max() <= 1 and not torch.equal(a, x)


def test_overrides_name_the_unknown_setting() -> None:
    assert DetectorTrainConfig().with_overrides(["steps=7", "lr=0.01"]).steps == 7
    with pytest.raises(InvalidInputError, match="unknown setting 'step'"):
        DetectorTrainConfig().with_overrides(["step=7"])
    with pytest.raises(InvalidInputError, match="key=value"):
        DetectorTrainConfig().with_overrides(["steps"])


def test_arm_view_weight_draws_arm_views_more_often_and_is_validated(tmp_path: Path) -> None:
    import numpy as np

    images = synthetic_image_set(40)
    images.kinds[:] = 0  # start views ...
    images.kinds[:10] = 2  # ... and a quarter with the arm in view (pour-start)
    share = {}
    for weight in (1.0, 6.0):
        trainer = DetectorTrainer(
            _cfg(arm_view_weight=weight), images, None, tmp_path / str(weight)
        )
        drawn = np.concatenate([trainer._epoch_order().numpy() for _ in range(50)])
        share[weight] = float(np.mean(images.kinds[drawn] == 2))
    assert share[1.0] == pytest.approx(0.25)  # a permutation: each image once per epoch
    assert 0.6 < share[6.0] < 0.75  # 60 / (60 + 30) = 0.67 expected
    with pytest.raises(InvalidInputError, match="arm_view_weight"):
        _cfg(arm_view_weight=0.0)


def test_positive_radius_reaches_the_batch_targets_and_is_validated() -> None:
    from langpolicy.perception.train import make_batch

    images = synthetic_image_set(4)
    grid = TINY_NETWORK.grid
    one = make_batch(images, [0, 1, 2, 3], grid, positive_radius=0.0)[1]  # heat (B, Hg, Wg)
    wide = make_batch(images, [0, 1, 2, 3], grid, positive_radius=0.75)[1]
    n_objects = int((images.classes[:4] >= 0).sum())
    assert int((one == 1.0).sum()) == n_objects  # CenterNet: the centre's cell alone
    assert int((wide == 1.0).sum()) > n_objects and bool(((one == 1.0) <= (wide == 1.0)).all())
    assert DetectorTrainConfig().with_overrides(["positive_radius=0"]).positive_radius == 0.0
    with pytest.raises(InvalidInputError, match="positive_radius must be in"):
        _cfg(positive_radius=2.0)


def test_the_initial_weights_come_from_the_seed_and_the_global_rng_is_left_alone(
    tmp_path: Path,
) -> None:
    images = synthetic_image_set(8)
    torch.manual_seed(123)
    before = torch.random.get_rng_state()
    a = DetectorTrainer(_cfg(), images, None, tmp_path / "a", log=lambda _: None)
    assert torch.equal(torch.random.get_rng_state(), before)
    torch.manual_seed(456)
    b = DetectorTrainer(_cfg(), images, None, tmp_path / "b", log=lambda _: None)
    c = DetectorTrainer(_cfg(seed=1), images, None, tmp_path / "c", log=lambda _: None)
    pa, pb, pc = (list(t.net.parameters()) for t in (a, b, c))
    assert all(torch.equal(x, y) for x, y in zip(pa, pb, strict=True))
    assert not all(torch.equal(x, z) for x, z in zip(pa, pc, strict=True))
