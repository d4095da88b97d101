//! RANSAC moving-horizon estimator (MHE) of one axis.
//!
//! The buffer holds, for each vision fix n, the time `t_n` and the difference
//! `y_n = measured_n - predicted_n` between the fix and the odometry's prediction at the same
//! instant. The model is a correction that grows linearly with time,
//!
//! ```text
//! y_n = e_p + e_v * (t_n - t_ref)        x = [e_p, e_v]
//! ```
//!
//! fitted by ridge least squares `x = (AᵀA + diag(δ_p, δ_v))⁻¹ Aᵀy`, the prior preferring small
//! velocity corrections (and, weakly, small offsets). RANSAC: each of `iterations` hypotheses is
//! fitted to a random subset of the samples; a hypothesis is scored on all samples by the
//! truncated squared residual `Σ min(r², τ²)` (MSAC: among equal inlier counts, the tighter fit
//! wins); the best hypothesis is refitted on its inliers (|r| ≤ τ).
//!
//! Subset size. The paper fits each hypothesis to 80 % of the buffer (`subset_fraction` = 0.8).
//! Such a subset of a buffer with more than 20 % gross outliers always holds outliers, and its
//! least-squares fit is pulled off the true line by them, so no hypothesis reaches a clean
//! consensus (the test `paper_subsets_fail_at_30_percent_outliers` shows it). racer therefore
//! draws each hypothesis from `hypothesis_samples` samples (default 2, the minimal set of this
//! two-parameter model: at 30 % outliers a pair is clean with probability 0.49, so 200 draws
//! miss a clean one with probability 1e-58). Set `hypothesis_samples` to 0 to use the paper's
//! `subset_fraction` instead.
//!
//! Choices where the paper is silent: the score (MSAC), the final refit on the inliers, and
//! the reference time `t_ref` (the caller's; racer uses the newest sample, so that `e_p` is the
//! correction now and `e_v` carries it forward).
//!
//! Cost: a minimal hypothesis is two draws and a 2x2 solve; a fractional subset's normal
//! equations are the totals minus the excluded samples' sums. Either way a hypothesis costs
//! one pass of residuals over the buffer.

use std::fmt;

/// Settings of one axis.
#[derive(Clone, Debug, PartialEq)]
pub struct MheConfig {
    /// RANSAC hypotheses per fit (paper: 200).
    pub iterations: usize,
    /// Samples each hypothesis is fitted to (>= 2), or 0 to use `subset_fraction`.
    pub hypothesis_samples: usize,
    /// Fraction of the samples each hypothesis is fitted to when `hypothesis_samples` is 0, in
    /// (0, 1] (paper: 0.8).
    pub subset_fraction: f64,
    /// Ridge weight on the offset e_p, in units of samples (>= 0).
    pub ridge_offset: f64,
    /// Ridge weight on the velocity correction e_v, in samples x s² (>= 0).
    pub ridge_velocity: f64,
    /// Inlier bound τ on |residual|, in the axis' unit (m or rad), > 0.
    pub inlier_threshold: f64,
    /// Fewest finite samples a fit needs (>= 1).
    pub min_samples: usize,
}

impl Default for MheConfig {
    fn default() -> Self {
        MheConfig {
            iterations: 200,
            hypothesis_samples: 2,
            subset_fraction: 0.8,
            ridge_offset: 0.1,
            ridge_velocity: 10.0,
            inlier_threshold: 0.5,
            min_samples: 5,
        }
    }
}

/// The fitted correction and what the fit saw.
#[derive(Clone, Debug, PartialEq)]
pub struct MheFit {
    pub offset: f64,
    pub velocity: f64,
    pub t_ref_s: f64,
    /// Samples within τ of the final fit.
    pub inliers: usize,
    /// Finite samples used.
    pub used: usize,
    /// Samples dropped for a non-finite time or value.
    pub rejected_nonfinite: usize,
    /// RMS residual of the inliers after the refit.
    pub rms: f64,
}

