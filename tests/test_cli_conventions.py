"""What every `langpolicy` command shares: `--version`; each option's default in its help;
one --workers default; --no-progress wherever a bar is drawn; -q / -v setting the log level
of the status lines; an OSError on an output path is one line and exit status 2; `run`
says what it is doing on stderr and draws a bar over the control steps."""

from __future__ import annotations

import argparse
import logging
from collections.abc import Iterator
from pathlib import Path

import pytest

from langpolicy import __version__
from langpolicy.cli import build_parser, main
from langpolicy.cli_args import DEFAULT_WORKERS, DefaultsHelpFormatter
from langpolicy.policy.checkpoint import save_policy
from policy.conftest import make_policy

BAR_COMMANDS = (
    ["run", "x", "--seed", "1", "--out", "o"],
    ["demo"],
    ["evaluate", "--out", "o"],
    ["generate", "--out", "o", "--episodes", "1"],
    ["policy", "train", "--data", "d", "--out", "o"],
    ["grounder", "train", "--out", "o"],
    ["detector", "images", "--out", "o"],
    ["detector", "train", "--out", "o"],
    ["detector", "label", "--data", "d"],
    ["dataset", "export", "d", "--format", "lerobot", "--out", "o"],
)
"""Commands that draw a progress bar."""


def _parsers(
    parser: argparse.ArgumentParser, path: str = "langpolicy"
) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, f"{path} {name}")


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.strip() == f"langpolicy {__version__}"


def test_every_option_with_a_default_shows_it_in_help() -> None:
    checked, parsers = 0, list(_parsers(build_parser()))
    assert len(parsers) > 15  # the walk reached the subcommands' subcommands
    for path, parser in parsers:
        text = parser.format_help()
        for a in parser._actions:
            if a.default in (None, False, argparse.SUPPRESS) or a.required or not a.option_strings:
                continue
            help_line = DefaultsHelpFormatter(path)._get_help_string(a) or ""
            assert "default" in help_line, f"{path} {a.option_strings}: {help_line!r}"
            if "%(default)" in help_line:
                assert f"(default: {a.default})" in " ".join(text.split()), (path, a.dest)
            checked += 1
    assert checked > 20


def test_a_flag_that_is_off_shows_no_default() -> None:
    p = argparse.ArgumentParser()
    flag = p.add_argument("--x", action="store_true", help="a flag")
    number = p.add_argument("--n", default=3, help="a number")
    f = DefaultsHelpFormatter("p")
    assert f._get_help_string(flag) == "a flag"
    assert f._get_help_string(number) == "a number (default: %(default)s)"


def test_workers_has_one_default_everywhere() -> None:
    defaults = {
        path: a.default
        for path, parser in _parsers(build_parser())
        for a in parser._actions
        if "--workers" in a.option_strings
    }
    assert {"langpolicy generate", "langpolicy evaluate"} <= set(defaults)
    assert set(defaults.values()) == {DEFAULT_WORKERS}, defaults


@pytest.mark.parametrize("argv", BAR_COMMANDS, ids=lambda a: " ".join(a[:2]))
def test_no_progress_is_accepted_wherever_a_bar_is_drawn(argv: list[str]) -> None:
    assert build_parser().parse_args([*argv, "--no-progress"]).no_progress is True
    assert build_parser().parse_args(argv).no_progress is False


def test_quiet_and_verbose_set_the_log_level(capsys: pytest.CaptureFixture[str]) -> None:
    log = logging.getLogger("langpolicy")
    for flags, level in (([], logging.INFO), (["-q"], logging.WARNING), (["-v"], logging.DEBUG)):
        assert main([*flags, "scene", "--seed", "3"]) == 0
        assert log.getEffectiveLevel() == level, flags
        log.info("a status line")
        err = capsys.readouterr().err
        assert ("... a status line" in err) == (level <= logging.INFO), flags
    assert len([h for h in log.handlers if getattr(h, "langpolicy_cli", False)]) == 1


def test_an_output_path_under_a_file_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "file").write_text("x")
    bad = tmp_path / "file" / "sub" / "s.png"
    assert main(["scene", "--seed", "3", "--image", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("langpolicy scene: error: ")
    assert str(tmp_path / "file") in err[0] and "Traceback" not in err[0]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("model") / "tiny.safetensors"
    save_policy(make_policy(), path, {"max_pick_steps": 4, "max_pour_steps": 4})
    return path


def _run(tiny: Path, out: Path, *flags: str) -> list[str]:
    argv = ["run", "grab the green mug", "--then", "pour a bit into the big yellow bowl"]
    argv += ["--seed", "1000005", "--out", str(out), "--model", str(tiny)]
    return [*argv, "--perception", "oracle", "--no-video", "--force", *flags]


def test_run_says_what_it_does_and_draws_a_step_bar(
    tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_run(tiny, tmp_path / "a")) == 0
    err = capsys.readouterr().err
    for stage in ("loading the policy", "grounding the sentences", "running the episode"):
        assert f"... {stage}" in err, err
    assert "steps:" in err and "/8" in err  # tqdm over both sub-tasks' step limits (4 + 4)
    assert main(["-q", *_run(tiny, tmp_path / "b")]) == 0  # -q: no status, no bar
    assert capsys.readouterr().err == ""
    assert main(_run(tiny, tmp_path / "c", "--no-progress")) == 0
    err = capsys.readouterr().err
    assert "steps:" not in err and "... running the episode" in err
