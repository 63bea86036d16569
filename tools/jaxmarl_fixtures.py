#!/usr/bin/env python3
"""Reference-fixture generator for the mpeds Rust MPE port.

Runs the real JaxMARL MPE scenarios (jaxmarl==0.2.0) and records, per
episode, the full initial State, then for every transition the actions,
per-agent observations, per-agent rewards, dones and the full next State.

Usage, from the repository root, with the python of a venv that has
jaxmarl==0.2.0 and jax[cpu] (tools/setup_jaxvenv.sh makes one and prints it):

    PY=$(tools/setup_jaxvenv.sh)
    $PY tools/jaxmarl_fixtures.py --seed 0 --episodes 8
    $PY tools/jaxmarl_fixtures.py --seed 0 --episodes 8 --policy chase
    $PY tools/jaxmarl_fixtures.py --seed 12345 --episodes 8 --out DIR \
        --scenarios simple_spread simple_tag

Writes OUT/<scenario>.json for each scenario. OUT defaults to the repository's
tests/fixtures/jaxmarl (tests/fixtures/jaxmarl/chase with --policy chase), the
recordings the conformance tests read; tests/fixtures/jaxmarl/README.md
describes the layout.

Determinism / RNG scheme (only needed to regenerate, a port never needs it):
    master = jax.random.PRNGKey(seed)
    ep_keys = jax.random.split(master, episodes)
    for each episode e:
        k_reset, k_run = jax.random.split(ep_keys[e])
        obs, state = env.reset(k_reset)
        repeat until done (26 times with the default max_steps=25):
            k_run, k_act, k_step = jax.random.split(k_run, 3)
            k_agents = jax.random.split(k_act, num_agents)
            action[i] = env.action_space(agent_i).sample(k_agents[i])   # uniform
            (with --policy chase the actions come from chase_actions() instead,
             using numpy.random.default_rng(seed); the keys are still split)
            obs, state, rew, dones, _ = env.step_env(k_step, state, actions)
step_env (not step) is used, so the terminal transition's next state is the
real stepped state and not the auto-reset one.

Floats are written as the shortest decimal string that round-trips to the
same float32 (numpy's str(np.float32(x))); parse them as f32 to get the
bit-exact JaxMARL values.  No rounding beyond that is applied.
"""

import argparse
import json
import math
import os
import platform
import sys

import numpy as np

SCENARIOS = {
    "simple_spread": "MPE_simple_spread_v3",
    "simple_reference": "MPE_simple_reference_v3",
    "simple_tag": "MPE_simple_tag_v3",
    "simple": "MPE_simple_v3",
    "simple_push": "MPE_simple_push_v3",
    "simple_adversary": "MPE_simple_adversary_v3",
    "simple_crypto": "MPE_simple_crypto_v3",
    "simple_speaker_listener": "MPE_simple_speaker_listener_v4",
    "simple_world_comm": "MPE_simple_world_comm_v3",
}
# Scenarios whose JaxMARL default is not discrete: simple_world_comm's constructor
# defaults to continuous actions (every other scenario's to discrete), so it is made
# with action_type="Discrete" (the leader's 20 = 5 moves x 4 words, the others' 5).
SCENARIO_KWARGS = {"simple_world_comm": {"action_type": "Discrete"}}
# spread with N agents and N landmarks (mpeds' spread:N): recorded as simple_spread_nN
# (the conformance test replays N = 2, 4, 7; --returns takes any of 2..8).
SPREAD_N = {f"simple_spread_n{n}": n for n in range(2, 9)}
RECORDED_SPREAD_N = ["simple_spread_n2", "simple_spread_n4", "simple_spread_n7"]

FORMAT = "mpeds-jaxmarl-fixture/v1"

# The repository's recordings: tools/ sits at the repository root.
FIXTURES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                        "tests", "fixtures", "jaxmarl")


def f32(x):
    """float32 scalar -> python float whose repr is the shortest f32 decimal."""
    v = np.float32(x)
    if not np.isfinite(v):
        raise ValueError(f"non-finite value {v}")
    return float(str(v))


def flist(a):
    a = np.asarray(a, dtype=np.float32)
    if a.ndim == 0:
        return f32(a)
    return [flist(x) for x in a]


def state_to_json(st):
    d = {
        "p_pos": flist(st.p_pos),
        "p_vel": flist(st.p_vel),
        "c": flist(st.c),
        # reference: one goal per agent; push and adversary: one goal landmark; crypto:
        # the rows of OBS_COLOUR its goal colour and private key are.
        "goal": crypto_goal(st) if hasattr(st, "goal_colour")
        else None if st.goal is None else [int(g) for g in np.atleast_1d(np.asarray(st.goal))],
        "done": bool(st.done),
        "step": int(st.step),
    }
    return d


