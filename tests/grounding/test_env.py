"""The gymnasium env offers the grounding check: what the camera sees, and the answer."""

from __future__ import annotations

from langpolicy.grounding.env import GroundingCheck
from langpolicy.sim.env import TabletopEnv


def test_the_wrapped_env_grounds_against_the_scene_it_was_reset_to() -> None:
    env = GroundingCheck(TabletopEnv(render_mode=None))
    env.reset(seed=1000005)  # cup-green, cup-red, two pink bowls among four
    assert {s.id for s in env.seen()} >= {"cup-green", "cup-red"}
    ok = env.ground("grab the green mug", "pick")
    assert (ok.status, ok.target) == ("ok", "cup-green")
    assert env.ground("pick up the blue cup", "pick").status == "no_match"
    both = env.ground("pour some into the pink bowl", "pour")
    assert both.status == "ambiguous" and len(both.matches) == 2
    env.close()
