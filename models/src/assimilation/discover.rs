//! The discovery pipeline: what does the baseline get wrong, which extension explains it, and
//! how much better does the extended model predict rows it never saw?
//!
//! 1. Hold out every 4th row in file order (index `i % 4 == 3`); nothing below uses them except
//!    the reported held-out errors.
//! 2. Fit the baseline (multi-start Levenberg–Marquardt) on the training rows.
//! 3. Diagnostics on its residuals (Holm family at `alpha`).
//! 4. Score tests of every applicable extension at its null.
//! 5. Refit the applicable extensions in the order of their score tests — all of them by
//!    default (the library is small), or the best `max_refits` — each from its null and spread
//!    starts, nuisance parameters from their grid.
//! 6. For each: AICc, the likelihood ratio against the baseline with its reference
//!    (`χ²(k)`; `½χ²₀ + ½χ²₁` on a boundary; with a nuisance parameter, a parametric bootstrap
//!    of the fitted baseline calibrating a scaled `χ²`), blocked cross-validation (five folds
//!    of contiguous explanatory-variable blocks per stratum, so the end blocks extrapolate;
//!    for a structural model each fold's refit is linearized at the full fit, see
//!    `linearized_cv_rmse`).
//! 7. Supported: Holm-adjusted p below `alpha` and ΔAICc ≤ −10. None supported and no
//!    diagnostic rejects: `none`; none supported but a diagnostic rejects: `unexplained`.
//! 8. The simplest supported candidate within 2 AICc units of the best must pass the post-checks — its residuals pass the
//!    diagnostics, its new parameters are identifiable (finite standard errors, no poorly
//!    determined combination, not at a bound), and it cross-validates better than the
//!    baseline — or the verdict is `unexplained`. Other supported candidates as simple, within 2
//!    AICc units and passing the post-checks too, make the verdict `ambiguous`.

use super::bending::BendingModel;
use super::diagnostics::{Diagnostic, diagnose, rejects};
use super::error::AssimilationError;
use super::experiment::Experiment;
use super::extension::Extension;
use super::fit::{Fit, bounds, fit, starts};
use super::model::{ModelSpec, Response, RowFailure, response_for, scales_for};
use super::screening::{NUISANCE_GRID, Score, score_test};
use super::stats::{chi2_sf, holm};
use crate::io::progress_bar;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{RngCore, SeedableRng};
use std::sync::Arc;

/// Options of [`discover`].
#[derive(Clone, Debug)]
pub struct DiscoverOptions {
    /// Noise standard deviation of the response (SI), if known.
    pub noise_sd: Option<f64>,
    /// Poisson ratio of the soft material (held fixed).
    pub nu: f64,
    /// Coupon kinematics.
    pub incompressible: bool,
    /// Seed of the parametric bootstrap.
    pub seed: u64,
    /// Family-wise level of the diagnostics and of the candidate tests.
    pub alpha: f64,
    /// Bootstrap replicates for nuisance-parameter candidates.
    pub bootstrap: usize,
    /// The library to screen (default: all of [`Extension::ALL`] that apply).
    pub library: Vec<Extension>,
    /// Modulus (Pa) to start bending fits from.
    pub start_e_pa: f64,
    /// Refit only this many candidates, the best by their score tests (`None`: every
    /// applicable one — cheap for coupons; a structural model may want 3).
    pub max_refits: Option<usize>,
    /// Try compound causes (pairs of extensions) when the best single one leaves structure.
    pub compounds: bool,
}

impl Default for DiscoverOptions {
    fn default() -> Self {
        DiscoverOptions {
            noise_sd: None,
            nu: 0.499,
            incompressible: true,
            seed: 0,
            alpha: 0.01,
            bootstrap: 40,
            library: Extension::ALL.to_vec(),
            start_e_pa: 0.22e6,
            max_refits: None,
            compounds: true,
        }
    }
}

/// The verdict.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// One extension explains the discrepancy.
    Explained,
    /// No detectable discrepancy.
    None,
    /// A discrepancy no library extension explains.
    Unexplained,
    /// Several extensions explain it equally well.
    Ambiguous,
}

impl Verdict {
    /// The `report.json` word.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Explained => "explained",
            Verdict::None => "none",
            Verdict::Unexplained => "unexplained",
            Verdict::Ambiguous => "ambiguous",
        }
    }
}

/// A refitted candidate: one extension, or two (a compound cause).
#[derive(Clone, Debug)]
pub struct Candidate {
    /// The extension (the first of a compound).
    pub extension: Extension,
    /// The second extension of a compound.
    pub second: Option<Extension>,
    /// A compound's likelihood-ratio reference: the single candidate it extends (the better
    /// fitting of its two parts), and the compound's AICc minus that candidate's.
    pub nested_in: Option<(Extension, f64)>,
    /// The training-RMSE reduction (SI) each cause accounts for: a single candidate's is the
    /// baseline's RMSE minus its own; a compound's splits its reduction symmetrically,
    /// `½[(RMSE₀ − RMSE_A) + (RMSE_B − RMSE_AB)]` for `A`, so the two add up to the whole.
    pub contributions: Vec<(Extension, f64)>,
    /// Its fit.
    pub fit: Fit,
    /// AICc.
    pub aicc: f64,
    /// AICc minus the baseline's.
    pub delta_aicc: f64,
    /// Blocked cross-validation RMSE (SI).
    pub cv_rmse: f64,
    /// Likelihood-ratio statistic against the baseline.
    pub lr: f64,
    /// Its p-value (before adjustment).
    pub p_value: f64,
    /// Holm-adjusted over the candidates.
    pub p_adjusted: f64,
    /// How the p-value was referred (`chi2`, `boundary_mixture`, `bootstrap`).
    pub reference: &'static str,
    /// Diagnostics of its residuals.
    pub diagnostics: Vec<Diagnostic>,
    /// Post-check failures (empty when it passes).
    pub post_check_failures: Vec<String>,
}

impl Candidate {
    /// Its causes (one, or two for a compound).
    pub fn causes(&self) -> Vec<Extension> {
        std::iter::once(self.extension).chain(self.second).collect()
    }

