//! Small fixed-size vector and quaternion helpers (Hamilton, w-first).

pub type Vec3 = [f64; 3];
pub type Quat = [f64; 4];

pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn scale(a: Vec3, k: f64) -> Vec3 {
    [a[0] * k, a[1] * k, a[2] * k]
}

pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub fn norm(a: Vec3) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

pub fn quat_mul(a: Quat, b: Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

pub fn quat_normalize(q: Quat) -> Quat {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n > 0.0 && n.is_finite() {
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    } else {
        [1.0, 0.0, 0.0, 0.0]
    }
}

/// Rotation matrix (row-major) of `world_from_body` for a unit quaternion.
pub fn quat_to_matrix(q: Quat) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

pub fn mat_vec(m: &[[f64; 3]; 3], v: Vec3) -> Vec3 {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

pub fn mat_t_vec(m: &[[f64; 3]; 3], v: Vec3) -> Vec3 {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

/// Integrates a body-frame angular velocity over `dt_s` exactly for constant rate.
pub fn quat_integrate(q: Quat, omega_body: Vec3, dt_s: f64) -> Quat {
    let angle = norm(omega_body) * dt_s;
    if angle < 1e-12 {
        return q;
    }
    let axis = scale(omega_body, 1.0 / norm(omega_body));
    let h = 0.5 * angle;
    let dq = [h.cos(), axis[0] * h.sin(), axis[1] * h.sin(), axis[2] * h.sin()];
    quat_normalize(quat_mul(q, dq))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrating_yaw_rate_gives_yaw_angle() {
        let q = quat_integrate([1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.5);
        let m = quat_to_matrix(q);
        // body x turned 0.5 rad towards world y (east): yaw right in NED.
        assert!((m[1][0] - 0.5f64.sin()).abs() < 1e-12);
        assert!((m[0][0] - 0.5f64.cos()).abs() < 1e-12);
    }
}

/// Clamp that never panics: `f64::clamp` panics when `lo > hi` (rounding can make them cross
/// by one ulp) and passes NaN through; here `hi` wins a crossing and NaN becomes `lo`.
pub fn clampf(x: f64, lo: f64, hi: f64) -> f64 {
    if x.is_nan() {
        return lo.min(hi);
    }
    x.max(lo).min(hi)
}
