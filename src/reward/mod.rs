//! The reward model, in one place: [`model`] is the network r̂(o, a) at inference (its
//! input layout, loading, prediction, scoring a dataset: what `score`, `query` and
//! `vdn finetune` run); [`train`] fits it to preference pairs (`mpeds reward train`)
//! with the paper's loss from [`objective`], the input normalisation of [`input`] and
//! the linfa Bradley–Terry baseline of [`linear`]. The storage half of `score`
//! (writing the predictions into the tables) is [`crate::data::score`].

pub mod input;
pub mod linear;
pub mod model;
pub mod objective;
pub mod train;

pub use model::{
    episode_returns, member_mean, member_std, predict, predict_members, CardHeader, InputKind,
    InputLayout, Members, ModelError, ModelKind, RewardModel, RewardNet, Scores, CARD_FORMAT,
    MEMBER_PREFIX,
};