impl MheFit {
    /// The correction at time `t_s`.
    pub fn at(&self, t_s: f64) -> f64 {
        self.offset + self.velocity * (t_s - self.t_ref_s)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum MheError {
    TooFewSamples { have: usize, need: usize },
    LengthMismatch { times: usize, values: usize },
    BadConfig(String),
    /// The samples give no finite offset and velocity (never returned as a fit).
    NoFit,
}

/// Bounds that keep a fit finite and its time bounded by its input: a flight is hours, not
/// eons; a correction is metres or radians, not 1e300; a refit is hundreds of hypotheses.
pub const MAX_TIME_S: f64 = 1e6;
pub const MAX_VALUE: f64 = 1e6;
pub const MAX_ITERATIONS: usize = 100_000;

impl fmt::Display for MheError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MheError::TooFewSamples { have, need } => {
                write!(f, "MHE needs at least {need} finite samples, got {have}")
            }
            MheError::LengthMismatch { times, values } => {
                write!(f, "MHE got {times} times but {values} values")
            }
            MheError::BadConfig(s) => write!(f, "MHE setting {s}"),
            MheError::NoFit => write!(f, "MHE samples give no finite fit"),
        }
    }
}

impl std::error::Error for MheError {}

impl MheConfig {
    pub fn validate(&self) -> Result<(), MheError> {
        let bad = |s: String| Err(MheError::BadConfig(s));
        if self.iterations == 0 || self.iterations > MAX_ITERATIONS {
            return bad(format!("iterations: expected 1 to {MAX_ITERATIONS}, got {}", self.iterations));
        }
        if self.hypothesis_samples == 1 {
            return bad("hypothesis_samples: expected 0 (use subset_fraction) or at least 2".into());
        }
        if !(self.subset_fraction > 0.0 && self.subset_fraction <= 1.0) {
            return bad(format!("subset_fraction: expected in (0, 1], got {}", self.subset_fraction));
        }
        if !(self.ridge_offset >= 0.0 && self.ridge_offset.is_finite()) {
            return bad(format!("ridge_offset: expected >= 0, got {}", self.ridge_offset));
        }
        if !(self.ridge_velocity >= 0.0 && self.ridge_velocity.is_finite()) {
            return bad(format!("ridge_velocity: expected >= 0, got {}", self.ridge_velocity));
        }
        if !(self.inlier_threshold > 0.0 && self.inlier_threshold.is_finite()) {
            return bad(format!("inlier_threshold: expected > 0, got {}", self.inlier_threshold));
        }
        if self.min_samples == 0 {
            return bad("min_samples: expected at least 1".into());
        }
        Ok(())
    }
}

/// A small, seeded generator (xorshift64*): the same buffer and seed give the same fit.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        // splitmix64 of the seed, never zero
        let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        Rng((z ^ (z >> 31)) | 1)
    }

    fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in 0..n (n >= 1), by Lemire's multiply-shift (bias below 2^-32 for small n).
    fn below(&mut self, n: usize) -> usize {
        (((self.next_u64() >> 32) * n as u64) >> 32) as usize
    }
}

/// Sums of the normal equations over a set of samples.
#[derive(Clone, Copy, Default)]
struct Sums {
    n: f64,
    t: f64,
    tt: f64,
    y: f64,
    ty: f64,
}

impl Sums {
    fn add(&mut self, t: f64, y: f64) {
        self.add_weighted(t, y, 1.0);
    }

    fn add_weighted(&mut self, t: f64, y: f64, w: f64) {
        self.n += w;
        self.t += w * t;
        self.tt += w * t * t;
        self.y += w * y;
        self.ty += w * t * y;
    }

    fn minus(&self, o: &Sums) -> Sums {
        Sums { n: self.n - o.n, t: self.t - o.t, tt: self.tt - o.tt, y: self.y - o.y, ty: self.ty - o.ty }
    }

    /// Ridge least squares; with a singular system (all samples at one time and no velocity
    /// prior) the velocity is taken as zero and the offset is the (ridged) mean.
    fn solve(&self, cfg: &MheConfig) -> (f64, f64) {
        let a = self.n + cfg.ridge_offset;
        let b = self.t;
        let d = self.tt + cfg.ridge_velocity;
        let det = a * d - b * b;
        if det.abs() <= 1e-12 * (a * d).abs().max(1e-300) {
            return (if a > 0.0 { self.y / a } else { 0.0 }, 0.0);
        }
        let p = (d * self.y - b * self.ty) / det;
        let v = (a * self.ty - b * self.y) / det;
        (p, v)
    }
}

