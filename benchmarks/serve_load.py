"""`langpolicy serve` under load: N episodes from K concurrent clients against a local server.

Starts `langpolicy serve --workers W` on 127.0.0.1 at a free port, then K gradio_client
clients (each its own session, like K browser tabs) send the test seeds' generated pick and
pour sentences to the page's `episode` endpoint, the same admission, queue and stream as
the run button. Per episode:
- first frame: from submitting to the first film frame received (downloaded, as a page
  does), through the queue;
- episode: from submitting to the outcome.
The server's memory is the summed RSS of its process and its workers, after one warm-up
episode per worker and after the N episodes.

Prints a table, writes benchmarks/results/serve_load.json, ends with `name: value` lines.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np

from langpolicy.evaluate.runner import generated_texts
from langpolicy.provenance import cpu_model, stamped
from langpolicy.sim.scene import sample_scene

FIRST_SEED = 1_000_000
FILM_LABEL = "film: attention and planned path"
OUTCOME_INDEX_LABEL = "outcome"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def tree_rss_mb(pid: int) -> float:
    """Summed resident memory of `pid` and its descendants (/proc), in MB."""
    return sum(tree_rss(pid).values())


def tree_rss(pid: int) -> dict[int, float]:
    """Resident memory of `pid` and of each of its descendants (/proc), in MB."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(entry.name))
    rss, todo = {}, [pid]
    while todo:
        p = todo.pop()
        todo.extend(children.get(p, []))
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    rss[p] = int(line.split()[1]) / 1024
        except OSError:
            pass
    return rss


def start_server(port: int, workers: int, log: Path) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, "-m", "langpolicy.cli", "serve", "--port", str(port),
           "--workers", str(workers)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=log.open("w"), stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}/"
    deadline = time.monotonic() + 900
    while True:
        if proc.poll() is not None:
            raise SystemExit(f"the server exited: {log.read_text()}")
        try:
            urllib.request.urlopen(url, timeout=2).close()
            return proc
        except OSError:
            if time.monotonic() > deadline:
                proc.kill()
                raise SystemExit(f"no page after 900 s: {log.read_text()}") from None
            time.sleep(1)


def one_episode(client: Any, film: int, outcome: int, seed: int, perception: str) -> dict:
    pick, pour = generated_texts(sample_scene(seed))
    t0 = time.monotonic()
    job = client.submit(seed, pick, pour, perception, 0.6, api_name="/episode")
    first = None
    lines = ""
    for out in job:  # every update the page would get, each frame downloaded
        if first is None and isinstance(out[film], str) and out[film]:
            first = time.monotonic() - t0
        if isinstance(out[outcome], str) and out[outcome]:
            lines = out[outcome]  # the outcome update; later ones carry only the history
    total = time.monotonic() - t0
    return {
        "seed": seed, "pick": pick, "pour": pour, "first_frame_s": first, "episode_s": total,
        "ok": first is not None and "pour " in lines and "pick " in lines,
        "pick_success": "pick succeeded" in lines, "pour_success": "pour succeeded" in lines,
    }  # fmt: skip


def client_loop(url: str, seeds: queue.Queue[int], perception: str, out: list[dict]) -> None:
    from gradio_client import Client

    client = Client(url, verbose=False)
    returns = client.view_api(return_format="dict", print_info=False)["named_endpoints"][
        "/episode"
    ]["returns"]
    labels = [r.get("label") for r in returns]
    film, outcome = labels.index(FILM_LABEL), labels.index(OUTCOME_INDEX_LABEL)
    while True:
        try:
            seed = seeds.get_nowait()
        except queue.Empty:
            return
        try:
            row = one_episode(client, film, outcome, seed, perception)
        except Exception as err:  # a failed request is a failed episode, not a crash
            row = {"seed": seed, "ok": False, "error": f"{type(err).__name__}: {err}"}
        out.append(row)
        first, total = row.get("first_frame_s"), row.get("episode_s")
        print(f"episode {len(out)}: seed {seed} ok {row['ok']} first frame {first} s, "
              f"episode {total} s", flush=True)  # fmt: skip


