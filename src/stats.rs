//! Small statistics over f64 samples, for reports and model cards.

use crate::rng::Rng;

/// Pearson correlation (NaN when either side is constant or empty).
pub fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    sxy / (sxx * syy).sqrt()
}

/// Spearman's rank correlation: Pearson on ranks, ties sharing their mean rank (NaN
/// when a value is not finite, which has no rank).
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    if x.iter().chain(y).any(|v| !v.is_finite()) {
        return f64::NAN;
    }
    pearson(&ranks(x), &ranks(y))
}

pub fn ranks(x: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..x.len()).collect();
    order.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut r = vec![0.0; x.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && x[order[j + 1]] == x[order[i]] {
            j += 1;
        }
        let mean = (i + j) as f64 / 2.0 + 1.0;
        for &k in &order[i..=j] {
            r[k] = mean;
        }
        i = j + 1;
    }
    r
}

/// P(|T| ≤ t) for Student's t with `df` degrees of freedom: the finite series of
/// Abramowitz & Stegun 26.7.3–4, exact for integer df (no incomplete beta needed).
fn t_two_sided_cdf(t: f64, df: u64) -> f64 {
    let nu = df as f64;
    let theta = (t / nu.sqrt()).atan();
    let (s, c) = (theta.sin(), theta.cos());
    let c2 = c * c;
    let (mut sum, mut term) = (1.0, 1.0);
    if df.is_multiple_of(2) {
        for k in 1..df / 2 {
            let k = k as f64;
            term *= c2 * (2.0 * k - 1.0) / (2.0 * k);
            sum += term;
        }
        s * sum
    } else if df == 1 {
        theta * std::f64::consts::FRAC_2_PI
    } else {
        for k in 1..(df - 1) / 2 {
            let k = k as f64;
            term *= c2 * (2.0 * k) / (2.0 * k + 1.0);
            sum += term;
        }
        std::f64::consts::FRAC_2_PI * (theta + s * c * sum)
    }
}

/// The 0.975 quantile of Student's t with `df` degrees of freedom: the half-width
/// factor of a 95 % interval. NaN for df = 0 (one sample has no interval).
pub fn t_975(df: u64) -> f64 {
    if df == 0 {
        return f64::NAN;
    }
    if df > 1000 {
        // The exact series grows with df; Cornish–Fisher (A&S 26.7.5) is within 1e-12
        // of it here.
        let z: f64 = 1.959_963_984_540_054;
        let nu = df as f64;
        let g1 = (z.powi(3) + z) / 4.0;
        let g2 = (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / 96.0;
        let g3 = (3.0 * z.powi(7) + 19.0 * z.powi(5) + 17.0 * z.powi(3) - 15.0 * z) / 384.0;
        let g4 = (79.0 * z.powi(9) + 776.0 * z.powi(7) + 1482.0 * z.powi(5)
            - 1920.0 * z.powi(3)
            - 945.0 * z)
            / 92160.0;
        return z + g1 / nu + g2 / nu.powi(2) + g3 / nu.powi(3) + g4 / nu.powi(4);
    }
    // Bisection on the monotone CDF: slow but exact to the last bit, and the same
    // bits on every machine.
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    while t_two_sided_cdf(hi, df) < 0.95 {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if t_two_sided_cdf(mid, df) < 0.95 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

/// A sample's mean with the half-width of its 95 % Student-t interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeanCi {
    pub n: usize,
    pub mean: f64,
    /// t_{0.975, n−1} · s / √n (s with the n − 1 denominator); `None` for n = 1.
    pub half_width: Option<f64>,
}

impl MeanCi {
    pub fn low(&self) -> Option<f64> {
        self.half_width.map(|h| self.mean - h)
    }
    pub fn high(&self) -> Option<f64> {
        self.half_width.map(|h| self.mean + h)
    }
}

/// Mean and 95 % Student-t interval of `xs`; `None` when empty.
pub fn mean_ci95(xs: &[f64]) -> Option<MeanCi> {
    let n = xs.len();
    if n == 0 {
        return None;
    }
    let mean = xs.iter().sum::<f64>() / n as f64;
    let half_width = (n >= 2).then(|| {
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64;
        t_975(n as u64 - 1) * (var / n as f64).sqrt()
    });
    Some(MeanCi {
        n,
        mean,
        half_width,
    })
}

/// `b − a` for every key present in both, in `a`'s order: differences paired by seed.
pub fn paired_differences(a: &[(u64, f64)], b: &[(u64, f64)]) -> Vec<f64> {
    a.iter()
        .filter_map(|(k, x)| b.iter().find(|(j, _)| j == k).map(|(_, y)| y - x))
        .collect()
}

/// scipy's `trim_mean`: the mean after cutting floor(proportion · n) values off each
/// end of the sorted sample (NaN when nothing is left).
pub fn trim_mean(xs: &[f64], proportion: f64) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let cut = (proportion * v.len() as f64).floor() as usize;
    if 2 * cut >= v.len() {
        return f64::NAN;
    }
    let kept = &v[cut..v.len() - cut];
    kept.iter().sum::<f64>() / kept.len() as f64
}

/// Interquartile mean (rliable's IQM): the mean of the middle 50 %.
pub fn iqm(xs: &[f64]) -> f64 {
    trim_mean(xs, 0.25)
}

/// The median (the mean of the middle two for an even count); None when empty.
pub fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(quantile_sorted(&v, 0.5))
}

