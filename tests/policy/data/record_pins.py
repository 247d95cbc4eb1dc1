"""Rewrite pinned_actions.json, the golden master of test_pinned_actions.py.

Run it only to change the pin on purpose (a change of behaviour that is meant), from the
repository root: `PYTHONPATH=src python -m tests.policy.data.record_pins`.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from tests.policy.pinned import pinned

FIXTURE = Path(__file__).with_name("pinned_actions.json")


def main() -> None:
    torch.set_num_threads(1)  # as the test runs it: one order of the sums
    values = pinned()
    rows = [f"{json.dumps(k)}: {json.dumps(v)}" for k, v in sorted(values.items())]
    FIXTURE.write_text("{\n" + ",\n".join(rows) + "\n}\n")  # one array a line
    print(f"{FIXTURE}: {len(values)} arrays, {sum(map(len, values.values()))} numbers")


if __name__ == "__main__":
    main()