    /// Its report name (`gent`, or `gent+mooney_rivlin` for a compound).
    pub fn name(&self) -> String {
        match self.second {
            None => self.extension.name().into(),
            Some(b) => format!("{}+{b}", self.extension),
        }
    }
}

/// The result of [`discover`].
#[derive(Clone, Debug)]
pub struct Discovery {
    /// The measured responses (SI).
    pub y: Vec<f64>,
    /// Training rows.
    pub train: Vec<usize>,
    /// Held-out rows.
    pub heldout: Vec<usize>,
    /// Baseline fit.
    pub baseline: Fit,
    /// Baseline blocked-CV RMSE.
    pub baseline_cv_rmse: f64,
    /// Baseline AICc.
    pub baseline_aicc: f64,
    /// Diagnostics of the baseline residuals.
    pub diagnostics: Vec<Diagnostic>,
    /// Score tests.
    pub scores: Vec<Score>,
    /// Extensions not screened, with the reason.
    pub skipped: Vec<(Extension, String)>,
    /// Refitted candidates, best AICc first.
    pub candidates: Vec<Candidate>,
    /// The verdict.
    pub verdict: Verdict,
    /// The cause(s) (empty unless explained or ambiguous).
    pub cause: Vec<Extension>,
    /// Index into `candidates` of the extended model (the best supported one).
    pub extended: Option<usize>,
    /// Notes on the decision, in sentences.
    pub notes: Vec<String>,
    /// The noise s.d. used (SI), if given.
    pub noise_sd: Option<f64>,
}

/// Training rows: `i % 4 != 3`.
pub fn training_rows(n: usize) -> Vec<usize> {
    (0..n).filter(|i| i % 4 != 3).collect()
}

/// Held-out rows: `i % 4 == 3`.
pub fn heldout_rows(n: usize) -> Vec<usize> {
    (0..n).filter(|i| i % 4 == 3).collect()
}

fn row_error(experiment: &Experiment, model: &str, f: RowFailure) -> AssimilationError {
    AssimilationError::Row {
        file: experiment.file.clone(),
        line: experiment.rows.get(f.row).map_or(0, |r| r.line),
        model: model.to_string(),
        message: f.message,
    }
}

fn fit_error(experiment: &Experiment, model: &str, e: Result<AssimilationError, RowFailure>) -> AssimilationError {
    match e {
        Ok(e) => e,
        Err(f) => row_error(experiment, model, f),
    }
}

/// AICc with known (`sigma2`) or unknown noise.
fn aicc(rss: f64, n: usize, k: usize, sigma2: Option<f64>) -> f64 {
    let (n_f, k_f) = (n as f64, k as f64);
    let fit_term = match sigma2 {
        Some(s2) => rss / s2,
        None => n_f * (rss / n_f).ln(),
    };
    let corr = if n > k + 1 { 2.0 * k_f * (k_f + 1.0) / (n_f - k_f - 1.0) } else { f64::INFINITY };
    fit_term + 2.0 * k_f + corr
}

fn lr_stat(rss0: f64, rss1: f64, n: usize, sigma2: Option<f64>) -> f64 {
    match sigma2 {
        Some(s2) => ((rss0 - rss1) / s2).max(0.0),
        None => (n as f64 * (rss0 / rss1).ln()).max(0.0),
    }
}

/// Five blocked folds: contiguous blocks of the explanatory variable within each stratum.
fn folds(experiment: &Experiment, train: &[usize], k: usize) -> Vec<Vec<usize>> {
    let stratum = |i: usize| {
        let r = &experiment.rows[i];
        format!("{:?}|{:?}|{:?}", r.mode.map(|m| m.name()), r.design, r.trial)
    };
    let mut keys: Vec<String> = train.iter().map(|&i| stratum(i)).collect();
    keys.sort();
    keys.dedup();
    let mut out = vec![Vec::new(); k];
    for key in keys {
        let mut idx: Vec<usize> = train.iter().copied().filter(|&i| stratum(i) == key).collect();
        idx.sort_by(|&a, &b| experiment.rows[a].x.total_cmp(&experiment.rows[b].x).then(a.cmp(&b)));
        let m = idx.len();
        for (rank, i) in idx.into_iter().enumerate() {
            out[rank * k / m.max(1)].push(i);
        }
    }
    out.into_iter().filter(|f| !f.is_empty()).collect()
}

struct Ctx<'a> {
    experiment: &'a Experiment,
    y: &'a [f64],
    bending: Option<&'a Arc<dyn BendingModel>>,
}

