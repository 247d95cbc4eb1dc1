"""The page's layout and its wiring to ServeApp: gradio components, events, the queue.

Everything the page loads comes from the server itself: system fonts (no font or script
from elsewhere), no analytics, no share link.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, Final

import gradio as gr

from langpolicy.evaluate.command import CLEAR_ATTENTION
from langpolicy.serve.app import PERCEPTION_CHOICES, ServeApp, Update, history_markdown

DEFAULT_SEED: Final[int] = 1000005
EXAMPLES: Final[list[list[str]]] = [
    ["pick up the red cup", "pour everything into the large bowl"],
    ["grab the green cup", "pour a little into the small round pink bowl"],
    ["lift the cup on the left", "empty it into the yellow bowl"],
    ["pick up the blue cup", "pour some into the red bowl"],
]
SYSTEM_FONTS: Final[list[str]] = ["ui-sans-serif", "system-ui", "sans-serif"]
SYSTEM_MONO: Final[list[str]] = ["ui-monospace", "monospace"]
INTRO: Final[str] = (
    "## langpolicy: tell the robot what to do\n"
    "Pick a scene, say which cup to pick up and where to pour, and press **run**. The robot "
    "says what it understood before it moves, and asks when a sentence fits no object or "
    "several."
)


def theme() -> gr.themes.Base:
    """gradio's default look with the system's fonts: nothing fetched from elsewhere."""
    return gr.themes.Default(font=SYSTEM_FONTS, font_mono=SYSTEM_MONO)


def build_page(app: ServeApp, workers: int) -> gr.Blocks:
    """The page; at most `workers` episodes (or scene views) run at once, the rest wait in
    the queue, which shows each waiting page its place."""
    with gr.Blocks(title="langpolicy", analytics_enabled=False, delete_cache=(600, 3600)) as page:
        gr.Markdown(INTRO)
        ticket = gr.State(None)
        history = gr.State([])
        with gr.Row():
            with gr.Column(scale=1, min_width=320):
                seed = gr.Number(label="seed", value=DEFAULT_SEED, precision=0, elem_id="seed")
                with gr.Row():
                    show = gr.Button("show scene", elem_id="show")
                    new = gr.Button("new scene", elem_id="new")
                pick = gr.Textbox(
                    label="pick sentence", placeholder="pick up the red cup", elem_id="pick"
                )
                pour = gr.Textbox(
                    label="pour sentence (leave empty to be asked after the pick)",
                    placeholder="pour some into the large bowl",
                    elem_id="pour",
                )
                run = gr.Button("run", variant="primary", elem_id="run")
                gr.Examples(EXAMPLES, inputs=[pick, pour], label="example sentences")
                with gr.Accordion("advanced", open=False):
                    perception = gr.Radio(
                        list(PERCEPTION_CHOICES), value="detector", label="perception",
                        info="candidates from the detector, or the simulator's ground truth",
                        elem_id="perception",
                    )  # fmt: skip
                    threshold = gr.Slider(
                        0.05, 1.0, value=CLEAR_ATTENTION, step=0.05, label="attention threshold",
                        info="below it, the attention is reported as spread over several objects",
                        elem_id="threshold",
                    )  # fmt: skip
            with gr.Column(scale=2):
                status = gr.Markdown("Press **run** to send the sentences.", elem_id="status")
                pick_q = gr.Radio(visible=False, elem_id="pick-question")
                pour_q = gr.Radio(visible=False, elem_id="pour-question")
                with gr.Row():
                    scene = gr.Image(label="camera and perception", interactive=False,
                                     format="jpeg", elem_id="scene")  # fmt: skip
                    film = gr.Image(label="film: attention and planned path", interactive=False,
                                    format="jpeg", elem_id="film")  # fmt: skip
                seen = gr.Markdown(elem_id="seen")
        outcome = gr.Markdown(label="outcome", elem_id="outcome")
        with gr.Row():
            video = gr.Video(label="episode.mp4", interactive=False, elem_id="video")
            attention = gr.Image(label="attention", type="filepath", interactive=False)
            trajectories = gr.Image(label="trajectories", type="filepath", interactive=False)
        files = gr.File(label="downloads", file_count="multiple", interactive=False)
        with gr.Accordion("this page's commands", open=True):
            history_md = gr.Markdown(history_markdown([]), elem_id="history")
        comps: dict[str, Any] = {
            "scene": scene, "film": film, "status": status, "pick_q": pick_q, "pour_q": pour_q,
            "outcome": outcome, "video": video, "attention": attention,
            "trajectories": trajectories, "files": files, "history": history,
            "history_md": history_md, "seed": seed, "seen": seen,
        }  # fmt: skip
        view = list(comps.values())
        queued: dict[str, Any] = {"concurrency_limit": workers, "concurrency_id": "episode"}

        def apply(update: Update) -> dict[Any, Any]:
            return {comps[k]: gr.update(**v) if k.endswith("_q") else v for k, v in update.items()}

        def on_scene(s: float | None, p: str) -> Iterator[dict[Any, Any]]:
            for u in app.scene(s, p):
                yield apply(u)

        def on_new(p: str) -> Iterator[dict[Any, Any]]:
            s = app.random_seed()
            yield {seed: s}
            yield from on_scene(s, p)

        def on_admit(
            s: float | None, pk: str, pr: str, p: str, t: float, request: gr.Request
        ) -> dict[Any, Any]:
            admitted, message = app.admit(str(request.session_hash), s, pk, pr, p, t)
            return {ticket: admitted, status: message}

        def on_run(t: Any, h: list[list[str]]) -> Iterator[dict[Any, Any]]:
            if t is None:  # not admitted: its message is on the page already
                yield {status: gr.skip()}
                return
            for u in app.stream(t, h):
                yield apply(u)

        def on_episode(
            s: float | None, pk: str, pr: str, p: str, t: float, request: gr.Request
        ) -> Iterator[dict[Any, Any]]:
            """One command, admitted and streamed (the API's endpoint: benchmarks)."""
            admitted, message = app.admit(str(request.session_hash), s, pk, pr, p, t)
            yield {status: message}
            if admitted is not None:
                for u in app.stream(admitted, []):
                    yield apply(u)

        command = [seed, pick, pour, perception, threshold]
        show.click(on_scene, [seed, perception], view, api_name="scene", **queued)
        new.click(on_new, [perception], view, api_visibility="private", **queued)
        page.load(on_scene, [seed, perception], view, api_visibility="private", **queued)
        for trigger in (run.click, pick.submit, pour.submit):
            trigger(
                on_admit, command, [ticket, status], queue=False, trigger_mode="multiple",
                api_visibility="private",
            ).then(on_run, [ticket, history], view, api_visibility="private", **queued)  # fmt: skip
        for question, box in ((pick_q, pick), (pour_q, pour)):
            question.input(lambda v: v, [question], [box], api_visibility="private").then(
                on_admit, command, [ticket, status], queue=False, api_visibility="private"
            ).then(on_run, [ticket, history], view, api_visibility="private", **queued)
        api = gr.Button(visible=False)
        api.click(on_episode, command, view, api_name="episode", **queued)
    return page
