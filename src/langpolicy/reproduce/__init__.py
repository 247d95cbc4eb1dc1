"""`langpolicy reproduce`: the whole pipeline (data, detector, policy, evaluation) and the table.

Every stage is resumable and skipped when already complete, so a killed run is continued by
running the same command again. DIR holds:

* ``reproduce.json``: the scale the directory was made with (another scale is refused);
* ``data/train``, ``data/val``: the expert demonstrations (seeds from 0 and from 900000);
* ``detector/``: its rendered images, checkpoints (``best.safetensors``) and logs;
* ``policy/``: the policy's checkpoints (``best.safetensors``: lowest validation loss);
* ``eval/<condition>/``: ``metrics.json`` and ``episodes.jsonl`` per test condition;
* ``table.md``, ``table.json``: the paper's Table 1, one row per condition.

``langpolicy reproduce table1|table2|table3`` (langpolicy.reproduce.tables) shares DIR's data
and detector and adds ``runs/<hash>/``: one training run per distinct row config (its hash
covers the config, the budget and the data), with ``eval/<mode>-<condition>-<perception>/``
beside it; the tables go to docs/results/tableN.{md,json,png}.
"""

from langpolicy.reproduce.pipeline import (
    TABLE_COLUMNS,
    ReproduceResult,
    format_table,
    reproduce,
    table_row,
)
from langpolicy.reproduce.rows import TABLES
from langpolicy.reproduce.scale import (
    CONDITIONS,
    EVAL_SEED,
    PAPER,
    REPRODUCE_VERSION,
    SCALES,
    SMALL,
    TRAIN_SEED,
    VAL_SEED,
    ReproduceError,
    ReproduceScale,
    check_scale,
)

__all__ = [
    "CONDITIONS",
    "EVAL_SEED",
    "PAPER",
    "REPRODUCE_VERSION",
    "SCALES",
    "SMALL",
    "TABLES",
    "TABLE_COLUMNS",
    "TRAIN_SEED",
    "VAL_SEED",
    "ReproduceError",
    "ReproduceResult",
    "ReproduceScale",
    "check_scale",
    "format_table",
    "reproduce",
    "table_row",
]
