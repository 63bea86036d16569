#!/usr/bin/env python3
"""Recordings for the conformance test of mpeds' port of the paper's tag prey.

The paper's prey is the reference code's `ActorRNN` (Dense 16->128 ReLU, a flax
GRUCell of 128 inside a scanned RNN, Dense 128->128 ReLU, Dense 128->5 logits). Its
trained weights are not ours to ship, so this records a network of the same
architecture, built with flax, with **random** weights: it writes

    tests/fixtures/prey/random_prey.msgpack   flax.serialization.to_bytes of its variables
                                              (the format `mpeds prey import --any` reads)
    tests/fixtures/prey/steps.json            per step of a few JaxMARL simple_tag episodes:
                                              the prey's padded input, its logits and its
                                              hidden state after the step

The prey sees its own observation (14 values, zero-padded to 16) and samples its
action from the logits; the adversaries act uniformly at random.

Usage, from the repository root, with a venv that has jaxmarl==0.2.0 and flax:

    PY=$(tools/setup_jaxvenv.sh)
    $PY tools/prey_fixtures.py --seed 0 --episodes 3
"""

import argparse
import functools
import json
import os

import numpy as np

HIDDEN = 128
OUT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                   "tests", "fixtures", "prey")


def f32(x):
    return float(str(np.float32(x)))


def flist(a):
    return [f32(v) for v in np.asarray(a, dtype=np.float32).ravel()]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--scale", type=float, default=0.25,
                    help="std of the random weights (large enough that the logits differ)")
    ap.add_argument("--out", default=OUT)
    args = ap.parse_args()

    import jax
    import jax.numpy as jnp
    import flax.linen as nn
    from flax import serialization
    import jaxmarl

    class Rnn(nn.Module):
        """A GRUCell scanned over time, its carry reset where `resets` is true. The
        cell that holds the weights is the module's second GRUCell (the first only
        makes the zero carry), so flax names it GRUCell_1, as in the reference."""

        @functools.partial(nn.scan, variable_broadcast="params", in_axes=0, out_axes=0,
                           split_rngs={"params": False})
        @nn.compact
        def __call__(self, carry, x):
            ins, resets = x
            zero = nn.GRUCell(features=carry.shape[1]).initialize_carry(
                jax.random.PRNGKey(0), carry.shape)
            carry = jnp.where(resets[:, np.newaxis], zero, carry)
            return nn.GRUCell(features=ins.shape[1])(carry, ins)

    class Actor(nn.Module):
        actions: int

        @nn.compact
        def __call__(self, hidden, x):
            obs, dones = x
            e = nn.relu(nn.Dense(HIDDEN)(obs))
            hidden, e = Rnn(name="ScannedRNN_0")(hidden, (e, dones))
            e = nn.relu(nn.Dense(HIDDEN)(e))
            return hidden, nn.Dense(self.actions)(e)

    env = jaxmarl.make("MPE_simple_tag_v3")
    model = Actor(actions=5)
    h0 = jnp.zeros((1, HIDDEN))
    x0 = (jnp.zeros((1, 1, 16)), jnp.zeros((1, 1), dtype=bool))
    params = model.init(jax.random.PRNGKey(args.seed), h0, x0)
    rng = np.random.default_rng(args.seed)
    params = jax.tree_util.tree_map(
        lambda p: jnp.asarray(rng.normal(0.0, args.scale, p.shape), dtype=jnp.float32), params)
    apply = jax.jit(model.apply)

    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "random_prey.msgpack"), "wb") as f:
        f.write(serialization.to_bytes(params))

    def keys(tree, prefix=""):
        if isinstance(tree, dict):
            return [k for n, v in sorted(tree.items()) for k in keys(v, f"{prefix}/{n}")]
        return [prefix]

    episodes = []
    key = jax.random.PRNGKey(args.seed)
    for _ in range(args.episodes):
        key, k_reset = jax.random.split(key)
        obs, state = env.reset(k_reset)
        hidden = h0
        steps = []
        for _t in range(26):
            prey_in = jnp.pad(obs["agent_0"], (0, 2))
            hidden, logits = apply(params, hidden, (prey_in.reshape(1, 1, 16),
                                                    jnp.zeros((1, 1), dtype=bool)))
            logits = np.asarray(logits).reshape(-1)
            p = np.exp(logits - logits.max())
            action = int(rng.choice(5, p=p / p.sum()))
            steps.append({"input": flist(prey_in), "logits": flist(logits),
                          "hidden": flist(hidden), "action": action})
            acts = {a: int(rng.integers(5)) for a in env.agents}
            acts["agent_0"] = action
            key, k_step = jax.random.split(key)
            obs, state, _r, _d, _i = env.step_env(k_step, state, acts)
        episodes.append({"steps": steps})

    with open(os.path.join(args.out, "steps.json"), "w") as f:
        json.dump({"format": "mpeds-prey-fixture/v1", "seed": args.seed,
                   "weights": "random_prey.msgpack", "scale": args.scale,
                   "params": keys(params), "episodes": episodes}, f)
    print(f"wrote {args.out}: {args.episodes} episodes, params {keys(params)}")


if __name__ == "__main__":
    main()
