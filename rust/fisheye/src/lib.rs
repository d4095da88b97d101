//! The Kannala-Brandt fisheye model of calib/*.yaml, for the few points of one gate.
//!
//! theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8), where theta is
//! the angle off the optical axis; a pixel is (fx x_d + cx, fy y_d + cy) with (x_d, y_d) the
//! unit direction in the image plane scaled by theta_d. racer/camera.py holds the same model
//! vectorised in numpy for whole images; tests/test_camera.py checks the two agree.

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fisheye {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub k: [f64; 4],
}

impl Fisheye {
    fn distort(&self, theta: f64) -> f64 {
        let t2 = theta * theta;
        let k = self.k;
        theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
    }

    /// Pixel of a camera-frame point; None when behind (z <= min_z) or not finite.
    pub fn project(&self, p: [f64; 3], min_z: f64) -> Option<[f64; 2]> {
        if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) || p[2] <= min_z {
            return None;
        }
        let r = (p[0] * p[0] + p[1] * p[1]).sqrt();
        let theta = r.atan2(p[2]);
        let s = if r > 1e-12 { self.distort(theta) / r } else { 1.0 / p[2] };
        Some([self.fx * p[0] * s + self.cx, self.fy * p[1] * s + self.cy])
    }

    /// Undistorted normalised image point (x/z, y/z) of a pixel, by Newton's method on theta;
    /// None when not finite or at 90 deg or more off the axis.
    pub fn normalized(&self, uv: [f64; 2]) -> Option<[f64; 2]> {
        let mx = (uv[0] - self.cx) / self.fx;
        let my = (uv[1] - self.cy) / self.fy;
        let theta_d = (mx * mx + my * my).sqrt();
        if !theta_d.is_finite() {
            return None;
        }
        if theta_d < 1e-12 {
            return Some([0.0, 0.0]);
        }
        let k = self.k;
        let mut theta = theta_d;
        for _ in 0..10 {
            let t2 = theta * theta;
            let f = self.distort(theta) - theta_d;
            let df = 1.0 + t2 * (3.0 * k[0] + t2 * (5.0 * k[1] + t2 * (7.0 * k[2] + t2 * 9.0 * k[3])));
            let step = f / df;
            theta -= step;
            if step.abs() < 1e-14 {
                break;
            }
        }
        if !(theta.is_finite() && theta < std::f64::consts::FRAC_PI_2) {
            return None;
        }
        let s = theta.tan() / theta_d;
        Some([mx * s, my * s])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let cam = Fisheye { fx: 574.0, fy: 574.0, cx: 594.0, cy: 310.0, k: [0.05638, -0.01622, 0.0, 0.0] };
        for p in [[0.0, 0.0, 1.0], [1.0, -0.5, 2.0], [-3.0, 1.0, 1.5], [0.2, 2.0, 0.7]] {
            let uv = cam.project(p, 0.05).unwrap();
            let n = cam.normalized(uv).unwrap();
            assert!((n[0] - p[0] / p[2]).abs() < 1e-9 && (n[1] - p[1] / p[2]).abs() < 1e-9, "{p:?}");
        }
        assert!(cam.project([0.0, 0.0, -1.0], 0.05).is_none());
        assert!(cam.normalized([f64::NAN, 0.0]).is_none());
    }
}