def crypto_goal(st):
    return [int(np.argmax(np.asarray(st.goal_colour))), int(np.argmax(np.asarray(st.private_key)))]


def chase_actions(scenario, st, rng, eps=0.2):
    """Scripted 'chase' policy used with --policy chase (for collision coverage).

    Each agent picks the discrete move along the dominant axis towards a target:
      simple_spread:    every agent -> landmark 0 (agents pile up and push);
                        spread with N agents: agents 2k and 2k+1 -> landmark k
      simple_tag:       adversaries -> prey; prey -> obstacle 0
      simple_reference: agent i -> its own goal landmark goal[i], and utters
                        word goal[1-i] (the partner's goal); action = word*5 + move
      simple:           the agent -> the landmark
      simple_push:      adversary -> the agent (they collide); agent -> goal landmark
      simple_adversary: every agent -> the goal landmark
      simple_crypto:    alice says the goal colour's index, bob the key's, eve word 0
      simple_speaker_listener: the speaker says the goal's index (a random word of
                        its 3 with probability eps); the listener -> the goal landmark
      simple_world_comm: adversaries 0-1 (the leader and adversary_0) -> agent_0,
                        adversaries 2-3 -> agent_1; the good agents -> their own food
                        (agent k -> food k); the leader says word step mod 4,
                        action = word*5 + move
    With probability eps an agent's move is uniformly random instead.
    """
    p = np.asarray(st.p_pos, dtype=np.float64)

    def toward(i, target):
        d = target - p[i]
        if abs(d[0]) >= abs(d[1]):
            return 2 if d[0] > 0 else 1
        return 4 if d[1] > 0 else 3

    if scenario == "simple_spread":
        moves = [toward(i, p[3]) for i in range(3)]
    elif scenario in SPREAD_N:
        # agents in pairs to one landmark each: contacts, without the pile-up of N
        # agents on one landmark whose chaos no float agreement survives free-running
        # (N = 7 diverges by 2e-3 even so, from 5e-7 teacher-forced: only N = 2 and 4
        # are recorded with chase)
        n = SPREAD_N[scenario]
        moves = [toward(i, p[n + i // 2]) for i in range(n)]
    elif scenario == "simple_tag":
        moves = [toward(i, p[3]) for i in range(3)] + [toward(3, p[4])]
    elif scenario == "simple_reference":
        g = np.asarray(st.goal)
        moves = [toward(i, p[2 + int(g[i])]) for i in range(2)]
    elif scenario == "simple":
        moves = [toward(0, p[1])]
    elif scenario == "simple_push":
        moves = [toward(0, p[1]), toward(1, p[2 + int(st.goal)])]
    elif scenario == "simple_adversary":
        moves = [toward(i, p[3 + int(st.goal)]) for i in range(3)]
    elif scenario == "simple_crypto":
        g, k = crypto_goal(st)
        return [int(rng.integers(0, 4)) if rng.random() < eps else m for m in [0, g, k]]
    elif scenario == "simple_speaker_listener":
        # heterogeneous: the speaker's 3 words, the listener's 5 moves
        g = int(st.goal)
        word = int(rng.integers(0, 3)) if rng.random() < eps else g
        move = toward(1, p[2 + g])
        return [word, int(rng.integers(0, 5)) if rng.random() < eps else move]
    elif scenario == "simple_world_comm":
        # one chaser per good agent, the two others to the obstacle (contacts, without
        # a pile-up of chasers on one agent, whose chaos free-running does not survive)
        moves = [toward(0, p[4]), toward(1, p[6]), toward(2, p[5]), toward(3, p[6])]
        moves += [toward(4 + k, p[7 + k]) for k in range(2)]
        moves = [int(rng.integers(0, 5)) if rng.random() < eps else m for m in moves]
        moves[0] += 5 * (int(st.step) % 4)  # the leader's word: the step mod 4
        return moves
    else:
        raise ValueError(scenario)
    moves = [int(rng.integers(0, 5)) if rng.random() < eps else m for m in moves]
    if scenario == "simple_reference":
        g = np.asarray(st.goal)
        return [int(g[1 - i]) * 5 + moves[i] for i in range(2)]
    return moves


def env_constants(env, scenario):
    c = {
        "rad": flist(env.rad),
        "mass": flist(env.mass),
        "accel": flist(env.accel),
        "max_speed": flist(env.max_speed),
        "moveable": [bool(x) for x in np.asarray(env.moveable)],
        "collide": [bool(x) for x in np.asarray(env.collide)],
        "silent": [int(x) for x in np.asarray(env.silent)],
        "u_noise": flist(env.u_noise),
        "c_noise": flist(env.c_noise),
        "damping": float(env.damping),
        "contact_force": float(env.contact_force),
        "contact_margin": float(env.contact_margin),
        "dt": float(env.dt),
        "max_steps": int(env.max_steps),
        "dim_c": int(env.dim_c),
        "dim_p": int(env.dim_p),
    }
    if hasattr(env, "local_ratio"):
        c["local_ratio"] = float(env.local_ratio)
    return c


def run_scenario(scenario, seed, episodes, policy="random"):
    import jax
    import jax.numpy as jnp
    import jaxmarl

    kwargs = dict(SCENARIO_KWARGS.get(scenario, {}))
    if scenario in SPREAD_N:
        kwargs = {"num_agents": SPREAD_N[scenario], "num_landmarks": SPREAD_N[scenario]}
    env_id = SCENARIOS.get(scenario, "MPE_simple_spread_v3")
    env = jaxmarl.make(env_id, **kwargs)
    agents = list(env.agents)
    n = env.num_agents

    @jax.jit
    def sample_actions(k_act):
        ks = jax.random.split(k_act, n)
        return jnp.stack(
            [env.action_space(a).sample(ks[i]) for i, a in enumerate(agents)]
        )

    step_env = env.step_env  # already jax.jit-ed (static self)
    reset = env.reset

    master = jax.random.PRNGKey(seed)
    ep_keys = jax.random.split(master, episodes)

    np_rng = np.random.default_rng(seed)
    eps = []
    for e in range(episodes):
        k_reset, k_run = jax.random.split(ep_keys[e])
        obs, st = reset(k_reset)
        ep = {
            "index": e,
            "reset_key": [int(x) for x in np.asarray(jax.random.key_data(k_reset)).ravel()]
            if hasattr(jax.random, "key_data")
            else [int(x) for x in np.asarray(k_reset).ravel()],
            "initial_state": state_to_json(st),
            "initial_obs": [flist(obs[a]) for a in agents],
            "steps": [],
        }
        returns = np.zeros(n, dtype=np.float64)
        t = 0
        while True:
            k_run, k_act, k_step = jax.random.split(k_run, 3)
            if policy == "random":
                acts = np.asarray(sample_actions(k_act))
            else:
                acts = np.asarray(chase_actions(scenario, st, np_rng), dtype=np.int32)
            actions = {a: jnp.asarray(acts[i], dtype=jnp.int32) for i, a in enumerate(agents)}
            obs, st, rew, dones, _ = step_env(k_step, st, actions)
            r = [f32(rew[a]) for a in agents]
            returns += np.asarray([np.float32(rew[a]) for a in agents], dtype=np.float64)
            ep["steps"].append(
                {
                    "t": t,
                    "actions": [int(x) for x in acts],
                    "obs": [flist(obs[a]) for a in agents],
                    "rewards": r,
                    "dones": [bool(dones[a]) for a in agents],
                    "done_all": bool(dones["__all__"]),
                    "next_state": state_to_json(st),
                }
            )
            t += 1
            if bool(dones["__all__"]):
                break
            if t > 10 * env.max_steps:
                raise RuntimeError("episode did not terminate")
        ep["num_steps"] = t
        ep["return_per_agent"] = [float(x) for x in returns]
        ep["return_mean_over_agents"] = float(returns.mean())
        eps.append(ep)

    import jaxlib

    out = {
        "format": FORMAT,
        "generator": "tools/jaxmarl_fixtures.py",
        "scenario": "simple_spread" if scenario in SPREAD_N else scenario,
        "env_id": env_id,
        "env_kwargs": kwargs,
        "versions": {
            "jaxmarl": _version("jaxmarl"),
            "jax": jax.__version__,
            "jaxlib": jaxlib.__version__,
            "numpy": np.__version__,
            "python": platform.python_version(),
            "jax_enable_x64": bool(jax.config.jax_enable_x64),
            "backend": jax.default_backend(),
        },
        "seed": seed,
        "policy": policy,
        "num_episodes": episodes,
        "float_format": "float32, shortest round-trip decimal (parse as f32 for bit-exact values)",
        "agents": agents,
        "landmarks": list(env.landmarks),
        "num_agents": n,
        "num_landmarks": int(env.num_landmarks),
        "num_entities": int(env.num_entities),
        "action_n": [int(env.action_space(a).n) for a in agents],
        "obs_dim": [int(env.observation_space(a).shape[0]) for a in agents],
        "constants": env_constants(env, scenario),
        "episodes": eps,
    }
    return out


def random_returns(scenario, seed, episodes):
    """The first agent's return under uniform random actions, mean and std over
    `episodes` episodes run side by side (the anchors of `mpeds demo`)."""
    import jax
    import jax.numpy as jnp
    import jaxmarl

    kwargs = dict(SCENARIO_KWARGS.get(scenario, {}))
    if scenario in SPREAD_N:
        kwargs = {"num_agents": SPREAD_N[scenario], "num_landmarks": SPREAD_N[scenario]}
    env = jaxmarl.make(SCENARIOS.get(scenario, "MPE_simple_spread_v3"), **kwargs)
    agents = list(env.agents)

    def episode(key):
        k_reset, k_run = jax.random.split(key)
        _, st = env.reset(k_reset)

        def step(carry, _):
            st, k, total = carry
            k, k_act, k_step = jax.random.split(k, 3)
            ks = jax.random.split(k_act, len(agents))
            acts = {a: env.action_space(a).sample(ks[i]) for i, a in enumerate(agents)}
            _, st, rew, _, _ = env.step_env(k_step, st, acts)
            return (st, k, total + rew[agents[0]]), None

        (_, _, total), _ = jax.lax.scan(step, (st, k_run, jnp.float32(0.0)), None, env.max_steps + 1)
        return total

    totals = np.asarray(jax.jit(jax.vmap(episode))(jax.random.split(jax.random.PRNGKey(seed), episodes)))
    return float(totals.mean()), float(totals.std())


def _version(pkg):
    try:
        from importlib.metadata import version

        return version(pkg)
    except Exception:
        return "unknown"


def check_roundtrip(path, obj):
    """Reload the file and check every float parses back (as f32) to the same bits."""
    with open(path) as fh:
        back = json.load(fh)
    assert back["episodes"][0]["steps"][0]["actions"] == obj["episodes"][0]["steps"][0]["actions"]

    def walk(a, b):
        if isinstance(a, float):
            assert np.float32(a).tobytes() == np.float32(b).tobytes(), (a, b)
        elif isinstance(a, list):
            assert len(a) == len(b)
            for x, y in zip(a, b):
                walk(x, y)
        elif isinstance(a, dict):
            for k in a:
                walk(a[k], b[k])

    walk(obj, back)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--out", default=None,
                    help="output directory (default: the repository's tests/fixtures/jaxmarl, "
                    "or tests/fixtures/jaxmarl/chase with --policy chase)")
    ap.add_argument("--scenarios", nargs="*", default=None,
                    help="default: every scenario, spread with 2, 4 and 7 agents (chase: 2 and 4)")
    ap.add_argument("--policy", choices=["random", "chase"], default="random",
                    help="random: uniform discrete actions (default); chase: scripted, "
                    "see chase_actions() -- for contact/collision coverage")
    ap.add_argument("--returns", type=int, default=0, metavar="EPISODES",
                    help="print the first agent's random return (mean, std) over EPISODES "
                    "episodes of each scenario instead of recording")
    args = ap.parse_args()
    if args.scenarios is None:
        spread_n = RECORDED_SPREAD_N if args.policy == "random" else RECORDED_SPREAD_N[:2]
        args.scenarios = list(SCENARIOS) + spread_n
    if args.returns:
        for sc in args.scenarios:
            mean, std = random_returns(sc, args.seed, args.returns)
            print(f"{sc}: {mean:.2f} ± {std:.2f} over {args.returns} episodes (seed {args.seed})")
        return
    if args.out is None:
        args.out = os.path.join(FIXTURES, "chase") if args.policy == "chase" else FIXTURES

    os.makedirs(args.out, exist_ok=True)
    for sc in args.scenarios:
        obj = run_scenario(sc, args.seed, args.episodes, args.policy)
        path = os.path.join(args.out, f"{sc}.json")
        with open(path, "w") as fh:
            json.dump(obj, fh, separators=(",", ":"), allow_nan=False)
            fh.write("\n")
        check_roundtrip(path, obj)
        rets = [ep["return_mean_over_agents"] for ep in obj["episodes"]]
        print(
            f"{path}: {os.path.getsize(path)} bytes, {len(obj['episodes'])} episodes x "
            f"{obj['episodes'][0]['num_steps']} steps, mean-over-agents returns "
            f"{[round(r, 3) for r in rets]}",
            file=sys.stderr,
        )


if __name__ == "__main__":
    main()
