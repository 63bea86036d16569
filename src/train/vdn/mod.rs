//! VDN (value decomposition: the team's Q is the sum of the agents' Qs), in two
//! trainers over one update: [`online`] learns the behaviour policies from the
//! environment's reward (`mpeds vdn train`), [`offline`] fine-tunes on a dataset with a
//! learned reward and a BC reference (`mpeds vdn finetune`); [`update`] is the replay
//! and the double-Q learner both run.

pub mod offline;
pub mod online;
pub mod update;

pub use online::{train_dir, Checkpoint, Config, TrainSummary};
pub use update::{q_header, Learner, Replay, UpdateConfig};
