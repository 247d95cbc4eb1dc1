"""`langpolicy reproduce tableN`: the table, its seeds, the results folder, the given data
and detector reach `reproduce_table`; flags that do not apply are refused."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from langpolicy.cli import build_parser, main
from langpolicy.reproduce import tables


def test_the_cli_takes_a_table_seeds_and_a_results_directory(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = build_parser().parse_args(["reproduce", "table2", "--scale", "paper", "--out", "d"])
    assert (args.table, args.seeds, args.results) == ("table2", None, "docs/results")
    seen: dict[str, Any] = {}
    monkeypatch.setattr(tables, "reproduce_table", lambda *a, **kw: seen.update(a=a, kw=kw))
    argv = ["reproduce", "table1", "--scale", "small", "--out", str(tmp_path / "o")]
    assert main([*argv, "--results", str(tmp_path / "r")]) == 0
    assert seen["a"] == ("table1", str(tmp_path / "o"), "small")
    assert "seeds" not in seen["kw"] and seen["kw"]["results_dir"] == str(tmp_path / "r")
    assert main([*argv, "--seeds", "0-1,5"]) == 0 and seen["kw"]["seeds"] == [0, 1, 5]
    with pytest.raises(SystemExit):
        main([*argv, "--seeds", "-1"])
    assert "training seeds from 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # no wall-clock budget any more
        main([*argv, "--budget-minutes", "90"])
    assert "unrecognized arguments: --budget-minutes" in capsys.readouterr().err
    assert main(["reproduce", "--scale", "small", "--out", "o", "--seeds", "0"]) == 2
    assert "--seeds applies to table1|table2|table3" in capsys.readouterr().err
    assert main([*argv, "--data", "tr", "va", "--detector", "d.safetensors"]) == 0
    assert seen["kw"]["data"] == ["tr", "va"] and seen["kw"]["detector"] == "d.safetensors"
    assert main(["reproduce", "--scale", "small", "--out", "o", "--detector", "d"]) == 2
    assert "--detector applies to table1|table2|table3" in capsys.readouterr().err