impl Ctx<'_> {
    fn response(&self, spec: ModelSpec) -> Result<Arc<dyn Response>, AssimilationError> {
        self.response_with(spec, self.bending)
    }

    /// The response of `spec` through `bending` (a model of the candidate's own, or the shared one).
    fn response_with(
        &self,
        spec: ModelSpec,
        bending: Option<&Arc<dyn BendingModel>>,
    ) -> Result<Arc<dyn Response>, AssimilationError> {
        let name = spec.name();
        response_for(spec, self.experiment, bending).map_err(|f| row_error(self.experiment, &name, f))
    }

    fn starts_for(&self, spec: &ModelSpec, ln_e: f64, costly: bool) -> Vec<Vec<f64>> {
        let params = spec.params();
        match params.iter().position(|p| p.nuisance) {
            Some(c) => {
                let mut out = Vec::new();
                for &v in &NUISANCE_GRID {
                    let mut z: Vec<f64> = params.iter().map(|p| p.null).collect();
                    z[0] = ln_e;
                    z[c] = v;
                    // The tested parameter starts inside its box.
                    let (lo, hi) = bounds(spec);
                    z[1] = lo[1] + 0.1 * (hi[1].min(lo[1] + 10.0) - lo[1]);
                    out.push(z);
                }
                out
            }
            // A structural model starts from the null only: its extensions are near-linear
            // there, and spread starts mostly find loads the structure cannot carry.
            None => starts(spec, ln_e, if params.len() > 1 && !costly { 3 } else { 0 }),
        }
    }

    /// Starts of a refit: those of [`Ctx::starts_for`], the screening's local fit (kept inside
    /// the box), and a coarse grid over the extension's nonlinear parameters. A costly
    /// (structural) model runs Levenberg–Marquardt from the two starts with the smallest
    /// residual (one evaluation each; the null's is the baseline's), so that a refit whose
    /// null sits far from the optimum still reaches it.
    fn refit_starts(
        &self,
        spec: &ModelSpec,
        response: &Arc<dyn Response>,
        baseline: &Fit,
        local: Option<&[f64]>,
        train: &[usize],
    ) -> Vec<Vec<f64>> {
        let ln_e = baseline.z[0];
        let mut out = self.starts_for(spec, ln_e, response.costly());
        let (lo, hi) = response.bounds();
        let inside = |z: &[f64]| -> Vec<f64> {
            z.iter()
                .enumerate()
                .map(|(k, &v)| {
                    let margin = 1e-3 * (hi[k].min(lo[k] + 1e6) - lo[k]);
                    v.clamp(lo[k] + margin, hi[k] - margin)
                })
                .collect()
        };
        if let Some(z) = local
            && z.iter().all(|v| v.is_finite())
        {
            out.push(inside(z));
        }
        let Some(ext) = spec.extension else { return out };
        let mut null: Vec<f64> = spec.params().iter().map(|p| p.null).collect();
        null[0] = ln_e;
        for point in coarse_grid(ext, hi[1]) {
            let mut z = null.clone();
            for (k, v) in point {
                z[k] = v;
            }
            out.push(inside(&z));
        }
        if !response.costly() || out.len() <= 2 {
            return out;
        }
        // One evaluation per start; the null is the baseline's fit.
        let mut ranked: Vec<(f64, Vec<f64>)> = vec![(baseline.rss, out[0].clone())];
        let mut pred = vec![0.0; response.n_rows()];
        for z in &out[1..] {
            if response.evaluate(z, &mut pred, None).is_ok() {
                let rss: f64 = train.iter().map(|&i| (self.y[i] - pred[i]).powi(2)).sum();
                if rss.is_finite() {
                    ranked.push((rss, z.clone()));
                }
            }
        }
        ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
        ranked.into_iter().take(2).map(|(_, z)| z).collect()
    }

    fn fit_rows(
        &self,
        response: &Arc<dyn Response>,
        rows: &[usize],
        starts: &[Vec<f64>],
        y: &[f64],
    ) -> Result<Fit, AssimilationError> {
        let name = response.name();
        fit(response, y, rows, starts).map_err(|e| fit_error(self.experiment, &name, e))
    }

    /// Blocked cross-validation RMSE: each fold refitted without its rows from the full fit
    /// `full` — by Levenberg–Marquardt, or, for a costly (structural) model, by one
    /// Gauss–Newton step with the full fit's Jacobian (a linearized refit that needs no solves;
    /// the fold's perturbation of an optimum is small, so the step lands where the refit would
    /// to first order).
    fn cv_rmse(&self, response: &Arc<dyn Response>, folds: &[Vec<usize>], train: &[usize], full: &Fit) -> f64 {
        if response.costly() {
            return linearized_cv_rmse(response, full, self.y, folds, train);
        }
        let start = &full.z;
        let mut sse = 0.0;
        let mut count = 0usize;
        for fold in folds {
            let rows: Vec<usize> = train.iter().copied().filter(|i| !fold.contains(i)).collect();
            let Ok(f) = fit(response, self.y, &rows, &[start.to_vec()]) else { return f64::INFINITY };
            for &i in fold {
                sse += (self.y[i] - f.predictions[i]).powi(2);
                count += 1;
            }
        }
        (sse / count.max(1) as f64).sqrt()
    }
}

/// Coarse grid points over an extension's nonlinear parameters (fit variable index and value;
/// the others stay at their nulls), `hi1` the upper bound of its first parameter: strain
/// stiffening at `J_m` of about 7 and 2.5, Yeoh and Ogden curvatures either way, a
/// second-invariant share of 20% and 50%, a threshold at 15% and 40% of its range. Linear
/// effects (gains and offsets) need none: the local fit is their optimum to first order.
fn coarse_grid(ext: Extension, hi1: f64) -> Vec<Vec<(usize, f64)>> {
    match ext {
        Extension::Gent | Extension::Deadband => vec![vec![(1, 0.15 * hi1)], vec![(1, 0.4 * hi1)]],
        Extension::Yeoh => vec![vec![(2, 0.2)], vec![(2, 0.6)], vec![(1, -0.3), (2, 0.5)]],
        Extension::Ogden => vec![vec![(1, 1.5)], vec![(1, 4.0)], vec![(1, -0.8)]],
        Extension::MooneyRivlin => vec![vec![(1, 0.2)], vec![(1, 0.5)]],
        _ => vec![],
    }
}

/// Cross-validation by linearized refits: for each fold, the least-squares step `δ` of
/// `J_R δ ≈ y_R − ŷ_R` over the remaining rows `R` (the full fit's Jacobian and predictions),
/// kept inside the bounds, predicts the fold's rows as `ŷ + J δ`.
fn linearized_cv_rmse(
    response: &Arc<dyn Response>,
    full: &Fit,
    y: &[f64],
    folds: &[Vec<usize>],
    train: &[usize],
) -> f64 {
    let k = full.z.len();
    let (lo, hi) = response.bounds();
    let mut sse = 0.0;
    let mut count = 0usize;
    for fold in folds {
        let rows: Vec<usize> = train.iter().copied().filter(|i| !fold.contains(i)).collect();
        let j = nalgebra::DMatrix::from_fn(rows.len(), k, |a, c| full.jacobian[rows[a] * k + c]);
        let r = nalgebra::DVector::from_iterator(rows.len(), rows.iter().map(|&i| y[i] - full.predictions[i]));
        let svd = j.svd(true, true);
        let tol = svd.singular_values.max() * 1e-10;
        let Ok(step) = svd.solve(&r, tol) else { return f64::INFINITY };
        let delta: Vec<f64> = (0..k).map(|c| (full.z[c] + step[c]).clamp(lo[c], hi[c]) - full.z[c]).collect();
        for &i in fold {
            let pred = full.predictions[i] + (0..k).map(|c| full.jacobian[i * k + c] * delta[c]).sum::<f64>();
            sse += (y[i] - pred).powi(2);
            count += 1;
        }
    }
    (sse / count.max(1) as f64).sqrt()
}

