//! The trainers: each one file with its hyper-parameters in one `Config` struct at the
//! top (serde, defaults from the paper or the reference code), CleanRL style.
//!
//! The offline trainers read datasets only through [`crate::data::tensor`] and
//! [`crate::data::pairs`] (observations, actions, preference pairs): ground truth never
//! reaches a gradient. Online VDN learns from the environment's reward by design.

pub mod bc;
pub mod offline_vdn;
pub mod reward;
pub mod reward_linear;
pub mod vdn;
