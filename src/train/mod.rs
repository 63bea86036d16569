//! The trainers: each one file with its hyper-parameters in one `Config` struct at the
//! top (serde, defaults from the paper or the reference code), CleanRL style, and a
//! `Config::validate` that every entry point runs, so a library caller gets an error
//! for a bad setting, never a panic. What they share (split, early stopping, card,
//! curve, errors) is [`crate::scaffold`]; the reward-model trainer is
//! [`crate::reward::train`], beside the model it trains.
//!
//! The offline trainers read datasets only through [`crate::data::tensor`] and
//! [`crate::data::pairs`] (observations, actions, preference pairs): ground truth never
//! reaches a gradient. Online VDN learns from the environment's reward by design.

pub mod bc;
pub mod vdn;

pub use crate::scaffold::{Result, TrainError};
