"""Simulation speed: scene build, RGB render, and whole scripted pick+pour episodes.

Prints a table, writes benchmarks/results/sim_speed.json, and ends with the headline lines
`episode_wall_s`, `real_time_factor`, `render_ms`.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import asdict, replace
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from langpolicy.constants import CONTROL_DT
from langpolicy.errors import PhysicsError
from langpolicy.expert.ik import IKSolver
from langpolicy.expert.planner import PlanningError, plan_pick, plan_pour
from langpolicy.provenance import stamped
from langpolicy.sim.camera import Camera
from langpolicy.sim.mjcf import PhysicsConfig
from langpolicy.sim.scene import sample_scene
from langpolicy.sim.success import PickDetector, count_particles
from langpolicy.sim.world import World


def bench_build(seeds: range) -> float:
    World(sample_scene(seeds[0]))  # first compile pays one-time costs
    t0 = time.perf_counter()
    for s in seeds:
        World(sample_scene(s))
    return (time.perf_counter() - t0) / len(seeds) * 1000


def bench_render(seed: int, n: int) -> float:
    world = World(sample_scene(seed))
    world.reset()
    cam = Camera(world.model)
    cam.rgb(world.data)
    t0 = time.perf_counter()
    for _ in range(n):
        cam.rgb(world.data)
    ms = (time.perf_counter() - t0) / n * 1000
    cam.close()
    return ms


def run_episode(seed: int, physics: PhysicsConfig) -> dict[str, object]:
    """One scripted pick+pour episode with success detection every control step."""
    scene = sample_scene(seed)
    world = World(scene, physics)
    world.reset()
    ik = IKSolver(world.model)
    rng = np.random.default_rng(seed)
    pick = PickDetector(world, scene.task.cup)
    physics_s = 0.0
    steps = 0
    status = "ok"
    t0 = time.perf_counter()
    try:
        for phase in ("pick", "pour"):
            planner = plan_pick if phase == "pick" else plan_pour
            for action in planner(scene, ik, world.joint_positions, rng):
                world.apply_action(action)
                t1 = time.perf_counter()
                world.step()
                physics_s += time.perf_counter() - t1
                pick.update()
                count_particles(world, scene.task.cup)
                steps += 1
    except PhysicsError:
        status = "blowup"
    except PlanningError:
        status = "no-plan"
    wall = time.perf_counter() - t0
    counts = count_particles(world, scene.task.cup)
    sim_s = steps * CONTROL_DT
    return {
        "seed": seed,
        "status": status,
        "sim_s": sim_s,
        "wall_s": wall,
        "physics_share": physics_s / wall if wall else 0.0,
        "rtf": sim_s / wall if wall else 0.0,
        "pick_success": pick.succeeded,
        "pour_success": counts.pour_success(scene.task.bowl),
        "ncon_end": int(world.data.ncon),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=6)
    parser.add_argument("--out", default="benchmarks/results/sim_speed.json")
    args = parser.parse_args()

    build_ms = bench_build(range(1, 21))
    render_ms = bench_render(0, 20)
    base = PhysicsConfig()
    settings = {
        "default": base,
        "free particles": replace(base, particle_joint="free"),
        "no sleeping": replace(base, sleep=False),
        "elliptic cone": replace(base, cone="elliptic", impratio=10.0),
        "dt 2 ms": replace(base, timestep=0.002),
        "20 particles": replace(base, particles_per_cup=20),
        "no particles": replace(base, particles_per_cup=0),
    }
    rows = []
    for name, phys in settings.items():
        eps = [run_episode(s, phys) for s in range(args.episodes)]
        sim_s = sum(float(e["sim_s"]) for e in eps)  # type: ignore[arg-type]
        wall = sum(float(e["wall_s"]) for e in eps)  # type: ignore[arg-type]
        rows.append(
            {
                "setting": name,
                "physics": asdict(phys),
                "episode_wall_s": wall / len(eps),
                "real_time_factor": sim_s / wall,
                "physics_share": float(np.mean([e["physics_share"] for e in eps])),
                "pick_rate": float(np.mean([e["pick_success"] for e in eps])),
                "pour_rate": float(np.mean([e["pour_success"] for e in eps])),
                "blowups": sum(e["status"] == "blowup" for e in eps),
                "episodes": eps,
            }
        )

    print(
        f"scene build (after the first): {build_ms:.1f} ms   RGB render 569x320: {render_ms:.1f} ms"
    )
    print(
        f"{'setting':<20} {'wall s/ep':>9} {'RTF':>6} {'physics%':>9} {'pick':>5} {'pour':>5} "
        f"{'blowup':>6}"
    )
    for r in rows:
        print(
            f"{r['setting']:<20} {r['episode_wall_s']:>9.2f} {r['real_time_factor']:>6.1f} "
            f"{100 * r['physics_share']:>8.0f}% {r['pick_rate']:>5.2f} {r['pour_rate']:>5.2f} "
            f"{r['blowups']:>6}"
        )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    result = {"build_ms": build_ms, "render_ms": render_ms, "settings": rows}
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(stamped(result), indent=2))
    tmp.replace(out)
    default = rows[0]
    print(f"episode_wall_s: {default['episode_wall_s']:.2f}")
    print(f"real_time_factor: {default['real_time_factor']:.1f}")
    print(f"render_ms: {render_ms:.1f}")


if __name__ == "__main__":
    main()