/// `f` over `items` on `threads` threads (in order when 1), results in item order. Items of
/// one lane (`lane(item)`, e.g. those sharing a model and its solver state) run in order on
/// one thread; lanes are divided by an atomic counter, so what each item computes does not
/// depend on the threads.
fn lane_map<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    lane: impl Fn(usize, &T) -> usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    // Counting finished items only: what each computes does not depend on the bar.
    let bar = progress_bar(items.len() as u64, "discover");
    let f = |item: &T| {
        let r = f(item);
        bar.inc(1);
        r
    };
    if threads <= 1 || items.len() <= 1 {
        let out = items.iter().map(f).collect();
        bar.finish_and_clear();
        return out;
    }
    let mut lanes: Vec<(usize, Vec<usize>)> = Vec::new();
    for (k, item) in items.iter().enumerate() {
        let l = lane(k, item);
        match lanes.iter_mut().find(|(id, _)| *id == l) {
            Some((_, v)) => v.push(k),
            None => lanes.push((l, vec![k])),
        }
    }
    // The longest lanes first, so the last to finish is short.
    lanes.sort_by_key(|(id, v)| (std::cmp::Reverse(v.len()), *id));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: std::sync::Mutex<Vec<Option<R>>> = std::sync::Mutex::new((0..items.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..threads.min(lanes.len()) {
            scope.spawn(|| {
                loop {
                    let q = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    if q >= lanes.len() {
                        break;
                    }
                    for &k in &lanes[q].1 {
                        let r = f(&items[k]);
                        if let Ok(mut v) = results.lock() {
                            v[k] = Some(r);
                        }
                    }
                }
            });
        }
    });
    bar.finish_and_clear();
    results.into_inner().unwrap_or_default().into_iter().map(|r| r.expect("every item ran")).collect()
}

/// The lane of a candidate of a costly model: extensions that keep the baseline's law share
/// its model (lane 0: warm from the baseline fit, in order), each law has a model of its own.
fn law_lane(k: usize, ext: Extension) -> usize {
    if ext.changes_law() { k + 1 } else { 0 }
}

/// Standard normal draws (Box–Muller) from a seeded generator.
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u = ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let v = ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
}

