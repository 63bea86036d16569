//! Trainers: each one file with its hyper-parameters in one `Config` at the top.

pub mod bc;
pub mod vdn;
