"""The slot parser: what a sentence says about its object and amount, read in context.

MiniLM (frozen, all-MiniLM-L6-v2, first transformer layer: `ENCODER_LAYER`) gives each
token a 384-d state that carries its context,
so "small" in "a small amount" and in "the small bowl" differ, and an unseen synonym
("maroon") lands near the words it resembles. Per slot k (`lang.slots.SLOTS`) the parser
attends over the token states and classifies the pooled vector:

    u_j     = tanh(A h_j + b)                   (H = 64)
    alpha_k = softmax_j(q_k . u_j)              over the sentence's tokens
    p_k     = softmax(W_k relu(V_k sum_j alpha_kj h_j))   over SLOT_VALUES[k]

With `context` a small bidirectional GRU runs over the token states first, c_j =
BiGRU(h)_j (H/2 each way), and both the attention and the heads read [h_j ; c_j]: layer 1
knows a word's neighbours but not which noun phrase it sits in, so in "pour into the green
bowl until the cup is empty" the colour slot could not tell the bowl's colour from the
cup's (docs/grounding.md, "Which noun a word belongs to").

About 0.2 M parameters on top of the frozen encoder (0.3 M with the context); trained on
`lang.slots` references (`langpolicy grounder train`); four of them, from four seeds,
average their readings (`ParserEnsemble`), shipped as `assets/grounder.safetensors`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Final

import torch
from torch import nn

from langpolicy.errors import CheckpointError, InvalidInputError
from langpolicy.grounding.attended import ARTICLES, attended_word, sentence_tokens
from langpolicy.grounding.colors import tabletop_colors
from langpolicy.grounding.lexicon import Lexicon, LexiconReading
from langpolicy.grounding.noun_kind import NounKinds, NounReading, default_noun_kinds
from langpolicy.grounding.ordinal import rank_said
from langpolicy.grounding.spelling import Correction, Speller
from langpolicy.lang.encoders import MINILM_DIM, minilm_knows_word, minilm_token_states
from langpolicy.lang.slots import SLOT_VALUES, SLOTS
from langpolicy.lang.tokenize import check_sentence, tokenize
from langpolicy.shipped import SHIPPED_GROUNDER
from langpolicy.weights import load_weights, read_meta, save_weights

GROUNDER_VERSION: Final[int] = 3
"""2: a position slot ("the cup on the left") and an ensemble of parsers. 3: a negation slot
("the cup that is not green") and pour sentences that name the cup being poured."""
ENCODER_LAYER: Final[int] = 1
"""Which MiniLM layer the parser reads. Over 600 references made only of held-out words
(docs/grounding.md), a parser on layer 1 read the quantity right in 0.995 of them, one on
layer 6 in 0.82; colours were poor from either (0.57 / 0.55), shapes better from layer 6
(0.96 against 0.88)."""

CONTEXT_NONE: Final[str] = "none"
CONTEXT_BIGRU: Final[str] = "bigru"
"""The header's `context`: whether the parsers read a BiGRU's context beside the token
states (`SlotParser`)."""


@dataclass(frozen=True)
class SlotBelief:
    """The parser's reading of one sentence: a distribution over each slot's values, and
    the word each slot attended to most (for messages: "I see no *purple* cup")."""

    text: str
    probs: Mapping[str, Mapping[str, float]]
    words: Mapping[str, str]
    color_word: str | None = None
    """A colour name with a word the parser never saw ("salmon"): the colour slot then holds
    the tabletop colours it looks like (`grounding.colors`), and messages use the word."""
    color_values: tuple[str, ...] = ()
    """The tabletop colours `color_word` names, nearest first (("red", "pink") for
    "salmon"); an object of any of them agrees with the colour slot. Empty when the
    parser read the colour itself."""
    lexicon: tuple[LexiconReading, ...] = ()
    """Size and shape words the parser never saw, read by their nearest known word
    (`grounding.lexicon`): "cylindrical" as round."""
    kind_word_unknown: bool = False
    """The word the kind slot attended to is outside the parser's vocabulary ("vessel"):
    its cup-or-bowl reading is a guess, which `grounding.resolve.fit` does not hold
    against an object of either kind."""
    kind_word_container: float | None = None
    """P(container) of an unknown kind word (`grounding.noun_kind`); below its threshold
    the word names another thing and the kind slot reads "other"."""
    corrections: tuple[Correction, ...] = ()
    """Typing slips read as known words before parsing ("grene" as "green",
    `grounding.spelling`); `text` stays as it was typed."""
    rank: int = 1
    """The place counted from the side the position slot names ("the second bowl from the
    left": 2; `grounding.ordinal`); 1 when the sentence counts nothing."""

    def value(self, slot: str) -> str:
        """The most probable value of `slot`."""
        p = self.probs[slot]
        return max(p, key=lambda v: p[v])

    def to_json(self) -> dict[str, Any]:
        return {
            "slots": {k: self.value(k) for k in SLOTS},
            "probs": {k: {v: round(p, 4) for v, p in d.items()} for k, d in self.probs.items()},
        }


class SlotParser(nn.Module):
    """Token states (B, L, 384) and mask (B, L) -> per slot logits (B, n_k) and the
    attention weights (B, K, L)."""

    def __init__(self, hidden: int = 64, context: bool = False) -> None:
        super().__init__()
        if context and hidden % 2:
            raise InvalidInputError(f"a context parser needs an even hidden size, got {hidden}")
        self.hidden = hidden
        self.context = (
            nn.GRU(MINILM_DIM, hidden // 2, batch_first=True, bidirectional=True)
            if context
            else None
        )
        width = MINILM_DIM + (hidden if context else 0)
        self.key = nn.Linear(width, hidden)
        self.query = nn.Parameter(torch.randn(len(SLOTS), hidden) * 0.1)
        self.heads = nn.ModuleList(
            nn.Sequential(nn.Linear(width, hidden), nn.ReLU(), nn.Linear(hidden, len(v)))
            for v in SLOT_VALUES.values()
        )

    def forward(
        self, states: torch.Tensor, mask: torch.Tensor
    ) -> tuple[list[torch.Tensor], torch.Tensor]:
        if states.ndim != 3 or states.shape[-1] != MINILM_DIM or mask.shape != states.shape[:2]:
            raise InvalidInputError(
                f"states must be (B, L, {MINILM_DIM}) with mask (B, L), got "
                f"{tuple(states.shape)} and {tuple(mask.shape)}"
            )
        if self.context is not None:
            states = torch.cat([states, self._context(states, mask)], dim=-1)  # (B, L, 384+H)
        u = torch.tanh(self.key(states))  # (B, L, H)
        scores = torch.einsum("blh,kh->bkl", u, self.query)  # (B, K, L)
        # a sentence with no token left would give NaN; parse() refuses those before here
        scores = scores.masked_fill(~mask[:, None, :], -1e9)
        alpha = torch.softmax(scores, dim=-1)
        pooled = torch.einsum("bkl,bld->bkd", alpha, states)  # (B, K, width)
        logits = [head(pooled[:, k]) for k, head in enumerate(self.heads)]
        return logits, alpha

    def _context(self, states: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """c_j (B, L, H): the BiGRU over each sentence's own tokens (packed, so the
        backward direction starts at the sentence's last token, not at the padding)."""
        assert self.context is not None
        lengths = mask.sum(dim=1).clamp_min(1).cpu()
        packed = nn.utils.rnn.pack_padded_sequence(
            states, lengths, batch_first=True, enforce_sorted=False
        )
        out, _ = self.context(packed)
        c, _ = nn.utils.rnn.pad_packed_sequence(out, batch_first=True, total_length=mask.shape[1])
        return c


class ParserEnsemble(nn.Module):
    """Slot parsers trained from different seeds (their own corpora and initialisations);
    their slot distributions are averaged:

        p_k = 1/M sum_m softmax(logits_k^m)

    Returns log p_k as the logits (so softmax and argmax downstream read the average) and
    the members' mean attention. A parser alone reads words it never saw by the luck of its
    seed: over four seeds, every slot right on validation words in 0.37-0.51 of references,
    the four together 0.50 (docs/grounding.md)."""

    def __init__(self, members: int = 1, hidden: int = 64, context: bool = False) -> None:
        super().__init__()
        if members < 1:
            raise InvalidInputError(f"an ensemble needs at least one member, got {members}")
        self.hidden = hidden
        self.context = context
        self.members = nn.ModuleList(SlotParser(hidden, context) for _ in range(members))

    def forward(
        self, states: torch.Tensor, mask: torch.Tensor
    ) -> tuple[list[torch.Tensor], torch.Tensor]:
        outs = [m(states, mask) for m in self.members]
        probs = [
            torch.stack([torch.softmax(o[0][k], dim=-1) for o in outs]).mean(0)
            for k in range(len(SLOTS))
        ]
        alpha = torch.stack([o[1] for o in outs]).mean(0)
        return [torch.log(p.clamp_min(1e-12)) for p in probs], alpha


class Grounder:
    """The parser with its encoder: sentences in, `SlotBelief`s out."""

    def __init__(
        self,
        net: SlotParser | ParserEnsemble,
        info: Mapping[str, Any] | None = None,
        vocabulary: frozenset[str] = frozenset(),
        lexicon: Lexicon | None = None,
        speller: Speller | None = None,
        nouns: NounKinds | None = None,
    ) -> None:
        self.net = net.eval()
        self.info = dict(info or {})
        self.vocabulary = vocabulary
        """Every word of the parser's training corpus; a colour word outside it is read
        by how the colour looks (`grounding.colors`), a size or shape word by the known
        word it lies nearest to (`lexicon`), not by the parser."""
        self.lexicon = lexicon if lexicon is not None else Lexicon(vocabulary)
        self.speller = speller if speller is not None else Speller(vocabulary, minilm_knows_word)
        """Typing slips, read as the one known word they are a slip from before parsing."""
        self._nouns = nouns

    def with_nouns(self, nouns: NounKinds) -> Grounder:
        """The same grounder with another noun classifier (to measure one against another)."""
        return Grounder(self.net, self.info, self.vocabulary, self.lexicon, self.speller, nouns)

    @property
    def nouns(self) -> NounKinds:
        """Whether a kind word outside the vocabulary names a container
        (`grounding.noun_kind`); the shipped classifier is fit on first use."""
        if self._nouns is None:
            self._nouns = default_noun_kinds()
        return self._nouns

    def parse(self, text: str) -> SlotBelief:
        """Read one sentence. A sentence with no word the tokenizer keeps is refused."""
        return self.parse_batch([text])[0]

    def parse_batch(self, texts: Sequence[str]) -> list[SlotBelief]:
        for text in texts:
            check_sentence(text)
        typed = list(texts)
        read = [self.speller.correct(t) for t in typed]
        texts = [fixed for fixed, _ in read]
        states, mask = minilm_token_states(texts, ENCODER_LAYER)
        with torch.no_grad():
            logits, alpha = self.net(torch.from_numpy(states), torch.from_numpy(mask))
        probs = [torch.softmax(lg, dim=-1).numpy() for lg in logits]
        tokens = sentence_tokens(texts)
        attended = [
            {
                k: attended_word(
                    tokens[i], alpha[i, j].numpy(), ARTICLES if k == "kind" else frozenset()
                )
                for j, k in enumerate(SLOTS)
            }
            for i in range(len(texts))
        ]
        nouns = self._unknown_nouns([w["kind"] for w in attended])
        out = []
        for i, (text, words) in enumerate(zip(texts, attended, strict=True)):
            p = {
                k: {v: float(probs[j][i, n]) for n, v in enumerate(SLOT_VALUES[k])}
                for j, k in enumerate(SLOTS)
            }
            seen_color = self._unknown_color(text)
            name, values = seen_color if seen_color else (None, ())
            if name is not None:
                p["color"] = {v: float(v in values) / len(values) for v in SLOT_VALUES["color"]}
                words["color"] = name
            readings = self._unknown_features(text, name)
            for r in readings:
                p[r.slot] = {v: float(v == r.value) for v in SLOT_VALUES[r.slot]}
                words[r.slot] = r.word
            noun = nouns.get(words["kind"])  # None: a word the parser knows
            if noun is not None and noun.thing:  # "the candle"
                p["kind"] = {v: float(v == "other") for v in SLOT_VALUES["kind"]}
            if noun is not None and name is None and words["color"] == words["kind"]:
                # the colour slot read the unseen noun itself ("grab the stein": red 0.61);
                # a noun is not its own colour, so the guess says no colour
                p["color"] = {v: float(v == "none") for v in SLOT_VALUES["color"]}
            belief = SlotBelief(typed[i], p, words, name, values, tuple(readings), noun is not None)
            out.append(
                replace(
                    belief,
                    kind_word_container=None if noun is None else noun.container,
                    corrections=read[i][1],
                    rank=rank_said(text),
                )
            )
        return out

    def _unknown_nouns(self, kind_words: Sequence[str]) -> dict[str, NounReading]:
        """Kind words outside the vocabulary, as the noun classifier reads them."""
        if not self.vocabulary:  # a grounder without its word list knows no word unseen
            return {}
        unknown = [w for w in dict.fromkeys(kind_words) if w not in self.vocabulary]
        return {r.word: r for r in self.nouns.read(unknown)} if unknown else {}

    def _unknown_features(self, text: str, color_name: str | None) -> list[LexiconReading]:
        """Size and shape said by words outside the vocabulary (not the colour name), the
        nearest known word's value; the first reading of a slot counts."""
        if not self.vocabulary:
            return []
        skip = set(color_name.split()) if color_name else set()
        unknown = [
            w
            for w in dict.fromkeys(tokenize(text, max_words=10**6))
            if w not in self.vocabulary and w not in skip
        ]
        readings: dict[str, LexiconReading] = {}
        for r in self.lexicon.read(unknown):
            readings.setdefault(r.slot, r)
        return list(readings.values())

    def _unknown_color(self, text: str) -> tuple[str, tuple[str, ...]] | None:
        """The first colour name (one or two words) in `text` that has a word the parser
        never saw, with the tabletop colours it looks like."""
        if not self.vocabulary:
            return None
        words = tokenize(text, max_words=10**6)
        for j, word in enumerate(words):
            if word in self.vocabulary:
                continue
            for name in (" ".join(words[j - 1 : j + 1]), " ".join(words[j : j + 2]), word):
                values = tabletop_colors(name) if name else None
                if values is not None:
                    return name, values
        return None


def save_grounder(
    net: ParserEnsemble, path: str | Path, info: Mapping[str, Any], vocabulary: frozenset[str]
) -> None:
    """Write the parsers' weights with a header that rebuilds them (atomic)."""
    meta = {
        "vocabulary": json.dumps(sorted(vocabulary)),
        "grounder_version": str(GROUNDER_VERSION),
        "hidden": str(net.hidden),
        "members": str(len(net.members)),
        "context": CONTEXT_BIGRU if net.context else CONTEXT_NONE,
        "slots": json.dumps({k: list(v) for k, v in SLOT_VALUES.items()}),
        "info": json.dumps(dict(info)),
    }
    save_weights(path, net, meta)


_LOADED: dict[tuple[str, int], Grounder] = {}


def load_grounder(path: str | Path | None = None) -> Grounder:
    """The grounder at `path` (the shipped one when None); cached per file."""
    p = Path(path) if path is not None else SHIPPED_GROUNDER
    stat = p.stat() if p.is_file() else None
    key = (str(p.resolve()), stat.st_mtime_ns if stat else 0)
    if key in _LOADED:
        return _LOADED[key]
    meta = read_meta(p, "grounder")
    if meta.get("grounder_version") != str(GROUNDER_VERSION):
        raise CheckpointError(
            f"{p} holds grounder version {meta.get('grounder_version')!r}; this "
            f"langpolicy reads version {GROUNDER_VERSION}"
        )
    slots = json.loads(meta.get("slots", "{}"))
    if slots != {k: list(v) for k, v in SLOT_VALUES.items()}:
        raise CheckpointError(f"{p} was trained for other slot values: {slots}")
    context = meta.get("context", CONTEXT_NONE)  # files written before it have none
    if context not in (CONTEXT_NONE, CONTEXT_BIGRU):
        raise CheckpointError(
            f"{p} has context {context!r}; valid: {CONTEXT_NONE!r}, {CONTEXT_BIGRU!r}"
        )
    with torch.random.fork_rng(devices=[]):  # initial weights the file replaces
        net = ParserEnsemble(
            int(meta.get("members", "1")), int(meta["hidden"]), context == CONTEXT_BIGRU
        )
    load_weights(net, p, "grounder")
    vocabulary = frozenset(json.loads(meta.get("vocabulary", "[]")))
    grounder = Grounder(net, json.loads(meta.get("info", "{}")), vocabulary)
    _LOADED.clear()
    _LOADED[key] = grounder
    return grounder
