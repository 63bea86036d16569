//! The trainers: each one file with its hyper-parameters in one `Config` struct at the
//! top (serde, defaults from the paper or the reference code), CleanRL style, and a
//! `Config::validate` that every entry point runs, so a library caller gets an error
//! for a bad setting, never a panic. What they share (split, early stopping, card,
//! curve, errors) is [`scaffold`].
//!
//! The offline trainers read datasets only through [`crate::data::tensor`] and
//! [`crate::data::pairs`] (observations, actions, preference pairs): ground truth never
//! reaches a gradient. Online VDN learns from the environment's reward by design.

pub mod bc;
pub mod reward;
pub mod reward_input;
pub mod reward_linear;
pub mod reward_objective;
pub mod scaffold;
pub mod vdn;

pub use scaffold::{Result, TrainError};
