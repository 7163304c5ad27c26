//! Residual diagnostics: does a fit leave structure behind, and along which variable?
//!
//! The battery (each a separate test, Holm-adjusted together at the family level):
//! - `runs` (Wald–Wolfowitz, one-sided: too few runs) on the signs of the residuals sorted by
//!   each explanatory variable, stratified by coupon mode / design (runs and their null means
//!   and variances add over strata);
//! - `binned_means`: one-way ANOVA F of the residuals grouped into bins of each variable (six
//!   quantile bins per stratum; for `order`, eight blocks of consecutive rows, which catches a
//!   step change mid-series; for `cycle`, one group per cycle);
//! - `durbin_watson` (normal approximation, one-sided for positive correlation) and
//!   `ljung_box` (`h = min(10, n/5)` lags) in acquisition order;
//! - `branch`: Welch t-test of loading against unloading residuals;
//! - `lack_of_fit`: the pure-error F-test over replicated design points;
//! - `reduced_chi2`: `Σ(r/σ)²` against `χ²(n − k)` when the noise level is given.
//!
//! `breusch_pagan` (variance against the prediction) is reported but not in the family: it
//! flags a noise model, not a missing effect.

use super::experiment::{Direction, Experiment, ExperimentKind};
use super::stats::{chi2_sf, f_sf, holm, normal_sf, t_two_sided};
use serde::Serialize;

/// One diagnostic test.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Diagnostic {
    /// Test name (`runs`, `binned_means`, …).
    pub test: String,
    /// The ordering or variable it looks along (`stretch`, `order`, `cycle`, …).
    pub ordering: String,
    /// The test statistic.
    pub statistic: f64,
    /// Its p-value.
    pub p_value: f64,
    /// Holm-adjusted p-value within the family (1 for tests outside it).
    pub p_adjusted: f64,
    /// Whether the test belongs to the Holm family.
    pub in_family: bool,
}

/// Runs: `(R, μ_R, σ²_R)` of a sign sequence (zeros dropped).
fn runs_moments(signs: &[bool]) -> (f64, f64, f64) {
    if signs.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    let np = signs.iter().filter(|&&s| s).count() as f64;
    let nm = signs.len() as f64 - np;
    let n = np + nm;
    let runs = 1.0 + signs.windows(2).filter(|w| w[0] != w[1]).count() as f64;
    if np == 0.0 || nm == 0.0 || n < 2.0 {
        return (runs, runs, 0.0);
    }
    let mu = 1.0 + 2.0 * np * nm / n;
    let var = 2.0 * np * nm * (2.0 * np * nm - n) / (n * n * (n - 1.0));
    (runs, mu, var)
}

fn anova(groups: &[Vec<f64>]) -> Option<(f64, f64)> {
    let groups: Vec<&Vec<f64>> = groups.iter().filter(|g| !g.is_empty()).collect();
    let k = groups.len();
    let n: usize = groups.iter().map(|g| g.len()).sum();
    if k < 2 || n <= k {
        return None;
    }
    let mean = groups.iter().flat_map(|g| g.iter()).sum::<f64>() / n as f64;
    let (mut between, mut within) = (0.0, 0.0);
    for g in &groups {
        let m = g.iter().sum::<f64>() / g.len() as f64;
        between += g.len() as f64 * (m - mean).powi(2);
        within += g.iter().map(|v| (v - m).powi(2)).sum::<f64>();
    }
    if within <= 0.0 {
        return None;
    }
    let f = (between / (k - 1) as f64) / (within / (n - k) as f64);
    Some((f, f_sf(f, (k - 1) as f64, (n - k) as f64)))
}

