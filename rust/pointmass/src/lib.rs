//! The fastest speed along a fixed path for a point mass whose specific force (thrust over
//! mass) is at most `force` in any direction, against gravity and a drag `c1 v + c2 v^2`
//! along the path: the classic two passes, forward at the most acceleration the force leaves
//! after the turn and gravity, backward at the most braking, each capped by the speed at which
//! the turn alone takes all of the force. Exact as the sample step goes to zero.

/// One path sample: curvature vector (d2p/ds2) and gravity's parts across and along the path.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    pub curvature: [f64; 3],
    pub gravity_across: [f64; 3],
    pub gravity_along: f64,
}

#[derive(Clone, Copy, Debug)]
pub struct Limits {
    pub force: f64,
    pub drag_linear: f64,
    pub drag_quadratic: f64,
    pub max_speed: f64,
}

#[derive(Debug, PartialEq)]
pub enum ProfileError {
    /// The force cannot even hold the path against gravity at this sample.
    TooWeak { sample: usize },
    /// A sample's curvature or gravity is not finite.
    NotFinite { sample: usize },
    BadSetting(&'static str),
}

impl std::fmt::Display for ProfileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ProfileError::TooWeak { sample } => write!(f, "the specific force cannot hold the path against gravity at sample {sample}"),
            ProfileError::NotFinite { sample } => write!(f, "path sample {sample} has a curvature or gravity that is not finite"),
            ProfileError::BadSetting(what) => write!(f, "{what}"),
        }
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The most speed squared the turn allows: |w kappa - g_across| <= force, the larger root.
fn turn_limit(s: &Sample, l: &Limits) -> f64 {
    let k2 = dot(s.curvature, s.curvature);
    let cap = l.max_speed * l.max_speed;
    if k2 <= 1e-12 {
        return cap;
    }
    let kg = dot(s.curvature, s.gravity_across);
    let g2 = dot(s.gravity_across, s.gravity_across);
    let disc = (kg * kg - k2 * (g2 - l.force * l.force)).max(0.0);
    ((kg + disc.sqrt()) / k2).min(cap)
}

/// The tangential acceleration at speed squared `w`, `sign` +1 speeding up, -1 braking.
fn accel(s: &Sample, l: &Limits, w: f64, sign: f64) -> f64 {
    let p = [
        w * s.curvature[0] - s.gravity_across[0],
        w * s.curvature[1] - s.gravity_across[1],
        w * s.curvature[2] - s.gravity_across[2],
    ];
    let r = (l.force * l.force - dot(p, p)).max(0.0).sqrt();
    let v = w.max(0.0).sqrt();
    sign * r - (l.drag_linear * v + l.drag_quadratic * w) + s.gravity_along
}