/// Runs the discovery pipeline on `experiment` (which must have a response column).
///
/// # Errors
/// Missing responses, too few rows, or a model failing at a row (named by its line).
pub fn discover(
    experiment: &Experiment,
    bending: Option<&Arc<dyn BendingModel>>,
    options: &DiscoverOptions,
) -> Result<Discovery, AssimilationError> {
    let y = experiment.responses()?;
    let n = y.len();
    if n < 12 {
        return Err(AssimilationError::File {
            file: experiment.file.clone(),
            message: format!("{n} data rows; discovery needs at least 12 (a quarter is held out)"),
        });
    }
    let train = training_rows(n);
    let heldout = heldout_rows(n);
    let ctx = Ctx { experiment, y: &y, bending };
    let sigma2_known = options.noise_sd.map(|s| s * s);
    // Baseline: a first fit fixes the data scales, a second fits with them.
    let provisional = scales_for(experiment, options.start_e_pa, options.nu);
    let mut spec = ModelSpec {
        extension: None,
        second: None,
        nu: options.nu,
        incompressible: options.incompressible,
        scales: provisional,
    };
    let ln_e0 = initial_ln_e(&ctx, &spec, &train, options)?;
    let base_resp = ctx.response(spec.clone())?;
    let baseline = ctx.fit_rows(&base_resp, &train, &[vec![ln_e0]], &y)?;
    spec.scales = scales_for(experiment, baseline.z[0].exp(), options.nu);
    let base_resp = ctx.response(spec.clone())?;
    let baseline = ctx.fit_rows(&base_resp, &train, std::slice::from_ref(&baseline.z), &y)?;
    let nt = train.len();
    let sigma2 = sigma2_known.unwrap_or(baseline.rss / (nt - 1) as f64);
    let r0 = baseline.residuals(&y, &train);
    let p0: Vec<f64> = train.iter().map(|&i| baseline.predictions[i]).collect();
    let diagnostics = diagnose(experiment, &train, &r0, &p0, 1, options.noise_sd);
    let folds = folds(experiment, &train, 5);
    let baseline_cv_rmse = ctx.cv_rmse(&base_resp, &folds, &train, &baseline);
    let baseline_aicc = aicc(baseline.rss, nt, 1, sigma2_known);
    let mut notes = Vec::new();
    let mut skipped = Vec::new();
    let mut scores = Vec::new();
    let mut candidates = Vec::new();
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    // Screening: a score test of every applicable extension at its null. A costly (structural)
    // model screens and refits the candidates on two threads: each law's candidate with a
    // model of its own, the others in order on the baseline's (so no candidate's solves, or
    // results, depend on the threads).
    let mut applicable = Vec::new();
    for &ext in &options.library {
        match ext.applicability(experiment) {
            Err(why) => skipped.push((ext, why.to_string())),
            Ok(()) => applicable.push(ext),
        }
    }
    let costly = base_resp.costly();
    let threads = if costly { 2 } else { 1 };
    let mut responses = Vec::new();
    for &ext in &applicable {
        let cspec = spec.with(Some(ext));
        let own = if costly && ext.changes_law() { bending.and_then(|m| m.fresh()) } else { None };
        responses.push((ext, cspec.clone(), ctx.response_with(cspec, own.as_ref().or(bending))?));
    }
    let tests = lane_map(
        &responses,
        threads,
        |k, r| law_lane(k, r.0),
        |(ext, _, resp)| score_test(*ext, &baseline, resp, &y, &train, sigma2),
    );
    let mut screened = Vec::new();
    for ((ext, cspec, resp), test) in responses.into_iter().zip(tests) {
        let (p, stat, local) = match test {
            Some(s) => {
                let ps = (s.p_value, s.statistic, s.local_fit.clone());
                scores.push(s);
                ps
            }
            None => (1.0, 0.0, None),
        };
        screened.push((ext, cspec, resp, p, stat, local));
    }
    // Refits of the best-scored candidates (all of them unless `max_refits` limits it).
    // Ties in p (tails below the smallest double) go to the larger statistic.
    screened.sort_by(|a, b| a.3.total_cmp(&b.3).then(b.4.total_cmp(&a.4)).then(a.0.cmp(&b.0)));
    let keep = options.max_refits.unwrap_or(screened.len()).min(screened.len());
    for (ext, _, _, p, _, _) in &screened[keep..] {
        skipped.push((*ext, format!("not refitted: its score test (p = {p:.2e}) ranks below the {keep} refitted")));
    }
    screened.truncate(keep);
    let fits = lane_map(
        &screened,
        threads,
        |_, c| law_lane(c.0 as usize, c.0),
        |(_, cspec, resp, _, _, local)| {
            let starts = ctx.refit_starts(cspec, resp, &baseline, local.as_deref(), &train);
            ctx.fit_rows(resp, &train, &starts, &y)
        },
    );
    for ((ext, cspec, resp, _, _, _), fit) in screened.into_iter().zip(fits) {
        let fit = match fit {
            Ok(f) => f,
            Err(e) => {
                skipped.push((ext, format!("refit failed: {e}")));
                continue;
            }
        };
        let k = cspec.n_params();
        let a = aicc(fit.rss, nt, k, sigma2_known);
        let lr = lr_stat(baseline.rss, fit.rss, nt, sigma2_known);
        let n_tested = ext.n_tested() as f64;
        let has_nuisance = ext.params().iter().any(|p| p.nuisance);
        let (mut p, mut reference) = if ext.boundary_null() && n_tested == 1.0 {
            (0.5 * chi2_sf(lr, 1.0), "boundary_mixture")
        } else {
            (chi2_sf(lr, n_tested), "chi2")
        };
        if has_nuisance {
            let bonferroni = (p * NUISANCE_GRID.len() as f64).min(1.0);
            p = bonferroni;
            reference = "boundary_mixture_grid";
            if options.bootstrap > 0 && bonferroni < 0.5 && bonferroni > options.alpha * 1e-3 {
                p = bootstrap_p(
                    &ctx,
                    &baseline,
                    &base_resp,
                    &resp,
                    &cspec,
                    &train,
                    lr,
                    sigma2,
                    sigma2_known,
                    options.bootstrap,
                    &mut rng,
                );
                reference = "bootstrap";
            }
        }
        let rr = fit.residuals(&y, &train);
        let pr: Vec<f64> = train.iter().map(|&i| fit.predictions[i]).collect();
        let diags = diagnose(experiment, &train, &rr, &pr, k, options.noise_sd);
        let cv = ctx.cv_rmse(&resp, &folds, &train, &fit);
        let removed = baseline.rmse(&y, &train) - fit.rmse(&y, &train);
        candidates.push(Candidate {
            extension: ext,
            second: None,
            nested_in: None,
            contributions: vec![(ext, removed)],
            fit,
            aicc: a,
            delta_aicc: a - baseline_aicc,
            cv_rmse: cv,
            lr,
            p_value: p,
            p_adjusted: 1.0,
            reference,
            diagnostics: diags,
            post_check_failures: Vec::new(),
        });
    }
    let adj = holm(&candidates.iter().map(|c| c.p_value).collect::<Vec<_>>());
    for (c, a) in candidates.iter_mut().zip(adj) {
        c.p_adjusted = a;
    }
    for c in &mut candidates {
        c.post_check_failures = post_checks(c, baseline_cv_rmse, options.alpha);
    }
    candidates.sort_by(|a, b| a.aicc.total_cmp(&b.aicc).then(a.extension.cmp(&b.extension)));
    let detected = rejects(&diagnostics, options.alpha);
    let supported: Vec<usize> = (0..candidates.len())
        .filter(|&i| candidates[i].p_adjusted < options.alpha && candidates[i].delta_aicc <= -10.0)
        .collect();
    let (mut verdict, mut cause, mut extended) = if supported.is_empty() {
        if detected {
            notes.push("the residual diagnostics reject the baseline, but no library extension is supported (ΔAICc ≤ −10 and an adjusted p below the level)".into());
            (Verdict::Unexplained, vec![], None)
        } else {
            notes.push("no diagnostic rejects the baseline and no extension is supported".into());
            (Verdict::None, vec![], None)
        }
    } else {
        select(&candidates, &supported, &mut notes)
    };
    // Compound causes: when the best supported single extension still leaves structured
    // residuals, pairs of the best-supported candidates are refitted; a pair replaces the
    // single verdict only when its second effect earns its place.
    let structured = supported.first().is_some_and(|_| {
        let best = best_single(&candidates, &supported);
        verdict == Verdict::Unexplained && rejects(&candidates[best].diagnostics, options.alpha)
    });
    if options.compounds && structured {
        let ctx_c =
            CompoundCtx { ctx: &ctx, spec: &spec, train: &train, folds: &folds, baseline: &baseline, sigma2_known };
        let mut compounds = compound_candidates(&ctx_c, &candidates, &supported, options, &mut skipped);
        let adj = holm(&compounds.iter().map(|c| c.p_value).collect::<Vec<_>>());
        for (c, a) in compounds.iter_mut().zip(adj) {
            c.p_adjusted = a;
        }
        for c in &mut compounds {
            c.post_check_failures = post_checks(c, baseline_cv_rmse, options.alpha);
            let (inner, d_aicc) = c.nested_in.expect("compounds name their nested single");
            if let Some(single) = candidates.iter().find(|s| s.second.is_none() && s.extension == inner) {
                if !(c.cv_rmse < single.cv_rmse) {
                    c.post_check_failures.push(format!("it does not cross-validate better than {inner} alone"));
                }
                if !(d_aicc <= -10.0) {
                    c.post_check_failures.push(format!(
                        "its second effect buys {d_aicc:.1} AICc units over {inner} alone (needs ≤ −10)"
                    ));
                }
            }
        }
        compounds.sort_by(|a, b| a.aicc.total_cmp(&b.aicc).then(a.extension.cmp(&b.extension)));
        let ok: Vec<usize> = (0..compounds.len())
            .filter(|&i| compounds[i].p_adjusted < options.alpha && compounds[i].post_check_failures.is_empty())
            .collect();
        if let Some(&top) = ok.first() {
            // The simplest passing pair within 2 AICc units of the best, as for single causes.
            let k = ok
                .iter()
                .filter(|&&i| compounds[i].aicc - compounds[top].aicc < 2.0)
                .map(|&i| compounds[i].fit.z.len())
                .min()
                .unwrap_or(0);
            let first = ok
                .iter()
                .copied()
                .find(|&i| compounds[i].aicc - compounds[top].aicc < 2.0 && compounds[i].fit.z.len() == k)
                .unwrap_or(top);
            let best = &compounds[first];
            let alts: Vec<usize> = ok
                .iter()
                .copied()
                .filter(|&i| {
                    i != first && compounds[i].aicc - compounds[top].aicc < 2.0 && compounds[i].fit.z.len() == k
                })
                .collect();
            let mut names = best.causes();
            for &i in &alts {
                for e in compounds[i].causes() {
                    if !names.contains(&e) {
                        names.push(e);
                    }
                }
            }
            let shares: Vec<String> = best
                .contributions
                .iter()
                .map(|(e, r)| format!("{e} {:.3e}", r / experiment.response_unit.to_si))
                .collect();
            notes.push(format!(
                "no single extension leaves noise-like residuals; {} together do (their second effect lowers the AICc by {:.1} against {} alone and passes the post-checks; training-RMSE reduction by cause, in {}: {})",
                best.causes().iter().map(|e| e.name()).collect::<Vec<_>>().join(" and "),
                -best.nested_in.map_or(0.0, |n| n.1),
                best.nested_in.map_or("?".to_string(), |n| n.0.to_string()),
                experiment.response_unit.unit,
                shares.join(", ")
            ));
            verdict = if alts.is_empty() { Verdict::Explained } else { Verdict::Ambiguous };
            if !alts.is_empty() {
                notes.push(format!(
                    "{} also fit within 2 AICc units and pass the post-checks; the data cannot separate them",
                    alts.iter().map(|&i| compounds[i].name()).collect::<Vec<_>>().join(", ")
                ));
            }
            cause = names;
            extended = Some(best.name());
        } else if !compounds.is_empty() {
            notes.push(format!(
                "no pair of extensions explains it either ({})",
                compounds
                    .iter()
                    .map(|c| format!(
                        "{}: {}",
                        c.name(),
                        if c.post_check_failures.is_empty() {
                            "not significant".to_string()
                        } else {
                            c.post_check_failures.join("; ")
                        }
                    ))
                    .collect::<Vec<_>>()
                    .join("; ")
            ));
        }
        candidates.extend(compounds);
        candidates.sort_by(|a, b| a.aicc.total_cmp(&b.aicc).then(a.extension.cmp(&b.extension)));
    }
    let extended = extended.and_then(|name| candidates.iter().position(|c| c.name() == name));
    Ok(Discovery {
        y,
        train,
        heldout,
        baseline,
        baseline_cv_rmse,
        baseline_aicc,
        diagnostics,
        scores,
        skipped,
        candidates,
        verdict,
        cause,
        extended,
        notes,
        noise_sd: options.noise_sd,
    })
}