/// The `q` quantile of sorted `v` by linear interpolation (numpy's default).
fn quantile_sorted(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let pos = q * (v.len() - 1) as f64;
    let i = pos.floor() as usize;
    let j = (i + 1).min(v.len() - 1);
    v[i] + (pos - i as f64) * (v[j] - v[i])
}

/// The 95 % percentile interval of `stat` under the stratified bootstrap (rliable's):
/// each of `resamples` draws every stratum's values again with replacement, as many
/// as it has, and keeps the strata apart. Empty strata stay empty.
pub fn stratified_bootstrap_ci(
    strata: &[Vec<f64>],
    resamples: usize,
    rng: &mut Rng,
    stat: impl Fn(&[Vec<f64>]) -> f64,
) -> (f64, f64) {
    let mut draw: Vec<Vec<f64>> = strata.iter().map(|s| vec![0.0; s.len()]).collect();
    let mut stats = Vec::with_capacity(resamples);
    for _ in 0..resamples {
        for (s, d) in strata.iter().zip(&mut draw) {
            for x in d.iter_mut() {
                *x = s[rng.below(s.len() as u32) as usize];
            }
        }
        stats.push(stat(&draw));
    }
    stats.sort_by(f64::total_cmp);
    (
        quantile_sorted(&stats, 0.025),
        quantile_sorted(&stats, 0.975),
    )
}

/// Cohen's κ of two raters who rated the same items into K categories:
/// `table[i][j]` counts the items the first put in category i and the second in j.
/// κ = (p_o − p_e) / (1 − p_e), p_o the share on the diagonal, p_e the share two
/// independent raters with these margins would agree on. None below two items or
/// when p_e = 1 (both raters always chose one and the same category: κ undefined).
pub fn cohen_kappa<const K: usize>(table: &[[u64; K]; K]) -> Option<f64> {
    let n: u64 = table.iter().flatten().sum();
    if n < 2 {
        return None;
    }
    let n = n as f64;
    let p_o = (0..K).map(|c| table[c][c]).sum::<u64>() as f64 / n;
    let p_e = (0..K)
        .map(|c| {
            let row: u64 = table[c].iter().sum();
            let col: u64 = table.iter().map(|r| r[c]).sum();
            row as f64 * col as f64
        })
        .sum::<f64>()
        / (n * n);
    (p_e < 1.0).then(|| (p_o - p_e) / (1.0 - p_e))
}