/// Runs the battery on residuals `r` at the experiment's rows `rows` (in file order), with
/// predictions `pred` at those rows, `k` fitted parameters and the noise s.d. if known (SI).
pub fn diagnose(
    experiment: &Experiment,
    rows: &[usize],
    r: &[f64],
    pred: &[f64],
    k: usize,
    noise_sd: Option<f64>,
) -> Vec<Diagnostic> {
    let n = rows.len();
    let mut out = Vec::new();
    let mut push = |test: &str, ordering: &str, statistic: f64, p: f64, in_family: bool| {
        if statistic.is_finite() && p.is_finite() {
            out.push(Diagnostic {
                test: test.into(),
                ordering: ordering.into(),
                statistic,
                p_value: p.clamp(0.0, 1.0),
                p_adjusted: 1.0,
                in_family,
            });
        }
    };
    let row = |i: usize| &experiment.rows[rows[i]];
    let x_name = match experiment.kind {
        ExperimentKind::Coupon => "stretch",
        ExperimentKind::Bending => "pressure",
    };
    let stratum = |i: usize| -> String {
        let r = row(i);
        format!("{:?}|{:?}", r.mode.map(|m| m.name()), r.design)
    };
    let mut strata: Vec<String> = (0..n).map(stratum).collect();
    strata.sort();
    strata.dedup();
    // Variables to order by.
    let mut variables: Vec<(&str, Vec<f64>, bool)> = vec![(x_name, (0..n).map(|i| row(i).x).collect(), true)];
    variables.push(("predicted", pred.to_vec(), false));
    if experiment.has_cycle {
        variables.push(("cycle", (0..n).map(|i| row(i).cycle.unwrap_or(0.0)).collect(), false));
    }
    variables.push(("order", (0..n).map(|i| i as f64).collect(), false));
    for (name, values, stratified) in &variables {
        // Runs, stratified for the explanatory variable.
        let groups: Vec<Vec<usize>> = if *stratified {
            strata.iter().map(|s| (0..n).filter(|&i| &stratum(i) == s).collect()).collect()
        } else {
            vec![(0..n).collect()]
        };
        let (mut runs, mut mu, mut var) = (0.0, 0.0, 0.0);
        for g in &groups {
            let mut idx: Vec<usize> = g.iter().copied().filter(|&i| r[i] != 0.0).collect();
            idx.sort_by(|&a, &b| values[a].total_cmp(&values[b]).then(a.cmp(&b)));
            let signs: Vec<bool> = idx.iter().map(|&i| r[i] > 0.0).collect();
            let (ru, m, v) = runs_moments(&signs);
            runs += ru;
            mu += m;
            var += v;
        }
        if var > 0.0 {
            let z = (runs - mu) / var.sqrt();
            push("runs", name, z, normal_sf(-z), true);
        }
        // Binned means.
        let mut bins: Vec<Vec<f64>> = Vec::new();
        match *name {
            "cycle" => {
                let mut cycles: Vec<f64> = values.clone();
                cycles.sort_by(f64::total_cmp);
                cycles.dedup();
                for c in cycles {
                    bins.push((0..n).filter(|&i| values[i] == c).map(|i| r[i]).collect());
                }
            }
            "order" => {
                let blocks = 8.min(n / 3).max(2);
                for b in 0..blocks {
                    bins.push((b * n / blocks..(b + 1) * n / blocks).map(|i| r[i]).collect());
                }
            }
            _ => {
                for g in &groups {
                    let mut idx = g.clone();
                    idx.sort_by(|&a, &b| values[a].total_cmp(&values[b]).then(a.cmp(&b)));
                    let nb = 6.min(idx.len() / 3).max(1);
                    for b in 0..nb {
                        bins.push(idx[b * idx.len() / nb..(b + 1) * idx.len() / nb].iter().map(|&i| r[i]).collect());
                    }
                }
            }
        }
        if let Some((f, p)) = anova(&bins) {
            push("binned_means", name, f, p, true);
        }
    }
    // Autocorrelation in acquisition order.
    let ss: f64 = r.iter().map(|v| v * v).sum();
    if n > 8 && ss > 0.0 {
        let d = r.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum::<f64>() / ss;
        let z = (d - 2.0) / (4.0 / n as f64).sqrt();
        push("durbin_watson", "order", d, normal_sf(-z), true);
        let h = 10.min(n / 5).max(1);
        let mean = r.iter().sum::<f64>() / n as f64;
        let c0: f64 = r.iter().map(|v| (v - mean).powi(2)).sum();
        let mut q = 0.0;
        for lag in 1..=h {
            let ck: f64 = (lag..n).map(|t| (r[t] - mean) * (r[t - lag] - mean)).sum();
            q += (ck / c0).powi(2) / (n - lag) as f64;
        }
        q *= (n * (n + 2)) as f64;
        push("ljung_box", "order", q, chi2_sf(q, h as f64), true);
    }
    // Loading against unloading.
    if experiment.has_direction {
        let load: Vec<f64> = (0..n).filter(|&i| row(i).direction == Some(Direction::Load)).map(|i| r[i]).collect();
        let unload: Vec<f64> = (0..n).filter(|&i| row(i).direction == Some(Direction::Unload)).map(|i| r[i]).collect();
        if load.len() >= 3 && unload.len() >= 3 {
            let stat = |v: &[f64]| {
                let m = v.iter().sum::<f64>() / v.len() as f64;
                (m, v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64)
            };
            let ((ma, va), (mb, vb)) = (stat(&load), stat(&unload));
            let (na, nb) = (load.len() as f64, unload.len() as f64);
            let se2 = va / na + vb / nb;
            if se2 > 0.0 {
                let t = (ma - mb) / se2.sqrt();
                let dof = se2 * se2 / ((va / na).powi(2) / (na - 1.0) + (vb / nb).powi(2) / (nb - 1.0));
                push("branch", "direction", t, t_two_sided(t, dof), true);
            }
        }
    }
    // Lack of fit over replicated points (same mode/design, x, direction and cycle).
    let key = |i: usize| {
        let w = row(i);
        format!("{}|{:e}|{:?}|{:?}", stratum(i), w.x, w.direction, w.cycle)
    };
    let mut keys: Vec<String> = (0..n).map(key).collect();
    keys.sort();
    keys.dedup();
    let m = keys.len();
    if m < n && m > k {
        let mut ss_pe = 0.0;
        for kk in &keys {
            let g: Vec<f64> = (0..n).filter(|&i| &key(i) == kk).map(|i| r[i]).collect();
            let mean = g.iter().sum::<f64>() / g.len() as f64;
            ss_pe += g.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
        }
        if ss_pe > 0.0 {
            let f = ((ss - ss_pe) / (m - k) as f64) / (ss_pe / (n - m) as f64);
            push("lack_of_fit", "replicates", f, f_sf(f, (m - k) as f64, (n - m) as f64), true);
        }
    }
    if let Some(sd) = noise_sd
        && sd > 0.0
        && n > k
    {
        let chi2 = ss / (sd * sd);
        let nu = (n - k) as f64;
        push("reduced_chi2", "all", chi2 / nu, chi2_sf(chi2, nu), true);
    }
    // Breusch–Pagan (Koenker): r² on [1, ŷ].
    if n > 5 && ss > 0.0 {
        let e2: Vec<f64> = r.iter().map(|v| v * v).collect();
        let (mx, my) = (pred.iter().sum::<f64>() / n as f64, e2.iter().sum::<f64>() / n as f64);
        let sxy: f64 = pred.iter().zip(&e2).map(|(x, y)| (x - mx) * (y - my)).sum();
        let sxx: f64 = pred.iter().map(|x| (x - mx).powi(2)).sum();
        let syy: f64 = e2.iter().map(|y| (y - my).powi(2)).sum();
        if sxx > 0.0 && syy > 0.0 {
            let lm = n as f64 * sxy * sxy / (sxx * syy);
            push("breusch_pagan", "predicted", lm, chi2_sf(lm, 1.0), false);
        }
    }
    let fam: Vec<usize> = (0..out.len()).filter(|&i| out[i].in_family).collect();
    let adj = holm(&fam.iter().map(|&i| out[i].p_value).collect::<Vec<_>>());
    for (a, &i) in adj.iter().zip(&fam) {
        out[i].p_adjusted = *a;
    }
    out
}

/// Whether any test of the family rejects at level `alpha` after Holm's adjustment.
pub fn rejects(diagnostics: &[Diagnostic], alpha: f64) -> bool {
    diagnostics.iter().any(|d| d.in_family && d.p_adjusted < alpha)
}
