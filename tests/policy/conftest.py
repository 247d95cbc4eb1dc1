"""Tiny synthetic batches for the policy tests."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from langpolicy.policy import batch as K
from langpolicy.policy.language import WordTable
from langpolicy.policy.model import LanguagePolicy, PolicyConfig

VOCAB = ["pick", "up", "the", "red", "green", "cup", "pour", "all", "some", "into", "bowl"]


def make_batch(b: int = 4, t: int = 30, c: int = 6, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    lengths = torch.randint(t // 2, t + 1, (b,), generator=g)
    lengths[0] = t
    phase = torch.linspace(0, 1, t)
    states = torch.zeros(b, t, 7)
    for i in range(b):
        amp = torch.rand(6, generator=g)
        states[i, :, :6] = torch.sin(phase.unsqueeze(-1) * 3.0 * amp)
        states[i, t // 2 :, 6] = 1.0
        states[i, lengths[i] :] = states[i, lengths[i] - 1]  # edge padding
    mask = torch.arange(t).unsqueeze(0) < lengths.unsqueeze(1)
    n_cand = torch.randint(2, c + 1, (b,), generator=g)
    cand_mask = torch.arange(c).unsqueeze(0) < n_cand.unsqueeze(1)
    features = torch.rand(b, c, 5, generator=g) * cand_mask.unsqueeze(-1)
    label = torch.stack([torch.randint(0, int(n), (1,), generator=g)[0] for n in n_cand])
    word_ids = torch.randint(1, len(VOCAB) + 1, (b, 15), generator=g)
    word_mask = torch.arange(15).unsqueeze(0) < torch.randint(3, 10, (b, 1), generator=g)
    word_ids = word_ids * word_mask
    return {
        K.WORD_IDS: word_ids,
        K.WORD_MASK: word_mask,
        K.FEATURES: features,
        K.CANDIDATE_MASK: cand_mask,
        K.ATTENTION_LABEL: label,
        K.STATES: states,
        K.MASK: mask,
        K.LENGTH: lengths,
    }


def make_policy(seed: int = 0, **overrides: object) -> LanguagePolicy:
    torch.manual_seed(seed)
    cfg = PolicyConfig(encoder="trainable", **overrides)  # type: ignore[arg-type]
    policy = LanguagePolicy(cfg, WordTable.build("trainable", VOCAB, dim=16))
    policy.normalizer.fit(np.array([[-1.0] * 6 + [0.0], [1.0] * 6 + [1.0]]))
    return policy


@pytest.fixture
def batch() -> dict[str, torch.Tensor]:
    return make_batch()


@pytest.fixture
def policy() -> LanguagePolicy:
    return make_policy()
