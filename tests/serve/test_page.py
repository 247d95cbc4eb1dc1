"""The page in a real browser: `langpolicy serve` on 127.0.0.1, driven by headless Chromium.

It proves that a typed sentence runs an episode whose film streams before the outcome,
that the outcome names the attended object and the video plays, that a second page waits
in the queue while the only worker is busy, that a sentence which fits nothing gets the
question and clicking a choice answers it, that bad input and a sentence sent during an
episode get their message while the server keeps serving, and that the pages request
nothing from anywhere but the local server.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--autoplay-policy=no-user-gesture-required",
]  # fmt: skip
SEED = 1000005
"""cup-green, cup-red and four bowls, one of them large and yellow (`langpolicy scene`)."""
START_S = 600
EPISODE_S = 300


def _needs(what: str, ok: bool) -> None:
    """CI installs what the test needs (scripts/setup.sh): there a missing part fails."""
    if ok:
        return
    if os.environ.get("CI"):
        pytest.fail(f"{what} is missing; scripts/setup.sh installs it in CI")
    pytest.skip(f"{what} is not installed here (scripts/setup.sh installs it)")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """`langpolicy serve --workers 1` at a free local port; its URL."""
    try:
        import gradio  # noqa: F401
        import playwright  # noqa: F401

        have = True
    except ImportError:
        have = False
    _needs("gradio and playwright (`pip install -e '.[dev,serve]'`)", have)
    _needs(f"Chromium ({CHROMIUM})", Path(CHROMIUM).is_file())
    port = _free_port()
    log = tmp_path_factory.mktemp("serve") / "server.log"
    cmd = [sys.executable, "-m", "langpolicy.cli", "serve", "--port", str(port), "--workers", "1"]
    with log.open("w") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}/"
    try:
        deadline = time.monotonic() + START_S
        while True:
            assert proc.poll() is None, f"the server exited: {log.read_text()}"
            try:
                urllib.request.urlopen(url, timeout=2).close()
                break
            except OSError:
                assert time.monotonic() < deadline, f"no page after {START_S} s: {log.read_text()}"
                time.sleep(1)
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()


@pytest.fixture(scope="module")
def browser(server: str) -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS, headless=True)
        yield b
        b.close()


class Page:
    """One tab, with every request it makes recorded."""

    def __init__(self, browser: Any, url: str, wait_for_scene: bool = True) -> None:
        self.requests: list[str] = []
        self.tab = browser.new_page(viewport={"width": 1400, "height": 1000})
        self.tab.on("request", lambda r: self.requests.append(r.url))
        self.tab.goto(url)
        self.tab.wait_for_selector("#pick textarea", timeout=60_000)
        if wait_for_scene:  # the first view (page load) has come through the queue
            self.tab.wait_for_selector("#scene img", timeout=EPISODE_S * 1000)

    def text(self, selector: str) -> str:
        return str(self.tab.locator(selector).inner_text())

    def record_order(self) -> None:
        """Record, in the page, the order in which a film frame and the outcome ("pick: ...";
        gradio shows its own timer there while it waits) first show. The outcome is looked
        at first, so that both arriving in one update count as the outcome first: the order
        is the page's own, not the test's sampling."""
        self.tab.evaluate(
            "() => { window.__order = []; const seen = (k) => window.__order.includes(k);"
            " new MutationObserver(() => {"
            " const o = document.querySelector('#outcome');"
            " const add = (k) => window.__order.push(k);"
            " if (!seen('outcome') && o && o.innerText.includes('pick:')) add('outcome');"
            " if (!seen('film') && document.querySelector('#film img')) add('film');"
            " }).observe(document.body, {subtree: true, childList: true, characterData: true}); }"
        )

    def order(self) -> list[str]:
        return list(self.tab.evaluate("() => window.__order"))

    def send(self, pick: str, pour: str = "", seed: object = SEED) -> None:
        self.tab.locator("#seed input").fill(str(seed))
        self.tab.locator("#pick textarea").fill(pick)
        self.tab.locator("#pour textarea").fill(pour)
        self.tab.click("#run")

    def wait_text(self, selector: str, text: str, timeout_s: float = 60) -> None:
        self.tab.wait_for_function(
            "([s, t]) => { const e = document.querySelector(s); "
            "return e !== null && e.innerText.includes(t); }",
            arg=[selector, text],
            timeout=timeout_s * 1000,
        )

    def use_oracle(self) -> None:
        self.tab.get_by_text("advanced").click()
        self.tab.locator("#perception").get_by_text("oracle").click()

    def assert_only_local(self, url: str) -> None:
        origin = url.rstrip("/")
        elsewhere = [r for r in self.requests if not r.startswith((origin, "data:", "blob:"))]
        assert self.requests and not elsewhere, elsewhere


def test_a_sentence_runs_the_robot_the_film_streams_and_the_video_plays(
    browser: Any, server: str, tmp_path: Path
) -> None:
    """One full episode (the server has one worker); a second page waits in the queue."""
    page = Page(browser, server)
    # the second page is loaded before the episode starts, so that its request, not its
    # page load, is what races the episode
    waiting = Page(browser, server, wait_for_scene=True)
    page.use_oracle()  # the page's own path; the oracle spares the test the detector's time
    page.record_order()
    page.send("pick up the red cup", "pour everything into the yellow bowl")
    page.wait_text("#status", "Picking up the red cup.", EPISODE_S)
    page.tab.wait_for_selector("#film img", timeout=EPISODE_S * 1000)
    page.tab.screenshot(path=str(tmp_path / "streaming.png"), full_page=True)

    page.tab.click("#run")  # the same sentence again while the episode runs
    page.wait_text("#status", "still running")
    waiting.send("grab the blue cup")  # the worker is busy
    waiting.wait_text("body", "queue: ")  # gradio's "queue: 1/2 |", on the waiting page

    page.wait_text("#outcome", "pour", EPISODE_S)
    assert page.order() == ["film", "outcome"]  # a film frame came before the outcome
    outcome = page.text("#outcome")
    assert "pick: attended to cup-red" in outcome
    assert "into bowl-large-square-yellow" in outcome
    page.tab.wait_for_selector("#video video", timeout=30_000)
    state = page.tab.evaluate(
        """async () => { const v = document.querySelector('#video video');
        v.muted = true; await v.play(); const t0 = v.currentTime;
        await new Promise(r => setTimeout(r, 1500));
        return [v.readyState, v.duration, t0, v.currentTime]; }"""
    )
    ready, duration, t0, t1 = state
    assert ready >= 2 and duration > 1 and t1 > t0, state
    assert "pick up the red cup" in page.text("#history")
    page.tab.screenshot(path=str(tmp_path / "outcome.png"), full_page=True)
    page.assert_only_local(server)
    waiting.wait_text("#pick-question", "I see no blue cup", EPISODE_S)  # served after
    waiting.assert_only_local(server)


def test_a_sentence_that_fits_nothing_gets_a_question_and_a_choice_answers_it(
    browser: Any, server: str, tmp_path: Path
) -> None:
    page = Page(browser, server)
    page.use_oracle()
    page.send("grab the blue cup")  # no pour: the pick is grounded alone
    page.wait_text("#pick-question", "I see no blue cup", EPISODE_S)
    question = page.text("#pick-question")
    assert "the red cup (cup-red)" in question and "the green cup (cup-green)" in question
    assert "Nothing moved" in page.text("#status")
    page.tab.screenshot(path=str(tmp_path / "question.png"), full_page=True)

    page.tab.locator("#pick-question").get_by_text("the red cup (cup-red)").click()
    page.wait_text("#status", "Picking up the red cup.", EPISODE_S)
    assert page.tab.locator("#pick textarea").input_value() == "grab the red cup"
    assert "Now say where to pour" in page.text("#status")
    page.assert_only_local(server)


BAD_INPUT = [
    (SEED, "", "the pick sentence is empty"),
    (SEED, "a" * 10_000, "has 10,000 characters"),
    (SEED, "pick up the 赤い cup", "characters the robot cannot read"),
    (-1, "pick up the red cup", "seed must be an integer in [0, 4294967295], got -1"),
    (10**12, "pick up the red cup", "got 1000000000000"),
]
"""Seed box, sentence, and the message the page must show; each differs from the last."""


def test_bad_input_gets_its_message_and_the_server_keeps_serving(browser: Any, server: str) -> None:
    page = Page(browser, server)
    for seed, pick, message in BAD_INPUT:
        page.send(pick, seed=seed)
        page.wait_text("#status", message)
        assert "Not sent" in page.text("#status")
    page.send("grab the green cup")  # the same page, then a good sentence: still served
    page.wait_text("#status", "Picking up the green cup.", EPISODE_S)
    page.assert_only_local(server)
