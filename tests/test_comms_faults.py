"""BeiDou short messages can be lost and delayed (mission settings `beidou_loss`, `beidou_delay`): each message
to one receiver is lost with the stated probability, fixed by the episode seed, and arrives the stated
delay after it was sent; what an agent knows at a decision is what has arrived by then."""
from __future__ import annotations

import numpy as np
import pytest

from seaair.orchestrator.envs import make
from seaair.orchestrator.envs.comms import BeidouNetwork, Report
from seaair.orchestrator.scenario import ScenarioError


def report(agent: int, t: float) -> Report:
    return Report(agent, t, 1.0, 2.0, 3.0, 0, 0.5, 1.0)


def test_a_message_arrives_after_its_delay_in_sending_order():
    net = BeidouNetwork(delay=30.0)
    net.send(0.0, 0, 1, report(0, 0.0))
    net.send(10.0, 2, 1, report(2, 10.0))
    assert net.arrivals(29.0) == []
    assert [(r, s) for r, s, _ in net.arrivals(45.0)] == [(1, 0), (1, 2)]
    assert net.arrivals(100.0) == []  # handed out once


def test_losses_have_the_stated_rate_and_are_fixed_by_the_seed():
    def lost(seed: int) -> list[int]:
        net = BeidouNetwork(loss=0.3, seed=seed)
        out = []
        for t in range(2000):
            before = net.lost
            net.send(float(t), t % 4, (t + 1) % 4, report(t % 4, float(t)))
            out.append(net.lost - before)
        return out

    a, b, c = lost(7), lost(7), lost(8)
    assert a == b and a != c
    assert 0.26 < np.mean(a) < 0.34


def episode_knowledge(**settings) -> tuple[list[dict], dict]:
    env = make("rendezvous-paper", **settings)
    obs, infos = env.reset(seed=11)
    seen = []
    zero = {a: np.zeros(env.action_space(a).shape, dtype=np.float32) for a in env.agents}
    for _ in range(12):
        _, _, _, _, infos = env.step({a: zero[a] for a in env.agents})
        t = env.master.time
        seen.append({a: {o: (t, r.time) for o, r in info["knowledge"].items() if o != a}
                     for a, info in infos.items()})
    net = env.network
    env.close()
    return seen, {"messages": net.messages, "lost": net.lost}


def test_what_an_agent_knows_is_what_has_arrived():
    delay = 250.0
    seen, counts = episode_knowledge(beidou_delay=delay)
    assert counts["lost"] == 0
    ages = [t - sent for decision in seen for agent in decision.values() for t, sent in agent.values() if sent > 0]
    assert ages and min(ages) >= delay  # nothing is known sooner than it can arrive
    seen_lossy, counts = episode_knowledge(beidou_loss=0.5)
    assert 0.3 < counts["lost"] / counts["messages"] < 0.7
    clear, _ = episode_knowledge()
    older = [t - s for d in seen_lossy for a in d.values() for t, s in a.values()]
    fresh = [t - s for d in clear for a in d.values() for t, s in a.values()]
    assert np.mean(older) > np.mean(fresh)  # with half the messages lost, what agents know is older


@pytest.mark.parametrize("key,value", [("beidou_loss", 1.0), ("beidou_loss", -0.1), ("beidou_delay", -5.0)])
def test_fault_settings_out_of_range_are_refused(key, value):
    with pytest.raises(ScenarioError, match=key):
        make("rendezvous-paper", **{key: value})
