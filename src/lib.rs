//! mpeds: offline multi-agent RL from human feedback on the Multi-Agent Particle
//! Environment. Everything the `mpeds` binary does is usable from here.
//!
//! Dependencies point one way, each layer using only the layers below it:
//!
//! ```text
//! cli               →  everything below (one file per verb)
//! report            →  eval, data, stats, plot
//! eval              →  policy, env
//! active            →  reward, data                          (and prefs)
//! annotate          →  active, reward, data, env, prefs       (and scaffold)
//! train             →  reward, scaffold, data, policy, nn, env (and plot, stats)
//! reward            →  scaffold, data, nn, env               (and stats)
//! scaffold          →  data, nn, env
//! data              →  policy, env                           (and prefs, plot, stats)
//! policy            →  nn, env
//! nn, env, prefs    →  rng
//! ```
//!
//! `env` is the MPE port; `nn` the hand-written layers; `policy` everything that acts
//! (built-ins, trained checkpoints, rollouts); `data` the dataset tables and the
//! verbs on them (generate rolls policies out, hence data → policy); `reward` the
//! reward model (at inference, what `score` and `vdn finetune` run, and its trainer);
//! `scaffold` what every trainer shares; `train` the policy trainers (BC, VDN);
//! `active` the choice of pairs to label next (`mpeds query`); `report` the paper's
//! tables from eval results; `annotate` the labelling page's server.

/// `FromStr`, `Display` and `clap::ValueEnum` for a fieldless enum by the names users type on the command
/// line: `named_enum!(ModelKind, "model": Mlp = "mlp", Gru = "gru")`. An unknown name is
/// an error that lists the known ones.
macro_rules! named_enum {
    ($ty:ident, $what:literal: $($variant:ident = $name:literal),+ $(,)?) => {
        impl std::str::FromStr for $ty {
            type Err = String;
            fn from_str(s: &str) -> std::result::Result<Self, String> {
                match s {
                    $($name => Ok($ty::$variant),)+
                    _ => Err(format!(
                        "unknown {} '{s}': expected {}",
                        $what,
                        $crate::one_of(&[$($name),+])
                    )),
                }
            }
        }

        // Help and shell completion list the names; parsing goes through FromStr's.
        impl clap::ValueEnum for $ty {
            fn value_variants<'a>() -> &'a [Self] {
                &[$($ty::$variant),+]
            }
            fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
                Some(clap::builder::PossibleValue::new(match self {
                    $($ty::$variant => $name,)+
                }))
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(match self {
                    $($ty::$variant => $name,)+
                })
            }
        }
    };
}

/// `a`, `a or b`, `a, b or c`: a list of choices for an error message.
fn one_of(names: &[&str]) -> String {
    match names.split_last() {
        Some((last, [])) => last.to_string(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
        None => String::new(),
    }
}

pub mod active;
pub mod annotate;
pub mod cli;
pub mod data;
pub mod env;
pub mod eval;
pub mod nn;
pub mod plot;
pub mod policy;
pub mod prefs;
pub mod report;
pub mod reward;
pub mod rng;
pub mod scaffold;
pub mod stats;
pub mod train;

#[cfg(test)]
mod tests {
    #[test]
    fn choices_read_as_a_sentence() {
        assert_eq!(super::one_of(&["csv"]), "csv");
        assert_eq!(super::one_of(&["zscore", "range"]), "zscore or range");
        assert_eq!(
            super::one_of(&["mlp", "gru", "linear"]),
            "mlp, gru or linear"
        );
    }
}
