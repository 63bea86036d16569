//! mpeds: offline multi-agent RL from human feedback on the Multi-Agent Particle
//! Environment. Everything the `mpeds` binary does is usable from here.
//!
//! Dependencies point one way: `cli → train → data / policy / nn → env`.

pub mod data;
pub mod env;
pub mod nn;
pub mod plot;
pub mod policy;
pub mod prefs;
pub mod rng;
pub mod train;
