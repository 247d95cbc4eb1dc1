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
    FIXTURE.write_text(json.dumps(values, indent=0, sort_keys=True) + "\n")
    print(f"{FIXTURE}: {len(values)} arrays, {sum(map(len, values.values()))} numbers")


if __name__ == "__main__":
    main()