/// Speed squared at every sample, `ds` apart, starting at `w0` (speed squared).
pub fn speed_squared(samples: &[Sample], limits: &Limits, ds: f64, w0: f64) -> Result<Vec<f64>, ProfileError> {
    // (negated comparisons: NaN fails them too)
    if !(ds > 0.0 && ds.is_finite()) || !(limits.force > 0.0 && limits.force.is_finite()) || !(limits.max_speed > 0.0) {
        return Err(ProfileError::BadSetting("ds, force and max_speed must be positive and finite"));
    }
    if !(limits.drag_linear >= 0.0 && limits.drag_linear.is_finite()) || !(limits.drag_quadratic >= 0.0 && limits.drag_quadratic.is_finite()) {
        return Err(ProfileError::BadSetting("drag_linear and drag_quadratic must be finite and not negative"));
    }
    for (i, s) in samples.iter().enumerate() {
        let finite = s.curvature.iter().chain(s.gravity_across.iter()).all(|v| v.is_finite()) && s.gravity_along.is_finite();
        if !finite {
            return Err(ProfileError::NotFinite { sample: i });
        }
        if dot(s.gravity_across, s.gravity_across) > limits.force * limits.force {
            return Err(ProfileError::TooWeak { sample: i });
        }
    }
    let cap: Vec<f64> = samples.iter().map(|s| turn_limit(s, limits)).collect();
    let n = samples.len();
    let mut w = vec![0.0; n];
    if n == 0 {
        return Ok(w);
    }
    w[0] = w0.max(0.0).min(cap[0]);
    for k in 0..n - 1 {
        let next = w[k] + 2.0 * accel(&samples[k], limits, w[k], 1.0) * ds;
        w[k + 1] = next.max(0.0).min(cap[k + 1]);
    }
    for k in (0..n - 1).rev() {
        // the most braking there is; negative where even that gains speed (gravity down a dive
        // past a turn that takes all of the force), and then the speed before must be lower still
        let brake = -accel(&samples[k + 1], limits, w[k + 1], -1.0);
        w[k] = w[k].min((w[k + 1] + 2.0 * brake * ds).max(0.0));
    }
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight(n: usize) -> Vec<Sample> {
        vec![Sample { curvature: [0.0; 3], gravity_across: [0.0, 0.0, 9.81], gravity_along: 0.0 }; n]
    }

    #[test]
    fn a_straight_level_line_speeds_up_at_the_force_left_after_gravity() {
        let l = Limits { force: 14.0, drag_linear: 0.0, drag_quadratic: 0.0, max_speed: 100.0 };
        let w = speed_squared(&straight(101), &l, 0.1, 0.0).unwrap();
        let a = (14.0f64 * 14.0 - 9.81 * 9.81).sqrt();
        assert!((w[100] - 2.0 * a * 10.0).abs() < 1e-9, "{}", w[100]);
    }

    #[test]
    fn a_circle_is_flown_at_the_speed_the_force_holds() {
        // horizontal circle of radius 5: kappa 0.2 across, gravity down (across too)
        let r = 5.0;
        let s = Sample { curvature: [1.0 / r, 0.0, 0.0], gravity_across: [0.0, 0.0, 9.81], gravity_along: 0.0 };
        let l = Limits { force: 14.0, drag_linear: 0.0, drag_quadratic: 0.0, max_speed: 100.0 };
        let w = speed_squared(&vec![s; 2000], &l, 0.05, 0.0).unwrap();
        let lateral = (14.0f64 * 14.0 - 9.81 * 9.81).sqrt();
        assert!((w[1000] - lateral * r).abs() < 1e-6, "{} against {}", w[1000], lateral * r);
    }

    #[test]
    fn drag_caps_the_top_speed() {
        let l = Limits { force: 14.0, drag_linear: 0.0, drag_quadratic: 0.05, max_speed: 100.0 };
        let w = speed_squared(&straight(20000), &l, 0.05, 0.0).unwrap();
        let a = (14.0f64 * 14.0 - 9.81 * 9.81).sqrt();
        assert!((w[19999] - a / 0.05).abs() < 1e-3, "{}", w[19999]);
    }

    #[test]
    fn a_descending_turn_is_flown_below_its_turn_limit() {
        // a helix: a level curvature of 0.5 1/m while the path descends at 10 deg. At the turn's
        // own limit no force is left along the path, and gravity would speed it up past the
        // limit; the speed through it must be where the braking that is left holds gravity
        let (b, g) = (10f64.to_radians(), 9.81);
        let turn = Sample { curvature: [0.5, 0.0, 0.0], gravity_across: [0.0, -g * b.sin() * b.cos(), g * b.cos() * b.cos()], gravity_along: g * b.sin() };
        let l = Limits { force: 14.0, drag_linear: 0.0, drag_quadratic: 0.0, max_speed: 100.0 };
        let w = speed_squared(&vec![turn; 2000], &l, 0.05, 0.0).unwrap();
        let cap = turn_limit(&turn, &l);
        // where the force left after the turn just balances gravity along the path
        let (mut lo, mut hi) = (0.0, cap);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if accel(&turn, &l, mid, -1.0) < 0.0 { lo = mid } else { hi = mid }
        }
        // (the speed at the limit itself, what skipping the negative braking gave, is 1.4 % higher)
        assert!(w[1000] < cap - 0.1, "{} against the limit {}", w[1000], cap);
        assert!((w[1000] - lo).abs() < 0.002 * lo, "{} against {}", w[1000], lo);
    }

    #[test]
    fn bad_input_is_an_error_not_a_nan() {
        let l = Limits { force: 14.0, drag_linear: 0.0, drag_quadratic: 0.0, max_speed: 100.0 };
        let mut path = straight(3);
        path[1].curvature[0] = f64::NAN;
        assert_eq!(speed_squared(&path, &l, 0.1, 0.0), Err(ProfileError::NotFinite { sample: 1 }));
        assert!(speed_squared(&straight(3), &Limits { drag_linear: -0.1, ..l }, 0.1, 0.0).is_err());
        assert!(speed_squared(&straight(3), &Limits { force: f64::NAN, ..l }, 0.1, 0.0).is_err());
        assert!(speed_squared(&straight(3), &l, f64::NAN, 0.0).is_err());
    }

    #[test]
    fn too_weak_a_force_is_an_error_not_a_nan() {
        let l = Limits { force: 5.0, drag_linear: 0.0, drag_quadratic: 0.0, max_speed: 100.0 };
        assert_eq!(speed_squared(&straight(3), &l, 0.1, 0.0), Err(ProfileError::TooWeak { sample: 0 }));
    }
}
