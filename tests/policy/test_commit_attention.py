"""PolicyConfig.commit_attention: e' reads the most attended candidate alone (run time)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from langpolicy.cli import main
from langpolicy.errors import InvalidInputError
from langpolicy.policy.attention import SemanticModel
from langpolicy.policy.base import PolicyModule
from langpolicy.policy.checkpoint import export_policy, load_policy, save_policy
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.ensemble import EnsemblePolicy
from langpolicy.policy.language import WordTable
from langpolicy.policy.model import LanguagePolicy, start_subtask
from langpolicy.policy.variants import build_policy

from .conftest import VOCAB, make_policy

FEATURES = np.random.default_rng(0).random((6, 5)).astype(np.float32)
MASK = np.array([True, True, True, False, False, False])
SENTENCE = "pick up the red cup"


def committing(seed: int = 0) -> LanguagePolicy:
    return make_policy(seed, commit_attention=True).eval()


def e_at(policy: LanguagePolicy, slot: int) -> torch.Tensor:
    """e with the attention one-hot at `slot` and the sentence's own s."""
    sem = policy.semantic
    assert isinstance(sem, SemanticModel)
    ids, wmask = policy.words.ids([SENTENCE])
    s = sem.sentence(policy.words(ids), wmask)
    feats = policy.encode_features(torch.as_tensor(FEATURES).unsqueeze(0))
    one_hot = F.one_hot(torch.tensor([slot]), len(MASK)).float()
    return sem.task_embedding(feats, one_hot, s)


@torch.no_grad()
def test_a_committed_policy_reads_the_top_candidate_alone_and_reports_the_soft_attention() -> None:
    on, off = committing(), make_policy(0).eval()
    e_on, h_on, a_on = start_subtask(on, FEATURES, MASK, SENTENCE, np.zeros(7))
    e_off, h_off, a_off = start_subtask(off, FEATURES, MASK, SENTENCE, np.zeros(7))
    np.testing.assert_array_equal(a_on, a_off)
    assert 0.0 < a_on.max() < 0.99  # an untrained attention is soft, so committing matters
    assert torch.equal(h_on, h_off)
    torch.testing.assert_close(e_on, e_at(on, int(np.argmax(a_on))))
    assert not torch.allclose(e_on, e_off)


@torch.no_grad()
def test_a_choice_overrides_the_top_candidate_and_a_padded_slot_is_refused() -> None:
    policy = committing()
    a = policy.reset(FEATURES, MASK, SENTENCE, np.zeros(7))
    other = next(i for i in range(3) if i != int(np.argmax(a)))
    policy.reset(FEATURES, MASK, SENTENCE, np.zeros(7), choice=other)
    torch.testing.assert_close(policy.runtime.current().e, e_at(policy, other))
    with pytest.raises(InvalidInputError, match=r"choice 4 is not a candidate.*\[0, 1, 2\]"):
        policy.reset(FEATURES, MASK, SENTENCE, np.zeros(7), choice=4)


@torch.no_grad()
def test_no_candidate_at_all_leaves_nothing_to_commit_to() -> None:
    policy = committing()
    a = policy.reset(FEATURES, np.zeros(6, dtype=bool), SENTENCE, np.zeros(7))
    assert not a.any()
    policy.act(np.zeros(7))  # still acts, on e' = 0


@torch.no_grad()
def test_ensemble_members_all_commit_to_the_candidate_of_their_mean_attention() -> None:
    seeds = (0, 1, 2, 3, 4)
    own = [np.argmax(committing(s).reset(FEATURES, MASK, SENTENCE, np.zeros(7))) for s in seeds]
    assert len(set(own)) > 1  # the members disagree, so some must give up their own choice
    ensemble = EnsemblePolicy([committing(s) for s in seeds])
    mean = ensemble.reset(FEATURES, MASK, SENTENCE, np.zeros(7))
    choice = int(np.argmax(mean))
    for m in ensemble.policies():
        assert isinstance(m, LanguagePolicy)
        torch.testing.assert_close(m.runtime.current().e, e_at(m, choice))
    assert ensemble._stacked is not None
    members = [m for m in ensemble.policies() if isinstance(m, LanguagePolicy)]
    e = ensemble.runtime.current().e
    torch.testing.assert_close(e, torch.cat([e_at(m, choice) for m in members]))


def test_export_sets_commit_attention_and_refuses_it_without_the_semantic_model(
    tmp_path: Path,
) -> None:
    src = tmp_path / "ours.safetensors"
    save_policy(make_policy(), src)
    argv = ["policy", "export", str(src), "--out", str(tmp_path / "c.safetensors")]
    assert main([*argv, "--commit-attention"]) == 0
    assert load_policy(tmp_path / "c.safetensors").config.commit_attention
    assert PolicyConfig().commit_attention is False
    torch.manual_seed(0)
    rnn: PolicyModule = build_policy(
        PolicyConfig(encoder="trainable", variant="full-rnn"),
        WordTable.build("trainable", VOCAB, dim=16),
    )
    rnn.normalizer.fit(np.array([[-1.0] * 6 + [0.0], [1.0] * 6 + [1.0]]))
    save_policy(rnn, tmp_path / "rnn.safetensors")
    with pytest.raises(InvalidInputError, match=r"commit_attention need.*'full-rnn'"):
        export_policy(
            tmp_path / "rnn.safetensors", tmp_path / "x.safetensors", {"commit_attention": True}
        )


def test_a_variant_without_the_semantic_model_refuses_the_setting_at_reset() -> None:
    torch.manual_seed(0)
    ff = build_policy(
        PolicyConfig(encoder="trainable", variant="ff-attention", commit_attention=True),
        WordTable.build("trainable", VOCAB, dim=16),
    )
    ff.normalizer.fit(np.array([[-1.0] * 6 + [0.0], [1.0] * 6 + [1.0]]))
    with pytest.raises(InvalidInputError, match=r"^commit_attention need.*'ff-attention'"):
        ff.eval().reset(FEATURES, MASK, SENTENCE, np.zeros(7))
