//! The report: the only code that reads ground truth, after the weights are final.

use super::*;

/// The card's metrics. `true_*` fields compare with the true returns, which are read
/// only here, for reporting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub val_loss: f64,
    pub val_preference_loss: f64,
    pub val_pair_accuracy: f64,
    pub train_pair_accuracy: f64,
    /// Share of held-out pairs (with R_a ≠ R_b) where sign(R̂_a − R̂_b) = sign(R_a − R_b):
    /// accuracy against noiseless labels.
    pub val_true_order_accuracy: Option<f64>,
    /// Correlations of predicted with true returns over the held-out episodes.
    pub val_pearson: Option<f64>,
    pub val_spearman: Option<f64>,
}

/// Metrics of `net` on the split, `true_returns` in the episode order of `data`.
pub fn report(
    fitted: &Fitted,
    data: &StepTensors,
    pairs: &Pairs,
    split: &Split,
    true_returns: &[f32],
) -> Metrics {
    let all: Vec<u32> = (0..data.episodes as u32).collect();
    let rewards = predict(&fitted.net, &fitted.layout, data, &all);
    let mut pred = Vec::new();
    episode_returns(
        &rewards,
        fitted.layout.horizon,
        fitted.layout.outputs_per_step(),
        &mut pred,
    );
    let best = fitted
        .history
        .iter()
        .find(|h| h.round == fitted.best_round)
        .map(|h| h.eval)
        .unwrap_or_default();
    report_returns(&pred, best, pairs, split, true_returns)
}

/// Metrics of predicted returns `pred` (every episode) whose held-out numbers are
/// `best`: [`report`]'s, and an ensemble mean's.
pub fn report_returns(
    pred: &[f32],
    best: Eval,
    pairs: &Pairs,
    split: &Split,
    true_returns: &[f32],
) -> Metrics {
    let (mut agree, mut decided) = (0usize, 0usize);
    for &p in &split.val_pairs {
        let (a, b) = (pairs.a[p as usize] as usize, pairs.b[p as usize] as usize);
        let truth = true_returns[a] - true_returns[b];
        if truth != 0.0 && truth.is_finite() {
            decided += 1;
            agree += usize::from((pred[a] - pred[b] > 0.0) == (truth > 0.0));
        }
    }
    let finite = |x: f64| x.is_finite().then_some(x);
    let val_pred: Vec<f64> = split.val.iter().map(|&e| pred[e as usize] as f64).collect();
    let val_true: Vec<f64> = split
        .val
        .iter()
        .map(|&e| true_returns[e as usize] as f64)
        .collect();
    Metrics {
        val_loss: best.val_loss,
        val_preference_loss: best.val_preference,
        val_pair_accuracy: best.val_pair_accuracy,
        train_pair_accuracy: best.train_pair_accuracy,
        val_true_order_accuracy: (decided > 0).then(|| agree as f64 / decided as f64),
        val_pearson: finite(pearson(&val_pred, &val_true)),
        val_spearman: finite(spearman(&val_pred, &val_true)),
    }
}