/// The single candidate the selection rule picks among the supported ones: the simplest within
/// 2 AICc units of the best (an extra parameter that buys less than 2 units is not supported
/// by the data, Burnham & Anderson).
fn best_single(candidates: &[Candidate], supported: &[usize]) -> usize {
    let best_aicc = candidates[supported[0]].aicc;
    let within: Vec<usize> = supported.iter().copied().filter(|&i| candidates[i].aicc - best_aicc < 2.0).collect();
    let k_min = within.iter().map(|&i| candidates[i].fit.z.len()).min().unwrap_or(0);
    within.iter().copied().find(|&i| candidates[i].fit.z.len() == k_min).unwrap_or(supported[0])
}

/// The verdict among single candidates (`supported` not empty), with the extended model's name.
fn select(
    candidates: &[Candidate],
    supported: &[usize],
    notes: &mut Vec<String>,
) -> (Verdict, Vec<Extension>, Option<String>) {
    let best_aicc = candidates[supported[0]].aicc;
    let within: Vec<usize> = supported.iter().copied().filter(|&i| candidates[i].aicc - best_aicc < 2.0).collect();
    let k_min = within.iter().map(|&i| candidates[i].fit.z.len()).min().unwrap_or(0);
    let best = best_single(candidates, supported);
    let b = &candidates[best];
    if best != supported[0] {
        notes.push(format!(
            "{} is chosen over {}: it has fewer parameters and its AICc is within 2 units",
            b.extension, candidates[supported[0]].extension
        ));
    }
    if !b.post_check_failures.is_empty() {
        notes.push(format!(
            "the best-supported extension, {}, fails its post-checks ({}), so the discrepancy stays unexplained by one extension",
            b.extension,
            b.post_check_failures.join("; ")
        ));
        return (Verdict::Unexplained, vec![], None);
    }
    let alts: Vec<usize> = within
        .iter()
        .copied()
        .filter(|&i| i != best && candidates[i].fit.z.len() == k_min && candidates[i].post_check_failures.is_empty())
        .collect();
    if alts.is_empty() {
        return (Verdict::Explained, vec![b.extension], Some(b.name()));
    }
    let mut cause = vec![b.extension];
    cause.extend(alts.iter().map(|&i| candidates[i].extension));
    notes.push(format!(
        "{} fit within 2 AICc units of each other with as many parameters and pass the post-checks; the data cannot separate them",
        cause.iter().map(|e| e.name()).collect::<Vec<_>>().join(" and ")
    ));
    (Verdict::Ambiguous, cause, Some(b.name()))
}

/// What the compound refits share.
struct CompoundCtx<'a> {
    ctx: &'a Ctx<'a>,
    spec: &'a ModelSpec,
    train: &'a [usize],
    folds: &'a [Vec<usize>],
    baseline: &'a Fit,
    sigma2_known: Option<f64>,
}

