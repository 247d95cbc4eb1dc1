"""Start the page: the workers, the app, gradio's routes served by uvicorn on a local address."""

from __future__ import annotations

import contextlib
import errno
import shutil
import socket
import sys
import tempfile
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any, Final

import numpy as np

from langpolicy.errors import InvalidInputError

OFFLINE_ENV: Final[dict[str, str]] = {
    "GRADIO_ANALYTICS_ENABLED": "False",
    "HF_HUB_DISABLE_TELEMETRY": "1",
    "HF_HUB_OFFLINE": "1",
}
"""Set by the serve command before gradio loads: the server asks nothing of the internet."""


def check_port(host: str, port: int) -> None:
    """InvalidInputError when `host:port` cannot be listened on (in use, or not an address
    of this machine), before minutes go into starting the workers."""
    if not 1 <= port <= 65535:
        raise InvalidInputError(f"--port must be in 1..65535, got {port}")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError as err:
            why = "is in use" if err.errno == errno.EADDRINUSE else f"cannot be used ({err})"
            raise InvalidInputError(
                f"{host}:{port} {why}; pass another --port (or --host)"
            ) from None


def serve(host: str, port: int, model: Path, detector: Path | None, workers: int) -> None:
    """Serve the page until Ctrl-C; each of `workers` processes runs one episode at a time."""
    from langpolicy.serve.app import ServeApp
    from langpolicy.serve.page import build_page, theme
    from langpolicy.serve.pool import EpisodePool
    from langpolicy.serve.worker import WorkerSettings

    if detector is not None and not detector.is_file():
        raise InvalidInputError(f"no detector at {detector}; pass --detector PATH")
    check_port(host, port)
    print(f"langpolicy serve: starting {workers} episode worker(s)...", file=sys.stderr)
    pool = EpisodePool(WorkerSettings(str(model), str(detector) if detector else None), workers)
    out_root = Path(tempfile.mkdtemp(prefix="langpolicy-serve-"))

    def clean_up() -> None:
        pool.close()
        shutil.rmtree(out_root, ignore_errors=True)

    @contextlib.asynccontextmanager
    async def lifespan(_: Any) -> AsyncIterator[None]:
        # uvicorn re-raises SIGTERM and SIGINT once it has shut down, and the process then
        # ends without running `finally`: the workers and the folder go at its shutdown
        yield
        clean_up()

    try:
        import fastapi
        import gradio as gr
        import uvicorn

        page = build_page(ServeApp(pool, out_root, np.random.default_rng()), workers)
        page.queue(default_concurrency_limit=workers)
        # mounted and run by uvicorn rather than Blocks.launch: launch probes its own URL
        # with a 3 s timeout and, on a loaded machine, gives up asking for a share link
        app = gr.mount_gradio_app(
            fastapi.FastAPI(lifespan=lifespan), page, path="/", server_name=host, server_port=port,
            theme=theme(), allowed_paths=[str(out_root)], footer_links=["api", "settings"],
            ssr_mode=False, pwa=False, mcp_server=False, show_error=True,
        )  # fmt: skip
        print(f"langpolicy serve: http://{host}:{port}  (Ctrl-C stops it)", flush=True)
        uvicorn.run(app, host=host, port=port, log_level="warning", timeout_graceful_shutdown=5)
    finally:
        clean_up()