/// Fleiss' κ over items rated by several raters into K categories: `counts[i][j]`
/// raters who put item i in category j. An item rated by fewer than two says
/// nothing of agreement and is left out; the number of raters may differ per item
/// (each item's agreement P_i = Σ_j n_ij (n_ij − 1) / (n_i (n_i − 1)), P̄ their mean,
/// P_e = Σ_j p_j² from the pooled shares), which with equal numbers is Fleiss (1971).
/// None without such an item or when P_e = 1.
pub fn fleiss_kappa<const K: usize>(counts: &[[u64; K]]) -> Option<f64> {
    let rated: Vec<&[u64; K]> = counts
        .iter()
        .filter(|c| c.iter().sum::<u64>() >= 2)
        .collect();
    if rated.is_empty() {
        return None;
    }
    let mut pooled = [0u64; K];
    let mut p_bar = 0.0;
    for c in &rated {
        let n: u64 = c.iter().sum();
        let same: u64 = c.iter().map(|&x| x * x.saturating_sub(1)).sum();
        p_bar += same as f64 / (n * (n - 1)) as f64;
        for (p, x) in pooled.iter_mut().zip(c.iter()) {
            *p += x;
        }
    }
    p_bar /= rated.len() as f64;
    let total: u64 = pooled.iter().sum();
    let p_e: f64 = pooled
        .iter()
        .map(|&x| (x as f64 / total as f64).powi(2))
        .sum();
    (p_e < 1.0).then(|| (p_bar - p_e) / (1.0 - p_e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_even_and_odd_counts() {
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![]), None);
    }

    #[test]
    fn spearman_handles_ties_and_monotone_maps() {
        let x = [1.0, 2.0, 2.0, 5.0];
        assert_eq!(ranks(&x), vec![1.0, 2.5, 2.5, 4.0]);
        let y: Vec<f64> = x.iter().map(|v: &f64| v.powi(3)).collect();
        assert!((spearman(&x, &y) - 1.0).abs() < 1e-12);
        let rev: Vec<f64> = x.iter().map(|v| -v).collect();
        assert!((spearman(&x, &rev) + 1.0).abs() < 1e-12);
        assert!(pearson(&[1.0, 1.0], &[0.0, 1.0]).is_nan());
        assert!(spearman(&[1.0, f64::NAN], &[0.0, 1.0]).is_nan());
    }

    #[test]
    fn t_quantiles_match_the_tables() {
        for (df, want) in [
            (1, 12.706),
            (2, 4.303),
            (4, 2.776),
            (10, 2.228),
            (30, 2.042),
        ] {
            assert_eq!(format!("{:.3}", t_975(df)), format!("{want:.3}"), "df {df}");
        }
        // scipy.stats.t.ppf(0.975, df), to the ninth decimal
        for (df, want) in [
            (4, 2.776_445_105_2),
            (10, 2.228_138_851_96),
            (30, 2.042_272_456_3),
        ] {
            assert!((t_975(df) - want).abs() < 1e-9, "df {df}: {}", t_975(df));
        }
        // closed forms: df 1 is Cauchy, df 2 solves t / √(t² + 2) = 0.95
        let cauchy = (0.95 * std::f64::consts::FRAC_PI_2).tan();
        assert!((t_975(1) - cauchy).abs() < 1e-12 * cauchy);
        let df2 = (2.0 * 0.95_f64.powi(2) / (1.0 - 0.95_f64.powi(2))).sqrt();
        assert!((t_975(2) - df2).abs() < 1e-12);
        // the series and the large-df expansion meet, and tend to the normal
        let (a, b) = (t_975(1000), t_975(1001));
        assert!(a > b && a - b < 1e-5, "{a} {b}");
        assert!((t_975(1000) - 1.962_339).abs() < 1e-6);
        assert!((t_975(1_000_000) - 1.959_966).abs() < 1e-6);
        assert!(t_975(0).is_nan());
        assert_eq!(t_975(3), t_975(3), "the same bits every call");
    }

    #[test]
    fn intervals_are_student_t_over_the_sample() {
        let ci = mean_ci95(&[-20.0, -21.0, -22.0]).unwrap();
        assert_eq!((ci.n, ci.mean), (3, -21.0));
        let h = ci.half_width.unwrap();
        assert!((h - t_975(2) / 3f64.sqrt()).abs() < 1e-12 && (h - 2.484).abs() < 1e-3);
        assert_eq!(ci.low(), Some(-21.0 - h));
        let one = mean_ci95(&[5.0]).unwrap();
        assert_eq!((one.mean, one.half_width, one.low()), (5.0, None, None));
        assert_eq!(mean_ci95(&[]), None);
    }

    #[test]
    fn differences_pair_by_key() {
        let a = [(0, -20.0), (1, -21.0), (3, -19.0)];
        let b = [(3, -10.0), (0, -11.0), (2, -99.0)];
        assert_eq!(paired_differences(&a, &b), vec![9.0, 9.0]);
        assert!(paired_differences(&a, &[]).is_empty());
    }

    #[test]
    fn iqm_is_scipys_trim_mean_of_a_quarter() {
        // 8 values: 2 cut from each end, the mean of 3, 4, 5, 6
        assert_eq!(iqm(&[8.0, 1.0, 7.0, 2.0, 6.0, 3.0, 5.0, 4.0]), 4.5);
        // 5 values: floor(1.25) = 1 cut each end; an outlier does not count
        assert_eq!(iqm(&[100.0, 1.0, 2.0, 3.0, -50.0]), 2.0);
        // fewer than 4: nothing is cut
        assert_eq!(iqm(&[1.0, 2.0, 6.0]), 3.0);
        assert_eq!(iqm(&[7.0]), 7.0);
        assert!(iqm(&[]).is_nan());
        assert_eq!(trim_mean(&[1.0, 2.0, 3.0, 4.0, 10.0], 0.2), 3.0);
    }

    #[test]
    fn the_stratified_bootstrap_is_seeded_and_keeps_strata_apart() {
        let strata = vec![vec![0.0, 1.0, 2.0], vec![10.0], vec![]];
        let mean_all = |s: &[Vec<f64>]| {
            let v: Vec<f64> = s.iter().flatten().copied().collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        let a = stratified_bootstrap_ci(&strata, 2000, &mut Rng::new(7), mean_all);
        let b = stratified_bootstrap_ci(&strata, 2000, &mut Rng::new(7), mean_all);
        assert_eq!(a.0.to_bits(), b.0.to_bits());
        assert_eq!(a.1.to_bits(), b.1.to_bits());
        // the one-value stratum is in every draw: the pooled mean stays in [2.5, 4]
        assert!(
            a.0 >= 2.5 && a.1 <= 4.0 && a.0 < 3.25 && 3.25 < a.1,
            "{a:?}"
        );
        let fixed = stratified_bootstrap_ci(&[vec![4.0; 3]], 100, &mut Rng::new(1), mean_all);
        assert_eq!(fixed, (4.0, 4.0));
        assert_eq!(quantile_sorted(&[0.0, 10.0], 0.25), 2.5);
    }

    #[test]
    fn cohens_kappa_matches_the_textbook() {
        // 50 items, two raters, yes/no: p_o = 0.7, p_e = 0.5, κ = 0.4.
        let k = cohen_kappa(&[[20, 5], [10, 15]]).unwrap();
        assert!((k - 0.4).abs() < 1e-12, "{k}");
        // The same table with an empty third category: unchanged.
        let k3 = cohen_kappa(&[[20, 5, 0], [10, 15, 0], [0, 0, 0]]).unwrap();
        assert!((k3 - 0.4).abs() < 1e-12, "{k3}");
        assert_eq!(cohen_kappa(&[[3, 0, 0], [0, 4, 0], [0, 0, 2]]), Some(1.0));
        // Independent raters: the diagonal is what chance gives, κ = 0.
        assert!(cohen_kappa(&[[4, 4], [4, 4]]).unwrap().abs() < 1e-12);
        // Systematic disagreement: below 0.
        assert_eq!(cohen_kappa(&[[0, 5], [5, 0]]), Some(-1.0));
        assert_eq!(cohen_kappa(&[[5, 0], [0, 0]]), None, "p_e = 1");
        assert_eq!(cohen_kappa(&[[1, 0], [0, 0]]), None, "one item");
    }

    #[test]
    fn fleiss_kappa_matches_fleiss_worked_example() {
        // Fleiss (1971) as Wikipedia works it: 10 subjects, 14 raters, 5 categories;
        // P̄ = 0.378, P_e = 0.213, κ = 0.210.
        let table = [
            [0, 0, 0, 0, 14],
            [0, 2, 6, 4, 2],
            [0, 0, 3, 5, 6],
            [0, 3, 9, 2, 0],
            [2, 2, 8, 1, 1],
            [7, 7, 0, 0, 0],
            [3, 2, 6, 3, 0],
            [2, 5, 3, 2, 2],
            [6, 5, 2, 1, 0],
            [0, 2, 2, 3, 7],
        ];
        let k = fleiss_kappa(&table).unwrap();
        assert!((k - 0.20993).abs() < 1e-4, "{k}");
        // Two raters each: perfect agreement is 1, items rated once are left out.
        assert_eq!(fleiss_kappa(&[[2, 0, 0], [0, 2, 0], [0, 0, 1]]), Some(1.0));
        // Always split between two categories: below 0.
        assert_eq!(fleiss_kappa(&[[1, 1, 0], [1, 1, 0]]), Some(-1.0));
        assert_eq!(fleiss_kappa(&[[1, 0, 0], [0, 1, 0]]), None, "nobody twice");
        assert_eq!(fleiss_kappa(&[[2, 0, 0], [3, 0, 0]]), None, "P_e = 1");
        // Items with different numbers of raters: P_i weighs each item alike.
        // Items (a,a,a), (a,b): P = (1 + 0)/2; pooled a 4/5, b 1/5: P_e = 0.68.
        let k = fleiss_kappa(&[[3, 0], [1, 1]]).unwrap();
        assert!((k - (0.5 - 0.68) / 0.32).abs() < 1e-12, "{k}");
    }
}