/// Refits pairs of the best-supported single candidates (the best few by AICc that improve on
/// the baseline, at least one of each pair supported; for coupons `mooney_rivlin` always
/// joins, the second-invariant term that one-mode laws miss on multi-mode data), each from the
/// two singles' optima combined and from each single's optimum with the other part at its
/// null. The likelihood ratio refers each pair to its better-fitting part.
fn compound_candidates(
    cc: &CompoundCtx<'_>,
    candidates: &[Candidate],
    supported: &[usize],
    options: &DiscoverOptions,
    skipped: &mut Vec<(Extension, String)>,
) -> Vec<Candidate> {
    let ctx = cc.ctx;
    let experiment = ctx.experiment;
    let y = ctx.y;
    let nt = cc.train.len();
    let coupon = experiment.kind == super::experiment::ExperimentKind::Coupon;
    let pool_size = if coupon { 4 } else { 3 };
    let mut pool: Vec<usize> = (0..candidates.len())
        .filter(|&i| candidates[i].second.is_none() && candidates[i].delta_aicc < 0.0)
        .take(pool_size)
        .collect();
    if coupon
        && let Some(i) = candidates.iter().position(|c| c.second.is_none() && c.extension == Extension::MooneyRivlin)
        && !pool.contains(&i)
    {
        pool.push(i);
    }
    let mut out = Vec::new();
    let mut jobs = Vec::new();
    let base_rmse = cc.baseline.rmse(y, cc.train);
    for (u, &i) in pool.iter().enumerate() {
        for &j in &pool[u + 1..] {
            let (ci, cj) = (&candidates[i], &candidates[j]);
            if !(supported.contains(&i) || supported.contains(&j)) {
                continue;
            }
            if ci.extension.combination(cj.extension, experiment).is_err() {
                continue;
            }
            let pair = cc.spec.with_pair(ci.extension, cj.extension);
            let law_pair = pair.parts().iter().filter(|(e, _)| e.changes_law()).count() == 2;
            if law_pair && !cc.spec.incompressible {
                continue;
            }
            let own = if ctx.bending.is_some() { ctx.bending.and_then(|m| m.fresh()) } else { None };
            let Ok(resp) = ctx.response_with(pair.clone(), own.as_ref().or(ctx.bending)) else { continue };
            // Starts: both optima combined, then each optimum with the other part at its null.
            let (lo, hi) = bounds(&pair);
            let compose = |ln_e: f64, with_a: bool, with_b: bool| {
                let mut z: Vec<f64> = pair.params().iter().map(|p| p.null).collect();
                z[0] = ln_e;
                for (part, at) in pair.parts() {
                    let single = if part == ci.extension { ci } else { cj };
                    let keep = if part == pair.extension.expect("pair") { with_a } else { with_b };
                    if keep {
                        z[at..at + part.params().len()].copy_from_slice(&single.fit.z[1..]);
                    } else if let Some(nu) = part.params().iter().position(|p| p.nuisance) {
                        z[at + nu] = single.fit.z[1 + nu];
                    }
                }
                for k in 0..z.len() {
                    z[k] = z[k].clamp(lo[k], hi[k]);
                }
                z
            };
            let first = pair.extension.expect("pair");
            let (fa, fb) = if ci.extension == first { (ci, cj) } else { (cj, ci) };
            let better_a = fa.fit.rss <= fb.fit.rss;
            let mut starts = vec![compose(if better_a { fa.fit.z[0] } else { fb.fit.z[0] }, true, true)];
            if better_a {
                starts.push(compose(fa.fit.z[0], true, false));
                starts.push(compose(fb.fit.z[0], false, true));
            } else {
                starts.push(compose(fb.fit.z[0], false, true));
                starts.push(compose(fa.fit.z[0], true, false));
            }
            if resp.costly() {
                starts.truncate(2);
            } else {
                // A cheap model also starts from spread points over both parts' boxes.
                starts.extend(super::fit::starts(&pair, starts[0][0], 6).into_iter().skip(1));
            }
            jobs.push((pair, resp, starts, i, j));
        }
    }
    let threads = if jobs.first().is_some_and(|j| j.1.costly()) { 2 } else { 1 };
    let fits = lane_map(&jobs, threads, |k, _| k, |(_, resp, starts, _, _)| ctx.fit_rows(resp, cc.train, starts, y));
    for ((pair, resp, _, i, j), fit) in jobs.into_iter().zip(fits) {
        {
            let (ci, cj) = (&candidates[i], &candidates[j]);
            let first = pair.extension.expect("pair");
            let (fa, fb) = if ci.extension == first { (ci, cj) } else { (cj, ci) };
            let better_a = fa.fit.rss <= fb.fit.rss;
            let name = pair.name();
            let fit = match fit {
                Ok(f) => f,
                Err(e) => {
                    skipped.push((first, format!("{name}: refit failed: {e}")));
                    continue;
                }
            };
            let k = pair.n_params();
            let (inner, added) = if better_a { (fa, fb) } else { (fb, fa) };
            let a = aicc(fit.rss, nt, k, cc.sigma2_known);
            let lr = lr_stat(inner.fit.rss, fit.rss, nt, cc.sigma2_known);
            let ext_b = added.extension;
            let n_tested = ext_b.n_tested() as f64;
            let (mut p, reference) = if ext_b.boundary_null() && n_tested == 1.0 {
                (0.5 * chi2_sf(lr, 1.0), "boundary_mixture")
            } else {
                (chi2_sf(lr, n_tested), "chi2")
            };
            if ext_b.params().iter().any(|q| q.nuisance) {
                p = (p * NUISANCE_GRID.len() as f64).min(1.0);
            }
            let rr = fit.residuals(y, cc.train);
            let pr: Vec<f64> = cc.train.iter().map(|&i| fit.predictions[i]).collect();
            let diags = diagnose(experiment, cc.train, &rr, &pr, k, options.noise_sd);
            let cv = ctx.cv_rmse(&resp, cc.folds, cc.train, &fit);
            let (ra, rb, rab) = (fa.fit.rmse(y, cc.train), fb.fit.rmse(y, cc.train), fit.rmse(y, cc.train));
            let contributions = vec![
                (fa.extension, 0.5 * ((base_rmse - ra) + (rb - rab))),
                (fb.extension, 0.5 * ((base_rmse - rb) + (ra - rab))),
            ];
            out.push(Candidate {
                extension: first,
                second: pair.second,
                nested_in: Some((inner.extension, a - inner.aicc)),
                contributions,
                fit,
                aicc: a,
                delta_aicc: a - aicc(cc.baseline.rss, nt, 1, cc.sigma2_known),
                cv_rmse: cv,
                lr,
                p_value: p,
                p_adjusted: 1.0,
                reference,
                diagnostics: diags,
                post_check_failures: Vec::new(),
            });
        }
    }
    out
}

