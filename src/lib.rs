//! mpeds: offline multi-agent RL from human feedback on the Multi-Agent Particle
//! Environment. Everything the `mpeds` binary does is usable from here.
//!
//! Dependencies point one way, each layer using only the layers below it:
//!
//! ```text
//! cli (the binary)  →  report, train
//! train             →  reward_model, data, policy, nn, env   (and plot, stats)
//! reward_model      →  data, nn, env
//! data              →  policy, env                           (and prefs)
//! policy            →  nn, env
//! nn, env, prefs    →  rng
//! ```
//!
//! `env` is the MPE port; `nn` the hand-written layers; `policy` everything that acts
//! (built-ins, trained checkpoints, rollouts); `data` the dataset tables and the
//! verbs on them (generate rolls policies out, hence data → policy); `reward_model` a
//! trained reward model at inference (what `score` and `vdn finetune` run); `train`
//! the trainers; `report` the paper's tables from eval results.

pub mod data;
pub mod env;
pub mod nn;
pub mod plot;
pub mod policy;
pub mod prefs;
pub mod report;
pub mod reward_model;
pub mod rng;
pub mod stats;
pub mod train;
