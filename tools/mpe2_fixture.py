"""Records the foreign-env fixture of tests/foreign.rs: MPE2's simple_speaker_listener_v4
(an env mpeds does not simulate; heterogeneous: the speaker has 3 actions and sees 3
values, the listener 5 and 11), rolled out by a scripted pair at three noise levels,
written in the minimal columns of schemas/import.md with its spec.json.

    python tools/mpe2_fixture.py tests/fixtures/foreign/speaker_listener

Needs `pip install mpe2 pyarrow`. The episodes are seeded (episode k: reset(seed=k)),
so the files come out the same on every run.
"""

import json
import pathlib
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from mpe2 import simple_speaker_listener_v4

AGENTS = ["speaker_0", "listener_0"]
OBS_DIMS = [3, 11]
ACTIONS = [3, 5]
D = max(OBS_DIMS)
# (source, episodes, chance an action is uniform instead of scripted)
SOURCES = [("expert", 40, 0.05), ("rookie", 40, 0.5), ("random", 40, 1.0)]


def scripted(obs):
    """The speaker names the goal's colour; the listener moves toward the landmark
    the word names, along its larger offset (MPE2 moves: 1 −x, 2 +x, 3 −y, 4 +y)."""
    word = int(np.argmax(obs["speaker_0"]))
    o = obs["listener_0"]
    heard = int(np.argmax(o[8:11])) if o[8:11].any() else 0
    dx, dy = o[2 + 2 * heard], o[3 + 2 * heard]
    move = (2 if dx > 0 else 1) if abs(dx) >= abs(dy) else (4 if dy > 0 else 3)
    return {"speaker_0": word, "listener_0": move}


def main(out: pathlib.Path) -> None:
    env = simple_speaker_listener_v4.parallel_env()
    steps = {"episode": [], "t": [], "obs": [], "action": [], "true_agent_reward": []}
    episodes = {"episode": [], "final_obs": [], "source": []}
    k = 0
    for source, count, epsilon in SOURCES:
        for _ in range(count):
            rng = np.random.default_rng(k)
            obs, _ = env.reset(seed=k)
            t = 0
            while env.agents:
                act = scripted(obs)
                for i, a in enumerate(AGENTS):
                    if rng.random() < epsilon:
                        act[a] = int(rng.integers(ACTIONS[i]))
                row = np.zeros((len(AGENTS), D), dtype=np.float32)
                for i, a in enumerate(AGENTS):
                    row[i, : OBS_DIMS[i]] = obs[a]
                obs, rewards, _, _, _ = env.step(act)
                steps["episode"].append(k)
                steps["t"].append(t)
                steps["obs"].append(row.reshape(-1).tolist())
                steps["action"].append([act[a] for a in AGENTS])
                steps["true_agent_reward"].append([float(rewards[a]) for a in AGENTS])
                t += 1
            final = np.zeros((len(AGENTS), D), dtype=np.float32)
            for i, a in enumerate(AGENTS):
                final[i, : OBS_DIMS[i]] = obs[a]
            episodes["episode"].append(k)
            episodes["final_obs"].append(final.reshape(-1).tolist())
            episodes["source"].append(source)
            k += 1
    n, d = len(AGENTS), D
    out.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table({
        "episode": pa.array(steps["episode"], pa.uint32()),
        "t": pa.array(steps["t"], pa.uint16()),
        "obs": pa.array(steps["obs"], pa.list_(pa.float32(), n * d)),
        "action": pa.array(steps["action"], pa.list_(pa.uint8(), n)),
        "true_agent_reward": pa.array(steps["true_agent_reward"], pa.list_(pa.float32(), n)),
    }), out / "steps.parquet", compression="zstd")
    pq.write_table(pa.table({
        "episode": pa.array(episodes["episode"], pa.uint32()),
        "final_obs": pa.array(episodes["final_obs"], pa.list_(pa.float32(), n * d)),
        "source": pa.array(episodes["source"], pa.string()),
    }), out / "episodes.parquet", compression="zstd")
    spec = {
        "name": "simple_speaker_listener_v4",
        "agents": AGENTS,
        "obs_dims": OBS_DIMS,
        "actions": ACTIONS,
        "horizon": 25,
        "team": "mean_over_agents",
        "origin": "mpe2 1.x: mpe2.simple_speaker_listener_v4",
        "summary": "a speaker names the goal landmark's colour; a listener, who cannot see it, must reach it",
    }
    (out / "spec.json").write_text(json.dumps(spec, indent=2) + "\n")
    print(f"wrote {k} episodes to {out}")


if __name__ == "__main__":
    main(pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "tests/fixtures/foreign/speaker_listener"))