/// The post-checks of a candidate (failures as phrases).
fn post_checks(c: &Candidate, baseline_cv: f64, alpha: f64) -> Vec<String> {
    let mut out = Vec::new();
    if rejects(&c.diagnostics, alpha) {
        let worst = c
            .diagnostics
            .iter()
            .filter(|d| d.in_family)
            .min_by(|a, b| a.p_adjusted.total_cmp(&b.p_adjusted))
            .map(|d| format!("{} along {} (adjusted p = {:.2e})", d.test, d.ordering, d.p_adjusted))
            .unwrap_or_default();
        out.push(format!("its residuals still show structure: {worst}"));
    }
    let spec = c.fit.spec.as_ref().expect("candidates are extension models");
    let params = spec.params();
    let (lo, hi) = bounds(spec);
    match c.fit.std_errors() {
        None => out.push("its parameters are not identifiable (rank-deficient Jacobian)".into()),
        Some(se) => {
            // Every tested parameter inside its box with a finite standard error, and at least
            // one of each part's at least two standard errors from its null.
            let checked = out.len();
            let mut undetermined = Vec::new();
            for (part, at) in spec.parts() {
                let tested: Vec<usize> = (at..at + part.params().len()).filter(|&k| !params[k].nuisance).collect();
                let mut away = false;
                for &k in &tested {
                    let z = c.fit.z[k];
                    if z <= lo[k] || z >= hi[k] {
                        out.push(format!("{} ends at its bound", params[k].name));
                    } else if !(se[k].is_finite() && se[k] > 0.0) {
                        out.push(format!("{} has no finite standard error", params[k].name));
                    } else if (z - params[k].null).abs() >= 2.0 * se[k] {
                        away = true;
                    }
                }
                if !away {
                    undetermined.push(tested.iter().map(|&k| params[k].name).collect::<Vec<_>>().join(", "));
                }
            }
            if !undetermined.is_empty() && out.len() == checked {
                out.push(format!(
                    "{} not determined (every estimate within 2 standard errors of its null)",
                    undetermined.join("; ")
                ));
            }
        }
    }
    if let Some(st) = &c.fit.statistics
        && !st.identifiability.poorly_determined.is_empty()
    {
        out.push("a combination of its parameters is poorly determined".into());
    }
    if !(c.cv_rmse < baseline_cv) {
        out.push("it does not cross-validate better than the baseline".into());
    }
    out
}

#[allow(clippy::too_many_arguments)]
fn bootstrap_p(
    ctx: &Ctx<'_>,
    baseline: &Fit,
    base_resp: &Arc<dyn Response>,
    resp: &Arc<dyn Response>,
    spec: &ModelSpec,
    train: &[usize],
    lr: f64,
    sigma2: f64,
    sigma2_known: Option<f64>,
    replicates: usize,
    rng: &mut ChaCha8Rng,
) -> f64 {
    let sd = sigma2.sqrt();
    let mut stats = Vec::with_capacity(replicates);
    for _ in 0..replicates {
        let mut ys = baseline.predictions.clone();
        for &i in train {
            ys[i] += sd * normal(rng);
        }
        let Ok(f0) = fit(base_resp, &ys, train, std::slice::from_ref(&baseline.z)) else { continue };
        let Ok(f1) = fit(resp, &ys, train, &ctx.starts_for(spec, f0.z[0], resp.costly())) else { continue };
        stats.push(lr_stat(f0.rss, f1.rss.min(f0.rss), train.len(), sigma2_known));
    }
    if stats.len() < 5 {
        return 1.0;
    }
    // A scaled χ²: c·χ²(d) with the replicates' mean and variance (mean = cd, var = 2c²d).
    let m = stats.iter().sum::<f64>() / stats.len() as f64;
    let v = stats.iter().map(|s| (s - m).powi(2)).sum::<f64>() / (stats.len() - 1) as f64;
    if !(m > 0.0 && v > 0.0) {
        return if lr > 0.0 { 0.0 } else { 1.0 };
    }
    let c = v / (2.0 * m);
    let d = m / c;
    let exceed = stats.iter().filter(|&&s| s >= lr).count();
    let empirical = (exceed + 1) as f64 / (stats.len() + 1) as f64;
    // The fitted tail, never far below the empirical resolution when replicates exceed lr.
    let fitted = chi2_sf(lr / c, d);
    if exceed > 0 { fitted.max(empirical * 0.5) } else { fitted }
}

fn initial_ln_e(
    ctx: &Ctx<'_>,
    spec: &ModelSpec,
    train: &[usize],
    options: &DiscoverOptions,
) -> Result<f64, AssimilationError> {
    // Coupon stresses of the baseline are proportional to E: one evaluation at E = 1 Pa gives the
    // least-squares modulus. Bending starts from the given modulus.
    if ctx.experiment.kind == super::experiment::ExperimentKind::Coupon {
        let resp = ctx.response(spec.clone())?;
        let mut g = vec![0.0; resp.n_rows()];
        resp.evaluate(&[0.0], &mut g, None).map_err(|f| row_error(ctx.experiment, "neo_hookean", f))?;
        let num: f64 = train.iter().map(|&i| g[i] * ctx.y[i]).sum();
        let den: f64 = train.iter().map(|&i| g[i] * g[i]).sum();
        if num > 0.0 && den > 0.0 {
            return Ok((num / den).ln());
        }
    }
    Ok(options.start_e_pa.ln())
}