def run_clients(url: str, seeds: list[int], clients: int, perception: str) -> list[dict]:
    q: queue.Queue[int] = queue.Queue()
    for s in seeds:
        q.put(s)
    results: list[dict] = []
    crashed: list[BaseException] = []

    def loop() -> None:
        try:
            client_loop(url, q, perception, results)
        except BaseException as err:  # a client that cannot start ends the benchmark
            crashed.append(err)

    threads = [threading.Thread(target=loop) for _ in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if crashed:
        raise SystemExit(f"a client failed: {crashed[0]!r}")
    return sorted(results, key=lambda r: r["seed"])


def p95(values: list[float]) -> float:
    return float(np.percentile(values, 95)) if values else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--clients", type=int, default=2)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--perception", choices=("detector", "oracle"), default="detector")
    parser.add_argument("--out", default="benchmarks/results/serve_load.json")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    port = free_port()
    url = f"http://127.0.0.1:{port}/"
    proc = start_server(port, args.workers, out.with_suffix(".server.log"))
    try:
        rss_start = tree_rss_mb(proc.pid)
        per_process = {"start": tree_rss(proc.pid)}
        warm = run_clients(url, [FIRST_SEED - 1 - k for k in range(args.workers)],
                           args.workers, args.perception)  # fmt: skip
        rss_warm = tree_rss_mb(proc.pid)
        per_process["after_warmup"] = tree_rss(proc.pid)
        t0 = time.monotonic()
        seeds = [FIRST_SEED + k for k in range(args.episodes)]
        results = run_clients(url, seeds, args.clients, args.perception)
        wall = time.monotonic() - t0
        rss_end = tree_rss_mb(proc.pid)
        per_process["end"] = tree_rss(proc.pid)
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    ok = [r for r in results if r["ok"]]
    firsts = [r["first_frame_s"] for r in ok]
    totals = [r["episode_s"] for r in ok]
    summary = {
        "episodes": args.episodes, "clients": args.clients, "workers": args.workers,
        "perception": args.perception, "episodes_ok": len(ok), "wall_s": round(wall, 1),
        "p50_first_frame_s": float(np.median(firsts)) if firsts else None,
        "p95_first_frame_s": p95(firsts), "p50_episode_s": float(np.median(totals)) if totals
        else None, "p95_episode_s": p95(totals),
        "rss_start_mb": round(rss_start, 1), "rss_after_warmup_mb": round(rss_warm, 1),
        "rss_end_mb": round(rss_end, 1), "rss_growth_mb": round(rss_end - rss_warm, 1),
        "rss_growth_since_start_mb": round(rss_end - rss_start, 1),
        "pick_success": sum(r.get("pick_success", False) for r in ok),
        "pour_success": sum(r.get("pour_success", False) for r in ok),
        "rss_per_process_mb": {k: {str(p): round(v, 1) for p, v in d.items()}
                               for k, d in per_process.items()},
        "server_pid": proc.pid, "cpu": f"{cpu_model()} x{os.cpu_count()}",
        "loadavg_end": os.getloadavg(),
        "warmup": warm, "results": results,
    }  # fmt: skip
    out.write_text(json.dumps(stamped(summary), indent=2))
    print(f"{'measure':<26}{'p50':>10}{'p95':>10}{'max':>10}")
    for name, vals in (("first frame (s)", firsts), ("episode (s)", totals)):
        if vals:
            print(f"{name:<26}{np.median(vals):>10.2f}{p95(vals):>10.2f}{max(vals):>10.2f}")
    print(f"server RSS (MB): start {rss_start:.0f}, after warm-up {rss_warm:.0f}, "
          f"end {rss_end:.0f}; wall {wall:.0f} s; {cpu_model()} x{os.cpu_count()}")  # fmt: skip
    print(f"episodes_ok: {len(ok)}/{args.episodes}")
    print(f"p95_first_frame_s: {summary['p95_first_frame_s']:.2f}")
    print(f"p95_episode_s: {summary['p95_episode_s']:.2f}")
    print(f"rss_growth_mb: {summary['rss_growth_mb']:.1f}")


if __name__ == "__main__":
    main()
