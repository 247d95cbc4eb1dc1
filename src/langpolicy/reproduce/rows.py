"""The rows of Tables 1-3: which variant each trains, on how much data, evaluated how."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Final

from langpolicy.errors import InvalidInputError, unknown
from langpolicy.policy.config import PolicyConfig
from langpolicy.reproduce.paper import PAPER_EPISODES, PAPER_LABELS
from langpolicy.reproduce.scale import CONDITIONS


@dataclass(frozen=True)
class EvalSpec:
    """How a row is evaluated: mode ("cl" / "gt"), test condition, perception."""

    mode: str = "cl"
    condition: str = "normal"
    perception: str = "detector"

    @property
    def name(self) -> str:
        return f"{self.mode}-{self.condition}-{self.perception}"


@dataclass(frozen=True)
class Row:
    """One table row. Rows that train the same thing share one cached training run."""

    key: str
    label: str
    variant: str = "ours"
    policy: tuple[tuple[str, Any], ...] = ()
    """Further PolicyConfig changes, e.g. (("encoder", "trainable"),)."""
    samples: int | None = None
    """The paper's training-set size for this row (Table 2's dataset rows); None: all."""
    evaluation: EvalSpec = EvalSpec()
    paper: bool = True
    """False: a row beyond the paper (no figures to compare with)."""
    shipped: bool = False
    """True: nothing is trained; the shipped policy file (langpolicy.shipped.SHIPPED_POLICY)
    is evaluated like the other rows, as one model (no training seeds)."""

    def policy_config(self, base: PolicyConfig) -> PolicyConfig:
        return replace(base, variant=self.variant, **dict(self.policy))

    def episodes(self, total: int) -> int | None:
        """The first N of the `total` training episodes this row trains on: the paper's
        share of its 20,000 (exact at 20,000 episodes); None: all."""
        if self.samples is None:
            return None
        return max(1, round(total * self.samples / (2 * PAPER_EPISODES)))


@dataclass(frozen=True)
class TableSpec:
    name: str
    title: str
    columns: tuple[str, ...]
    rows: tuple[Row, ...]

    @property
    def paper_label(self) -> str:
        return PAPER_LABELS[self.name]


_GT = EvalSpec(mode="gt")
TASK_COLUMNS: Final[tuple[str, ...]] = ("Pick", "Pour", "Seq", "Dtc", "PIn", "MAE")
FEATURE_COLUMNS: Final[tuple[str, ...]] = ("None", "C", "S", "F", "C+S", "C+F", "S+F", "C+S+F")
DATA_SIZES: Final[tuple[int, ...]] = (2_500, 5_000, 10_000, 20_000, 30_000)

TABLE1 = TableSpec(
    "table1",
    "Baselines: Full RNN and PayAttention! against ours, in GT and closed-loop (CL) mode",
    TASK_COLUMNS,
    (
        Row("full-rnn-gt", "Full RNN (GT)", "full-rnn", evaluation=_GT),
        Row("full-rnn-cl", "Full RNN (CL)", "full-rnn"),
        Row("pay-attention-gt", "PayAttention! (GT)", "pay-attention", evaluation=_GT),
        Row("pay-attention-cl", "PayAttention! (CL)", "pay-attention"),
        Row("ours-gt", "Ours (GT)", evaluation=_GT, paper=False),
        Row("ours-cl", "Ours (CL)"),
        Row("shipped-gt", "Ours, shipped policy (GT)", evaluation=_GT, paper=False, shipped=True),
        Row("shipped-cl", "Ours, shipped policy (CL)", paper=False, shipped=True),
    ),
)
TABLE2 = TableSpec(
    "table2",
    "Ablations: auxiliary losses, model structure, dataset size (closed loop)",
    ("Pick", "Pour", "Seq", "Dtc", "PIn", "QDif", "MAE", "Dst", *FEATURE_COLUMNS),
    (
        Row("loss-trajectory-only", "Loss: Trj only", "loss-trajectory-only"),
        Row("loss-no-attention", "Loss: dphi, phi, W, Trj (no Att)", "loss-no-attention"),
        Row("loss-attention-trajectory", "Loss: Att + Trj", "loss-attention-trajectory"),
        Row("ff-attention", "FF attention", "ff-attention"),
        Row("rnn-controller", "RNN controller", "rnn-controller"),
        Row("ff-step", "FF step prediction", "ff-step"),
        *(Row(f"data-{n}", f"Dataset size {n:,}", samples=n) for n in DATA_SIZES),
        Row("ours", "Our model"),
        Row(
            "ours-trainable-words",
            "Ours, trained word table (beyond the paper)",
            policy=(("encoder", "trainable"),),
            paper=False,
        ),
        Row(
            "ours-oracle",
            "Ours, oracle perception (beyond the paper)",
            evaluation=EvalSpec(perception="oracle"),
            paper=False,
        ),
    ),
)
TABLE3 = TableSpec(
    "table3",
    "Generalization: held-out lighting and held-out words beside the normal condition",
    TASK_COLUMNS,
    (
        Row("normal", "Our model (normal)"),
        Row("illumination", "Illumination", evaluation=EvalSpec(condition="illumination")),
        Row(
            "heldout_words",
            "Language (held-out words)",
            evaluation=EvalSpec(condition="heldout_words"),
        ),
        *(
            Row(
                f"shipped-{c}",
                f"Ours, shipped policy ({label})",
                evaluation=EvalSpec(condition=c),
                paper=False,
                shipped=True,
            )
            for c, label in (
                ("normal", "normal"),
                ("illumination", "illumination"),
                ("heldout_words", "held-out words"),
            )
        ),
    ),
)
TABLES: Final[dict[str, TableSpec]] = {t.name: t for t in (TABLE1, TABLE2, TABLE3)}


def table_spec(name: str) -> TableSpec:
    if name not in TABLES:
        raise unknown("table", name, TABLES)
    return TABLES[name]


def check_tables(tables: dict[str, TableSpec] = TABLES) -> None:
    """Every row's variant, condition and perception exist, and shipped rows train nothing
    (run by the tests)."""
    from langpolicy.policy.variants import VARIANTS

    for table in tables.values():
        keys = [r.key for r in table.rows]
        if len(set(keys)) != len(keys):
            raise InvalidInputError(f"{table.name} has duplicate row keys: {keys}")
        for r in table.rows:
            if r.shipped and (r.variant != "ours" or r.policy or r.samples is not None):
                raise InvalidInputError(f"{table.name} row {r.key}: a shipped row trains nothing")
            if r.variant not in VARIANTS:
                raise unknown("variant", r.variant, VARIANTS)
            if r.evaluation.condition not in CONDITIONS:
                raise unknown("condition", r.evaluation.condition, CONDITIONS)
            if r.evaluation.perception not in ("detector", "oracle"):
                raise unknown("perception", r.evaluation.perception, ("detector", "oracle"))
