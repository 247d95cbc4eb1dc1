"""Command-line `key=value` settings keep their field's type and name what is wrong."""

from __future__ import annotations

import pytest

from langpolicy.errors import InvalidInputError
from langpolicy.overrides import coerce_override, split_override
from langpolicy.perception.train import DetectorTrainConfig
from langpolicy.train import TrainConfig


def test_values_take_the_type_of_the_field_they_replace() -> None:
    assert coerce_override("steps", 10, "7000") == 7000
    assert coerce_override("lr", 1e-3, "0.5") == 0.5
    assert coerce_override("augment", True, "no") is False
    assert coerce_override("candidates", "oracle", "detector") == "detector"
    assert split_override("policy.target=commands") == ("policy.target", "commands")


def test_a_value_of_the_wrong_type_is_a_clear_error_in_both_configs() -> None:
    with pytest.raises(InvalidInputError, match="'steps' takes an integer, got 'many'"):
        TrainConfig().with_overrides(["steps=many"])
    with pytest.raises(InvalidInputError, match="'augment' takes true or false, got 'maybe'"):
        DetectorTrainConfig().with_overrides(["augment=maybe"])
    with pytest.raises(InvalidInputError, match="key=value"):
        TrainConfig().with_overrides(["=3"])
    cfg = TrainConfig().with_overrides(["policy.target=commands", "steps=5"])
    assert cfg.policy.target == "commands" and cfg.steps == 5


def test_a_loss_weight_is_set_by_policy_loss_name_and_checked() -> None:
    cfg = TrainConfig().with_overrides(["policy.loss.phase=0.1", "policy.loss.delta=0"])
    assert cfg.policy.loss.phase == 0.1 and cfg.policy.loss.delta == 0.0
    assert cfg.policy.loss.trajectory == 5.0  # the others keep the paper's values
    with pytest.raises(InvalidInputError, match=r"unknown loss weight 'policy\.loss\.phi'.*phase"):
        TrainConfig().with_overrides(["policy.loss.phi=1"])
    with pytest.raises(InvalidInputError, match=r"loss weight phase must be >= 0, got -1\.0"):
        TrainConfig().with_overrides(["policy.loss.phase=-1"])