/// Fit one axis. `t_s` and `value` are the buffer (any order); `t_ref_s` the reference time of
/// the offset. Non-finite samples are dropped and counted; never panics.
pub fn fit_axis(t_s: &[f64], value: &[f64], t_ref_s: f64, cfg: &MheConfig, rng: &mut Rng) -> Result<MheFit, MheError> {
    fit_axis_weighted(t_s, value, None, t_ref_s, cfg, rng)
}

/// The same with a weight per sample (ours; e.g. a fix's confidence): the hypotheses are
/// drawn and fitted as before, but they are scored and the inliers refitted with the weights
/// (scaled to a mean of 1, so that the ridge priors keep their strength). A sample whose
/// weight is not finite and positive is dropped and counted as non-finite.
pub fn fit_axis_weighted(t_s: &[f64], value: &[f64], weights: Option<&[f64]>, t_ref_s: f64, cfg: &MheConfig, rng: &mut Rng) -> Result<MheFit, MheError> {
    cfg.validate()?;
    if t_s.len() != value.len() {
        return Err(MheError::LengthMismatch { times: t_s.len(), values: value.len() });
    }
    if let Some(w) = weights {
        if w.len() != t_s.len() {
            return Err(MheError::LengthMismatch { times: t_s.len(), values: w.len() });
        }
    }
    if !(t_ref_s.is_finite() && t_ref_s.abs() <= MAX_TIME_S) {
        return Err(MheError::BadConfig(format!("t_ref_s: expected a finite time within {MAX_TIME_S:e} s, got {t_ref_s}")));
    }
    let mut dt = Vec::with_capacity(t_s.len());
    let mut y = Vec::with_capacity(t_s.len());
    let mut wt = Vec::with_capacity(t_s.len());
    for (i, (&t, &v)) in t_s.iter().zip(value).enumerate() {
        let w = weights.map_or(1.0, |w| w[i]);
        // a sample farther than MAX_TIME_S from the reference is as unusable as a NaN one
        if t.is_finite() && (t - t_ref_s).abs() <= MAX_TIME_S && v.is_finite() && v.abs() <= MAX_VALUE && w.is_finite() && w > 0.0 && w <= MAX_VALUE {
            dt.push(t - t_ref_s);
            y.push(v);
            wt.push(w);
        }
    }
    let mean_w = wt.iter().sum::<f64>() / wt.len().max(1) as f64;
    for w in wt.iter_mut() {
        *w /= mean_w;
    }
    let used = dt.len();
    let rejected_nonfinite = t_s.len() - used;
    if used < cfg.min_samples {
        return Err(MheError::TooFewSamples { have: used, need: cfg.min_samples });
    }
    let mut total = Sums::default();
    let mut total_w = Sums::default();
    for i in 0..used {
        total.add(dt[i], y[i]);
        total_w.add_weighted(dt[i], y[i], wt[i]);
    }
    let keep = if cfg.hypothesis_samples >= 2 {
        cfg.hypothesis_samples.min(used)
    } else {
        ((cfg.subset_fraction * used as f64).ceil() as usize).clamp(1, used)
    };
    let drop = used - keep;
    // a small subset is drawn directly; a large one as the totals less the left-out samples
    let draw_kept = keep <= drop;
    let tau2 = cfg.inlier_threshold * cfg.inlier_threshold;
    let score = |p: f64, v: f64| -> f64 {
        let mut s = 0.0;
        for i in 0..used {
            let r = y[i] - p - v * dt[i];
            s += wt[i] * (r * r).min(tau2);
        }
        s
    };
    let mut order: Vec<usize> = (0..used).collect();
    let mut best = total_w.solve(cfg);
    let mut best_score = score(best.0, best.1);
    if drop > 0 {
        for _ in 0..cfg.iterations {
            // partial Fisher-Yates: the first `m` entries of `order` are a uniform draw
            let m = if draw_kept { keep } else { drop };
            let mut part = Sums::default();
            for j in 0..m {
                let k = j + rng.below(used - j);
                order.swap(j, k);
                let i = order[j];
                part.add(dt[i], y[i]);
            }
            let (p, v) = if draw_kept { part.solve(cfg) } else { total.minus(&part).solve(cfg) };
            let s = score(p, v);
            if s < best_score {
                best_score = s;
                best = (p, v);
            }
        }
    }
    // refit on the inliers of the best hypothesis
    let mut inl = Sums::default();
    for i in 0..used {
        if (y[i] - best.0 - best.1 * dt[i]).abs() <= cfg.inlier_threshold {
            inl.add_weighted(dt[i], y[i], wt[i]);
        }
    }
    let (p, v) = if inl.n > 0.0 { inl.solve(cfg) } else { best };
    let mut inliers = 0usize;
    let mut ss = 0.0;
    for i in 0..used {
        let r = y[i] - p - v * dt[i];
        if r.abs() <= cfg.inlier_threshold {
            inliers += 1;
            ss += r * r;
        }
    }
    let rms = if inliers > 0 { (ss / inliers as f64).sqrt() } else { f64::NAN };
    if !(p.is_finite() && v.is_finite()) {
        return Err(MheError::NoFit);
    }
    Ok(MheFit { offset: p, velocity: v, t_ref_s, inliers, used, rejected_nonfinite, rms })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_and_hostile_buffers_fit_finitely_or_refuse_in_bounded_time() {
        let mut rng = Rng::new(7);
        let odd = [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300, -1e300, 1e7, -1e7, 0.0];
        for case in 0..2000 {
            let n = rng.below(60);
            let mut pick = |scale: f64, rng: &mut Rng| if rng.below(7) == 0 { odd[rng.below(odd.len())] } else { (rng.below(2_000_001) as f64 / 1e6 - 1.0) * scale };
            let t: Vec<f64> = (0..n).map(|_| pick(20.0, &mut rng)).collect();
            let v: Vec<f64> = (0..n).map(|_| pick(5.0, &mut rng)).collect();
            let w: Vec<f64> = (0..n).map(|_| pick(1.0, &mut rng).abs()).collect();
            let cfg = MheConfig {
                iterations: 1 + rng.below(300),
                hypothesis_samples: [0, 2, 3, 10][rng.below(4)],
                subset_fraction: 0.1 + rng.below(90) as f64 / 100.0,
                ridge_offset: 0.1,
                ridge_velocity: 10.0,
                inlier_threshold: 0.01 + rng.below(100) as f64 / 100.0,
                min_samples: 1 + rng.below(10),
            };
            let t_ref = if case % 9 == 0 { odd[rng.below(odd.len())] } else { 3.0 };
            let weights = (case % 2 == 0).then_some(w.as_slice());
            if let Ok(f) = fit_axis_weighted(&t, &v, weights, t_ref, &cfg, &mut rng) {
                assert!(f.offset.is_finite() && f.velocity.is_finite() && f.used <= n && f.inliers <= f.used, "case {case}: {f:?}");
            }
        }
    }

    #[test]
    fn huge_times_and_values_never_give_a_non_finite_fit() {
        let cfg = MheConfig { iterations: 50, hypothesis_samples: 2, subset_fraction: 0.8, ridge_offset: 0.1, ridge_velocity: 10.0, inlier_threshold: 0.5, min_samples: 5 };
        let mut rng = Rng::new(1);
        let t = [1e300, 2e300, 3e300, 4e300, 5e300, 6e300];
        let v = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5];
        assert!(matches!(fit_axis_weighted(&t, &v, None, 0.0, &cfg, &mut rng), Err(MheError::TooFewSamples { .. })));
        assert!(fit_axis_weighted(&v, &v, None, 1e300, &cfg, &mut rng).is_err());
        let big = [1e200, -1e200, 1e200, -1e200, 1e200, -1e200];
        assert!(fit_axis_weighted(&v, &big, None, 0.0, &cfg, &mut rng).is_err());
        let too_many = MheConfig { iterations: MAX_ITERATIONS + 1, ..cfg };
        assert!(matches!(fit_axis_weighted(&v, &v, None, 0.0, &too_many, &mut rng), Err(MheError::BadConfig(_))));
        let ok = fit_axis_weighted(&v, &v, None, 0.0, &cfg, &mut rng).unwrap();
        assert!(ok.offset.is_finite() && ok.velocity.is_finite());
    }

    fn buffer(n: usize, p: f64, v: f64, outlier_every: usize, rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        let mut t = Vec::new();
        let mut y = Vec::new();
        for i in 0..n {
            let ti = -2.0 + 2.0 * i as f64 / (n - 1) as f64;
            let noise = (rng.below(1000) as f64 / 1000.0 - 0.5) * 0.1;
            let mut yi = p + v * ti + noise;
            if outlier_every > 0 && i % outlier_every == 0 {
                yi += 3.0 + rng.below(1000) as f64 / 200.0;
            }
            t.push(ti);
            y.push(yi);
        }
        (t, y)
    }

    #[test]
    fn weights_favour_the_trusted_samples_and_none_is_unweighted() {
        // the older half reads 0.3 too high (a far gate's fixes), the newer half is right
        let n = 100;
        let t: Vec<f64> = (0..n).map(|i| -2.0 + 2.0 * i as f64 / (n - 1) as f64).collect();
        let y: Vec<f64> = t.iter().map(|&ti| 0.5 + if ti < -1.0 { 0.3 } else { 0.0 }).collect();
        let cfg = MheConfig { ridge_velocity: 1e6, ridge_offset: 0.0, inlier_threshold: 1.0, ..MheConfig::default() };
        let plain = fit_axis(&t, &y, 0.0, &cfg, &mut Rng::new(3)).unwrap();
        let same = fit_axis_weighted(&t, &y, Some(&vec![2.0; n]), 0.0, &cfg, &mut Rng::new(3)).unwrap();
        assert!((plain.offset - same.offset).abs() < 1e-12 && (plain.offset - 0.65).abs() < 0.01, "{plain:?}");
        let w: Vec<f64> = t.iter().map(|&ti| if ti < -1.0 { 0.05 } else { 1.0 }).collect();
        let weighted = fit_axis_weighted(&t, &y, Some(&w), 0.0, &cfg, &mut Rng::new(3)).unwrap();
        assert!((weighted.offset - 0.5).abs() < 0.03, "{weighted:?}");
        // a bad weight drops its sample; a wrong length is an error
        let mut bad = w.clone();
        bad[0] = f64::NAN;
        bad[1] = 0.0;
        assert_eq!(fit_axis_weighted(&t, &y, Some(&bad), 0.0, &cfg, &mut Rng::new(3)).unwrap().rejected_nonfinite, 2);
        assert!(fit_axis_weighted(&t, &y, Some(&w[..10]), 0.0, &cfg, &mut Rng::new(3)).is_err());
    }

    #[test]
    fn recovers_offset_and_velocity_with_outliers() {
        let mut g = Rng::new(1);
        // every 3rd sample a gross outlier: 1/3 of the buffer
        let (t, y) = buffer(180, 1.2, -0.4, 3, &mut g);
        let cfg = MheConfig { ridge_velocity: 1.0, ridge_offset: 0.0, ..MheConfig::default() };
        let fit = fit_axis(&t, &y, 0.0, &cfg, &mut Rng::new(7)).unwrap();
        assert!((fit.offset - 1.2).abs() < 0.05, "{fit:?}");
        assert!((fit.velocity + 0.4).abs() < 0.05, "{fit:?}");
        assert_eq!(fit.inliers, 120);
        assert!((fit.at(1.0) - 0.8).abs() < 0.1);
    }

    #[test]
    fn paper_subsets_fail_at_30_percent_outliers() {
        let mut g = Rng::new(1);
        let (t, y) = buffer(180, 1.2, -0.4, 3, &mut g);
        let cfg = MheConfig { hypothesis_samples: 0, ridge_velocity: 1.0, ridge_offset: 0.0, ..MheConfig::default() };
        let fit = fit_axis(&t, &y, 0.0, &cfg, &mut Rng::new(7)).unwrap();
        assert!((fit.offset - 1.2).abs() > 0.5, "80 % subsets were expected to fail here: {fit:?}");
        // with 10 % outliers they work
        let mut g = Rng::new(1);
        let (t, y) = buffer(180, 1.2, -0.4, 10, &mut g);
        let fit = fit_axis(&t, &y, 0.0, &cfg, &mut Rng::new(7)).unwrap();
        assert!((fit.offset - 1.2).abs() < 0.05, "{fit:?}");
    }

    #[test]
    fn plain_least_squares_is_pulled_by_outliers() {
        let mut g = Rng::new(1);
        let (t, y) = buffer(180, 1.2, -0.4, 3, &mut g);
        let cfg = MheConfig { ridge_velocity: 1.0, ridge_offset: 0.0, inlier_threshold: 1e9, ..MheConfig::default() };
        let fit = fit_axis(&t, &y, 0.0, &cfg, &mut Rng::new(7)).unwrap();
        assert!((fit.offset - 1.2).abs() > 1.0, "without RANSAC the outliers should move the fit: {fit:?}");
    }

    #[test]
    fn ridge_shrinks_velocity_of_a_short_buffer() {
        let t = [0.0, 0.01, 0.02, 0.03, 0.04];
        let y = [0.0, 0.05, 0.0, 0.05, 0.0];
        let loose = fit_axis(&t, &y, 0.04, &MheConfig { ridge_velocity: 0.0, ..MheConfig::default() }, &mut Rng::new(1)).unwrap();
        let tight = fit_axis(&t, &y, 0.04, &MheConfig::default(), &mut Rng::new(1)).unwrap();
        assert!(tight.velocity.abs() < 0.01 && tight.velocity.abs() < loose.velocity.abs());
    }

    #[test]
    fn too_few_and_nonfinite_samples() {
        let t = [0.0, f64::NAN, 0.2, 0.3];
        let y = [1.0, 1.0, f64::INFINITY, 1.0];
        let e = fit_axis(&t, &y, 0.3, &MheConfig::default(), &mut Rng::new(1)).unwrap_err();
        assert_eq!(e, MheError::TooFewSamples { have: 2, need: 5 });
        let cfg = MheConfig { min_samples: 2, ..MheConfig::default() };
        let fit = fit_axis(&t, &y, 0.3, &cfg, &mut Rng::new(1)).unwrap();
        assert_eq!(fit.rejected_nonfinite, 2);
        assert_eq!(fit.used, 2);
        assert!(fit.offset.is_finite());
        assert!(fit_axis(&[], &[], 0.0, &cfg, &mut Rng::new(1)).is_err());
        assert!(fit_axis(&[0.0], &[1.0, 2.0], 0.0, &cfg, &mut Rng::new(1)).is_err());
    }

    #[test]
    fn constant_input_and_one_instant() {
        let t = [0.5; 10];
        let y = [2.0; 10];
        let cfg = MheConfig { ridge_velocity: 0.0, ridge_offset: 0.0, ..MheConfig::default() };
        let fit = fit_axis(&t, &y, 0.5, &cfg, &mut Rng::new(3)).unwrap();
        assert!((fit.offset - 2.0).abs() < 1e-12 && fit.velocity == 0.0);
        assert_eq!(fit.inliers, 10);
    }

    #[test]
    fn bad_settings_are_errors() {
        for cfg in [
            MheConfig { iterations: 0, ..MheConfig::default() },
            MheConfig { subset_fraction: 0.0, ..MheConfig::default() },
            MheConfig { subset_fraction: f64::NAN, ..MheConfig::default() },
            MheConfig { inlier_threshold: -1.0, ..MheConfig::default() },
            MheConfig { ridge_velocity: -1.0, ..MheConfig::default() },
            MheConfig { min_samples: 0, ..MheConfig::default() },
            MheConfig { hypothesis_samples: 1, ..MheConfig::default() },
        ] {
            assert!(matches!(fit_axis(&[0.0; 10], &[0.0; 10], 0.0, &cfg, &mut Rng::new(1)), Err(MheError::BadConfig(_))));
        }
        assert!(fit_axis(&[0.0; 10], &[0.0; 10], f64::NAN, &MheConfig::default(), &mut Rng::new(1)).is_err());
    }

    #[test]
    fn same_seed_same_fit() {
        let mut g = Rng::new(5);
        let (t, y) = buffer(100, 0.3, 0.2, 4, &mut g);
        let a = fit_axis(&t, &y, 0.0, &MheConfig::default(), &mut Rng::new(9)).unwrap();
        let b = fit_axis(&t, &y, 0.0, &MheConfig::default(), &mut Rng::new(9)).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn rng_below_stays_in_range() {
        let mut g = Rng::new(0);
        for n in 1..50 {
            for _ in 0..100 {
                assert!(g.below(n) < n);
            }
        }
    }
}
