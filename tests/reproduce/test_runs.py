"""reproduce/runs.py: a run in use elsewhere is waited for, without a clock; a run's
payload has no wall-clock budget and older runs are not reused."""

from __future__ import annotations

from pathlib import Path

from langpolicy.reproduce import runs


def test_a_run_in_use_by_another_process_is_waited_for(tmp_path: Path) -> None:
    """Single-threaded and clock-free: the other holder lets go when it is told that we wait
    (the log line comes before the blocking call), and the lock is ours inside the block."""
    import fcntl

    run = tmp_path / "runs" / "abc"
    run.mkdir(parents=True)
    said: list[str] = []

    def held() -> bool:
        """Whether anyone holds the run's lock (probed through a file of our own)."""
        with open(run / ".lock", "a") as probe:
            try:
                fcntl.flock(probe, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            fcntl.flock(probe, fcntl.LOCK_UN)
            return False

    with open(run / ".lock", "a") as other:  # another process's open file holds the run
        fcntl.flock(other, fcntl.LOCK_EX)

        def log(line: str) -> None:
            said.append(line)
            assert held()  # still the other's when we are told to wait
            fcntl.flock(other, fcntl.LOCK_UN)  # the other finishes

        with runs.run_lock(run, log):
            assert said == ["  run abc is busy in another process; waiting for it"]
            assert held()  # ours now
        assert not held()  # released on leaving the block
    with runs.run_lock(run, said.append):  # a free run is taken without a word
        assert held()
    assert len(said) == 1 and not held()


def test_a_run_has_no_wall_clock_budget_and_old_runs_are_not_reused() -> None:
    """Version 2 of a run's payload: the steps are the whole budget. A version-1 key (the
    same config under a 12-minute budget, langpolicy 19b207f) no longer matches."""
    from langpolicy.reproduce.scale import SHIPPED_RECIPE

    spec = runs.TrainSpec(SHIPPED_RECIPE, 12000)
    payload = spec.payload("abc")
    assert payload["version"] == 2 and "budget_minutes" not in payload
    assert payload["train"]["budget_minutes"] == 0.0 and payload["train"]["seed"] == 0
    assert spec.key("abc") != "a86ca817143ecacc"  # that config's version-1 key
