//! One gate fix from one frame: the attitude-aided solve with the frame's depth undone.
//!
//! The mask shows a gate frame's silhouette, not its near face: a frame 0.2 m deep seen at
//! 30 deg shows an opening narrower, and an outline wider, than its near face by several
//! pixels, which biases a near-face PnP by decimetres. So after a first solve on the corners
//! as seen, the corners are moved to where the near face would be at that solution (the
//! silhouette's offsets, rust/gate_prior) and the pose is solved again, `silhouette_rounds`
//! times (one is enough: the offsets vary slowly with the pose). `silhouette_corners` says
//! which corners are the silhouette's: all for a silhouette mask; the inner four for a
//! network that marks the face's band outside but the frame's inner sides too (the opening
//! it sees is the silhouette's); none for an exact face mask.
//!
//! One wrong corner (a snake-gate run that slid onto a gate behind, a board edge) pulls the
//! whole solution: `drop_outlier` re-solves a fix whose residual is high with each corner
//! left out in turn and keeps the best subset when it fits far better (`OutlierDrop`).

use fisheye::Fisheye;

use crate::{refine_position_yaw_with_prior, rz, Mat3, PnpError, Solution, Vec3};

/// Where the camera sits on the body.
#[derive(Debug, Clone, Copy)]
pub struct Mount {
    /// Columns: the camera's axes (OpenCV: x right, y down, z forward) in the body frame.
    pub body_from_camera: Mat3,
    pub camera_in_body_m: Vec3,
}

/// OpenCV's six-degree-of-freedom solution on the gate's own corners (solvePnP: camera from
/// gate, Rodrigues vector and translation), with the gate's map pose; the solve starts there.
#[derive(Debug, Clone, Copy)]
pub struct OpenCvPose {
    pub rvec: Vec3,
    pub tvec: Vec3,
    pub world_from_gate: Mat3,
    pub gate_center_world_m: Vec3,
}

impl OpenCvPose {
    /// (world_from_camera, camera position in the world); None when not finite.
    pub fn camera_in_world(&self) -> Option<(Mat3, Vec3)> {
        let all = self.rvec.iter().chain(&self.tvec).chain(self.world_from_gate.iter().flatten()).chain(&self.gate_center_world_m);
        if !all.into_iter().all(|v| v.is_finite()) {
            return None;
        }
        let gate_from_camera = transpose(&rodrigues(self.rvec));
        let t = mul(&gate_from_camera, self.tvec);
        let c = mul(&self.world_from_gate, [-t[0], -t[1], -t[2]]);
        let g = self.gate_center_world_m;
        Some((matmul(&self.world_from_gate, &gate_from_camera), [c[0] + g[0], c[1] + g[1], c[2] + g[2]]))
    }
}

/// The rotation of a Rodrigues vector (axis times angle), as OpenCV's cv::Rodrigues.
pub fn rodrigues(r: Vec3) -> Mat3 {
    let theta = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    if theta < 1e-12 {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let k = [r[0] / theta, r[1] / theta, r[2] / theta];
    let (c, s) = (theta.cos(), theta.sin());
    let v = 1.0 - c;
    [
        [c + k[0] * k[0] * v, k[0] * k[1] * v - k[2] * s, k[0] * k[2] * v + k[1] * s],
        [k[1] * k[0] * v + k[2] * s, c + k[1] * k[1] * v, k[1] * k[2] * v - k[0] * s],
        [k[2] * k[0] * v - k[1] * s, k[2] * k[1] * v + k[0] * s, c + k[2] * k[2] * v],
    ]
}

#[derive(Debug, Clone)]
pub struct GateFixProblem<'a> {
    pub camera: Fisheye,
    pub mount: Mount,
    /// Detected corners (full-frame pixels), outer TL TR BR BL, inner TL TR BR BL.
    pub corners_px: &'a [[f64; 2]; 8],
    pub usable: &'a [bool; 8],
    /// The gate's corners in the world, near (approach) face and far face, same order.
    pub near_world_m: &'a [Vec3; 8],
    pub far_world_m: &'a [Vec3; 8],
    /// The attitude estimate's roll and pitch, held.
    pub roll_rad: f64,
    pub pitch_rad: f64,
    /// The state estimate: the start when OpenCV has no (finite) solution.
    pub predicted_body_world_m: Vec3,
    pub predicted_yaw_rad: f64,
    pub opencv: Option<OpenCvPose>,
    /// (yaw, weight in normalised image units per radian): see refine_position_yaw_with_prior.
    pub yaw_prior: Option<(f64, f64)>,
    pub silhouette_rounds: usize,
    /// Which corners the rounds move (the others are taken as the near face's).
    pub silhouette_corners: [bool; 8],
    pub max_iter: usize,
    pub drop_outlier: Option<OutlierDrop>,
}

/// When and how one corner is left out (ours). A mount or focal error raises every corner's
/// residual alike, and leaving one out then fits barely better; one wrong corner leaves the
/// others fitting well once it is out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutlierDrop {
    /// Fixes with an RMS residual above this (normalised image units) are tried without each corner.
    pub above_rms: f64,
    /// The best subset is kept when its RMS is below this fraction of the whole set's.
    pub keep_below_frac: f64,
    /// Only fixes from at least this many corners, and never fewer than 5: the 4 left fix the 4
    /// unknowns twice over (3 corners fit almost any 4 unknowns, so a subset of 3 always looks better).
    pub min_corners: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub struct GateFix {
    pub body_world_m: Vec3,
    pub yaw_rad: f64,
    /// RMS reprojection error, normalised image units.
    pub rms: f64,
    /// Corners used (usable, finite, and undone by the lens model).
    pub used: [bool; 8],
    /// The body position by OpenCV's solution, when it was used.
    pub opencv_body_world_m: Option<Vec3>,
    /// From the body to the gate's centre (the middle of its 16 corners).
    pub distance_m: f64,
    /// The corner left out as an outlier (drop_outlier), if one was.
    pub dropped: Option<usize>,
    /// The RMS with every corner in (`rms` when none was left out): a fix the estimator would
    /// refuse for its residual is no better for a corner left out.
    pub rms_all: f64,
}

fn matmul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j]))
}

fn mul(m: &Mat3, v: Vec3) -> Vec3 {
    std::array::from_fn(|i| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2])
}

fn norm3(v: Vec3) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn transpose(m: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| m[j][i]))
}

/// Ry(pitch) Rx(roll): world_from_body = Rz(yaw) of this.
fn tilt(roll: f64, pitch: f64) -> Mat3 {
    let (cr, sr, cp, sp) = (roll.cos(), roll.sin(), pitch.cos(), pitch.sin());
    let ry = [[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]];
    let rx = [[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]];
    matmul(&ry, &rx)
}

/// Projects the 8 world points seen by a camera at `pos` turned by `wfc`; None when one
/// cannot be (behind the camera, outside the lens model).
fn project8(cam: &Fisheye, wfc: &Mat3, pos: Vec3, pts: &[Vec3; 8]) -> Option<[[f64; 2]; 8]> {
    let cfw = transpose(wfc);
    let mut out = [[0.0; 2]; 8];
    for (o, p) in out.iter_mut().zip(pts) {
        *o = cam.project(mul(&cfw, [p[0] - pos[0], p[1] - pos[1], p[2] - pos[2]]), gate_prior::MIN_Z_M)?;
    }
    Some(out)
}

/// The body's position and yaw from one frame's gate corners (see the module documentation).
pub fn gate_fix(p: &GateFixProblem<'_>) -> Result<GateFix, PnpError> {
    if p.max_iter == 0 || p.max_iter > crate::MAX_ITER || p.silhouette_rounds > crate::MAX_SILHOUETTE_ROUNDS {
        return Err(PnpError::BadSetting(format!(
            "max_iter must be 1 to {} and silhouette_rounds at most {}, got {} and {}",
            crate::MAX_ITER,
            crate::MAX_SILHOUETTE_ROUNDS,
            p.max_iter,
            p.silhouette_rounds
        )));
    }
    let mut used = [false; 8];
    let (mut pts, mut obs) = (Vec::with_capacity(8), Vec::with_capacity(8));
    for (i, u) in used.iter_mut().enumerate().filter(|(i, _)| p.usable[*i]) {
        if let Some(n) = p.camera.normalized(p.corners_px[i]) {
            *u = true;
            pts.push(p.near_world_m[i]);
            obs.push(n);
        }
    }
    if pts.len() < 3 {
        return Err(PnpError::TooFewPoints { got: pts.len() });
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for i in (0..8).filter(|&i| used[i]) {
        for c in 0..2 {
            lo[c] = lo[c].min(p.corners_px[i][c]);
            hi[c] = hi[c].max(p.corners_px[i][c]);
        }
    }
    let span_px = (hi[0] - lo[0]).min(hi[1] - lo[1]);
    if !(span_px >= crate::MIN_SPAN_PX) {
        return Err(PnpError::Degenerate { span_px });
    }
    let tilt = tilt(p.roll_rad, p.pitch_rad);
    let b = p.mount.body_from_camera;
    // world_from_camera = Rz(yaw) rest
    let rest = matmul(&tilt, &b);
    let (cam0, yaw0, opencv_body) = match p.opencv.and_then(|o| o.camera_in_world()) {
        Some((world_from_camera, camera_world)) => {
            let wfb = matmul(&world_from_camera, &transpose(&b));
            let off = mul(&wfb, p.mount.camera_in_body_m);
            (camera_world, wfb[1][0].atan2(wfb[0][0]), Some([camera_world[0] - off[0], camera_world[1] - off[1], camera_world[2] - off[2]]))
        }
        None => {
            let off = mul(&matmul(&rz(p.predicted_yaw_rad), &tilt), p.mount.camera_in_body_m);
            let q = p.predicted_body_world_m;
            ([q[0] + off[0], q[1] + off[1], q[2] + off[2]], p.predicted_yaw_rad, None)
        }
    };
    let s = refine_position_yaw_with_prior(&pts, &obs, &rest, cam0, yaw0, p.max_iter, p.yaw_prior)?;
    let rounds = if p.silhouette_corners.iter().any(|&c| c) { p.silhouette_rounds } else { 0 };
    let (mut s, mut obs) = silhouette_rounds(p, &rest, &used, &pts, s, obs, rounds);
    let (mut dropped, rms_all) = (None, s.rms);
    if let Some(rule) = p.drop_outlier.filter(|r| s.rms > r.above_rms && pts.len() >= r.min_corners.max(5)) {
        let better = best_without_one(p, &rest, &pts, &obs, &s).filter(|(_, b)| b.rms < rule.keep_below_frac * s.rms);
        // k indexes the used corners in order
        if let Some((k, best, corner)) = better.and_then(|(k, b)| Some((k, b, (0..8).filter(|&i| used[i]).nth(k)?))) {
            used[corner] = false;
            pts.remove(k);
            obs.remove(k);
            // the silhouette's offsets again, at the pose the outlier no longer pulls
            (s, _) = silhouette_rounds(p, &rest, &used, &pts, best, obs, rounds.min(1));
            dropped = Some(corner);
        }
    }
    let off = mul(&matmul(&rz(s.yaw_rad), &tilt), p.mount.camera_in_body_m);
    let body = [s.position[0] - off[0], s.position[1] - off[1], s.position[2] - off[2]];
    if !(body.iter().all(|v| v.is_finite()) && s.yaw_rad.is_finite()) {
        return Err(PnpError::NonFinite);
    }
    let centre: Vec3 = std::array::from_fn(|k| p.near_world_m.iter().chain(p.far_world_m).map(|q| q[k]).sum::<f64>() / 16.0);
    let distance_m = norm3([body[0] - centre[0], body[1] - centre[1], body[2] - centre[2]]);
    if !(distance_m <= crate::MAX_FIX_DISTANCE_M) {
        return Err(PnpError::TooFar { distance_m });
    }
    Ok(GateFix { body_world_m: body, yaw_rad: s.yaw_rad, rms: s.rms, used, opencv_body_world_m: opencv_body, distance_m, dropped, rms_all })
}

/// `rounds` times: the `used` corners moved from the silhouette to where the near face would
/// be at the solution, and solved again. Returns the last solution and the normalised points
/// it was solved on (the points as given where no round succeeded).
fn silhouette_rounds(p: &GateFixProblem<'_>, rest: &Mat3, used: &[bool; 8], pts: &[Vec3], mut s: Solution, mut obs: Vec<[f64; 2]>, rounds: usize) -> (Solution, Vec<[f64; 2]>) {
    'rounds: for _ in 0..rounds {
        let wfc = matmul(&rz(s.yaw_rad), rest);
        let (Some(near), Some(far)) = (project8(&p.camera, &wfc, s.position, p.near_world_m), project8(&p.camera, &wfc, s.position, p.far_world_m)) else {
            break;
        };
        let off = gate_prior::silhouette_offsets(&near, &far);
        let mut moved = Vec::with_capacity(obs.len());
        for i in (0..8).filter(|&i| used[i]) {
            let o = if p.silhouette_corners[i] { off[i] } else { [0.0, 0.0] };
            match p.camera.normalized([p.corners_px[i][0] - o[0], p.corners_px[i][1] - o[1]]) {
                Some(n) => moved.push(n),
                None => break 'rounds,
            }
        }
        match refine_position_yaw_with_prior(pts, &moved, rest, s.position, s.yaw_rad, p.max_iter, p.yaw_prior) {
            Ok(s2) if s2.position.iter().all(|v| v.is_finite()) && s2.yaw_rad.is_finite() => (s, obs) = (s2, moved),
            _ => break,
        }
    }
    (s, obs)
}

/// The best solution with one of the points left out, started at `s`: (its index, solution).
fn best_without_one(p: &GateFixProblem<'_>, rest: &Mat3, pts: &[Vec3], obs: &[[f64; 2]], s: &Solution) -> Option<(usize, Solution)> {
    let mut best: Option<(usize, Solution)> = None;
    let (mut sub_pts, mut sub_obs) = (Vec::with_capacity(pts.len()), Vec::with_capacity(pts.len()));
    for k in 0..pts.len() {
        sub_pts.clear();
        sub_obs.clear();
        sub_pts.extend(pts.iter().enumerate().filter(|(j, _)| *j != k).map(|(_, q)| *q));
        sub_obs.extend(obs.iter().enumerate().filter(|(j, _)| *j != k).map(|(_, q)| *q));
        let Ok(t) = refine_position_yaw_with_prior(&sub_pts, &sub_obs, rest, s.position, s.yaw_rad, p.max_iter, p.yaw_prior) else {
            continue;
        };
        if t.position.iter().all(|v| v.is_finite()) && t.yaw_rad.is_finite() && best.as_ref().is_none_or(|(_, b)| t.rms < b.rms) {
            best = Some((k, t));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    const CAM: Fisheye = Fisheye { fx: 400.0, fy: 400.0, cx: 600.0, cy: 360.0, k: [0.02, -0.01, 0.0, 0.0] };
    // camera looking along the body's x axis (OpenCV axes), mounted 0.1 m ahead of the body
    const MOUNT: Mount = Mount { body_from_camera: [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], camera_in_body_m: [0.1, 0.0, 0.0] };

    /// A gate 1.5 m (outer 2.1 m) square, 0.2 m deep, centred 8 m ahead along world x.
    fn gate() -> ([Vec3; 8], [Vec3; 8]) {
        let face = |x: f64| {
            let mut c = [[0.0; 3]; 8];
            for (k, s) in [1.05, 0.75].iter().enumerate() {
                for (j, (dy, dz)) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].iter().enumerate() {
                    c[4 * k + j] = [x, dy * s, -2.0 + dz * s];
                }
            }
            c
        };
        (face(7.9), face(8.1))
    }

    fn pose(roll: f64, pitch: f64, yaw: f64) -> Mat3 {
        matmul(&rz(yaw), &tilt(roll, pitch))
    }

    /// What the camera sees of the near face (the test's "mask corners": no silhouette).
    fn seen(body: Vec3, roll: f64, pitch: f64, yaw: f64, pts: &[Vec3; 8]) -> [[f64; 2]; 8] {
        let wfb = pose(roll, pitch, yaw);
        let off = mul(&wfb, MOUNT.camera_in_body_m);
        let cam = [body[0] + off[0], body[1] + off[1], body[2] + off[2]];
        project8(&CAM, &matmul(&wfb, &MOUNT.body_from_camera), cam, pts).unwrap()
    }

    fn problem<'a>(corners: &'a [[f64; 2]; 8], usable: &'a [bool; 8], g: &'a ([Vec3; 8], [Vec3; 8]), roll: f64, pitch: f64, rounds: usize) -> GateFixProblem<'a> {
        GateFixProblem {
            camera: CAM,
            mount: MOUNT,
            corners_px: corners,
            usable,
            near_world_m: &g.0,
            far_world_m: &g.1,
            roll_rad: roll,
            pitch_rad: pitch,
            predicted_body_world_m: [0.5, 0.6, -1.6],
            predicted_yaw_rad: 0.05,
            opencv: None,
            yaw_prior: None,
            silhouette_rounds: rounds,
            silhouette_corners: [true; 8],
            max_iter: 50,
            drop_outlier: None,
        }
    }

    #[test]
    fn random_and_hostile_corners_give_a_finite_fix_or_an_error() {
        let g = gate();
        let mut state = 0x5DEE_CE66_D1CE_4E5Bu64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let odd = [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300, -1e300, 0.0, 600.0];
        let mut fixes = 0;
        for case in 0..3000 {
            let body = [(next() % 200) as f64 / 100.0 - 1.0, (next() % 200) as f64 / 100.0 - 1.0, -2.0 + (next() % 100) as f64 / 100.0];
            let mut corners = seen(body, 0.05, -0.1, 0.02, &g.0);
            for c in corners.iter_mut() {
                match next() % 8 {
                    0 => *c = [odd[(next() % 7) as usize], c[1]],
                    1 => *c = [c[0] + (next() % 4000) as f64 / 10.0 - 200.0, c[1] + (next() % 4000) as f64 / 10.0 - 200.0],
                    _ => {}
                }
            }
            let usable: [bool; 8] = std::array::from_fn(|_| next() % 5 != 0);
            let (roll, pitch) = if case % 11 == 0 { (odd[(next() % 7) as usize], 0.0) } else { (0.05, -0.1) };
            let mut pb = problem(&corners, &usable, &g, roll, pitch, (next() % 3) as usize);
            pb.max_iter = 1 + (next() % 80) as usize;
            if let Ok(f) = gate_fix(&pb) {
                fixes += 1;
                assert!(f.body_world_m.iter().all(|v| v.is_finite()) && f.yaw_rad.is_finite() && f.distance_m <= crate::MAX_FIX_DISTANCE_M, "case {case}: {f:?}");
                assert!(f.used.iter().filter(|&&u| u).count() >= 3);
            }
        }
        assert!(fixes > 300, "only {fixes} fixes: the test no longer exercises the success path");
    }

    #[test]
    fn coincident_corners_and_bad_settings_give_no_fix() {
        let g = gate();
        let usable = [true; 8];
        let one_pixel = [[600.0, 360.0]; 8];
        assert!(matches!(gate_fix(&problem(&one_pixel, &usable, &g, 0.0, 0.0, 1)), Err(PnpError::Degenerate { .. })));
        let mut line = [[0.0; 2]; 8];
        for (i, c) in line.iter_mut().enumerate() {
            *c = [500.0 + 20.0 * i as f64, 360.0];  // collinear: no height to the gate
        }
        assert!(matches!(gate_fix(&problem(&line, &usable, &g, 0.0, 0.0, 1)), Err(PnpError::Degenerate { .. })));
        let corners = seen([0.3, 0.4, -1.8], 0.0, 0.0, 0.0, &g.0);
        let mut endless = problem(&corners, &usable, &g, 0.0, 0.0, usize::MAX);
        assert!(matches!(gate_fix(&endless), Err(PnpError::BadSetting(_))));
        endless.silhouette_rounds = 1;
        endless.max_iter = 0;
        assert!(matches!(gate_fix(&endless), Err(PnpError::BadSetting(_))));
    }

    #[test]
    fn finds_the_body_from_the_prediction_with_the_camera_offset() {
        let g = gate();
        let (body, roll, pitch, yaw) = ([0.3, 0.4, -1.8], 0.1, -0.15, 0.12);
        let corners = seen(body, roll, pitch, yaw, &g.0);
        let usable = [true; 8];
        // no silhouette rounds: the corners are the near face's exactly
        let f = gate_fix(&problem(&corners, &usable, &g, roll, pitch, 0)).unwrap();
        for k in 0..3 {
            assert!((f.body_world_m[k] - body[k]).abs() < 1e-6, "{:?}", f);
        }
        assert!((f.yaw_rad - yaw).abs() < 1e-8 && f.rms < 1e-9 && f.used == [true; 8] && f.opencv_body_world_m.is_none());
        // three corners are enough; a NaN corner is not used
        let mut few = corners;
        few[1] = [f64::NAN, 0.0];
        let usable4 = [true, true, true, true, false, false, false, false];
        let f3 = gate_fix(&problem(&few, &usable4, &g, roll, pitch, 0)).unwrap();
        assert_eq!(f3.used, [true, false, true, true, false, false, false, false]);
        assert!((0..3).all(|k| (f3.body_world_m[k] - body[k]).abs() < 1e-5), "{:?}", f3);
        assert!(matches!(gate_fix(&problem(&few, &[true, true, false, false, false, false, false, false], &g, roll, pitch, 0)), Err(PnpError::TooFewPoints { got: 1 })));
    }

    #[test]
    fn one_wrong_corner_is_left_out_and_a_turned_mount_leaves_all_in() {
        let g = gate();
        let (body, roll, pitch, yaw) = ([0.3, 0.4, -1.8], 0.1, -0.15, 0.12);
        let usable = [true; 8];
        let rule = OutlierDrop { above_rms: 6.0 / CAM.fx, keep_below_frac: 0.5, min_corners: 5 };
        let err = |f: &GateFix| ((0..3).map(|k| (f.body_world_m[k] - body[k]).powi(2)).sum::<f64>()).sqrt();
        let mut corners = seen(body, roll, pitch, yaw, &g.0);
        corners[5][0] += 30.0; // snake-gate slid along a side
        let mut pr = problem(&corners, &usable, &g, roll, pitch, 0);
        let kept = gate_fix(&pr).unwrap();
        pr.drop_outlier = Some(rule);
        let fixed = gate_fix(&pr).unwrap();
        assert!(kept.dropped.is_none() && kept.rms * CAM.fx > 6.0 && err(&kept) > 0.05, "{kept:?}");
        assert_eq!(fixed.dropped, Some(5));
        assert!(!fixed.used[5] && fixed.used.iter().filter(|&&u| u).count() == 7 && fixed.rms_all == kept.rms && kept.rms_all == kept.rms);
        assert!(err(&fixed) < 1e-5 && fixed.rms < 1e-8, "{fixed:?}");
        // below the trigger nothing is tried
        pr.drop_outlier = Some(OutlierDrop { above_rms: 1.1 * kept.rms, ..rule });
        assert!(gate_fix(&pr).unwrap().dropped.is_none());
        // a mount turned 10 deg about the body's z, banked 35 deg: every corner is off a little
        // and leaving one out fits barely better, so all stay in
        let (roll, yaw) = (0.6, 0.1);
        let corners = seen(body, roll, pitch, yaw, &g.0);
        let mut pr = problem(&corners, &usable, &g, roll, pitch, 0);
        pr.mount.body_from_camera = matmul(&rz(10f64.to_radians()), &MOUNT.body_from_camera);
        pr.drop_outlier = Some(OutlierDrop { above_rms: 0.0, ..rule });
        let turned = gate_fix(&pr).unwrap();
        assert!(turned.rms * CAM.fx > 1.0 && turned.dropped.is_none(), "{turned:?}");
    }

    #[test]
    fn silhouette_rounds_undo_the_frame_depth() {
        let g = gate();
        let (body, roll, pitch, yaw) = ([1.0, 2.5, -1.8], 0.0, 0.0, -0.3); // 7 m off and to the side: the depth shows
        let wfb = pose(roll, pitch, yaw);
        let off = mul(&wfb, MOUNT.camera_in_body_m);
        let cam = [body[0] + off[0], body[1] + off[1], body[2] + off[2]];
        let wfc = matmul(&wfb, &MOUNT.body_from_camera);
        let near = project8(&CAM, &wfc, cam, &g.0).unwrap();
        let far = project8(&CAM, &wfc, cam, &g.1).unwrap();
        let silhouette = gate_prior::frame_silhouette(&near, &far);
        let usable = [true; 8];
        let err = |f: &GateFix| ((0..3).map(|k| (f.body_world_m[k] - body[k]).powi(2)).sum::<f64>()).sqrt();
        let naive = gate_fix(&problem(&silhouette, &usable, &g, roll, pitch, 0)).unwrap();
        let fixed = gate_fix(&problem(&silhouette, &usable, &g, roll, pitch, 1)).unwrap();
        // measured: 0.43 m without, 0.28 m with one round (more rounds: 0.278; the offsets
        // jump where a silhouette corner changes face, which leaves a second fixed point)
        assert!(err(&naive) > 0.2, "the silhouette biases a near-face solve: {}", err(&naive));
        assert!(err(&fixed) < 0.7 * err(&naive), "{} vs {}", err(&fixed), err(&naive));
    }

    #[test]
    fn silhouette_corners_choose_which_corners_the_rounds_move() {
        // a network that marks the near face's outline but the silhouette's opening: moving
        // only the inner corners is better than moving none or all
        let g = gate();
        let (body, roll, pitch, yaw) = ([1.0, 2.5, -1.8], 0.0, 0.0, -0.3);
        let wfb = pose(roll, pitch, yaw);
        let off = mul(&wfb, MOUNT.camera_in_body_m);
        let cam = [body[0] + off[0], body[1] + off[1], body[2] + off[2]];
        let wfc = matmul(&wfb, &MOUNT.body_from_camera);
        let near = project8(&CAM, &wfc, cam, &g.0).unwrap();
        let silhouette = gate_prior::frame_silhouette(&near, &project8(&CAM, &wfc, cam, &g.1).unwrap());
        let mixed: [[f64; 2]; 8] = std::array::from_fn(|i| if i < 4 { near[i] } else { silhouette[i] });
        let usable = [true; 8];
        let err = |corners: [bool; 8]| {
            let mut pr = problem(&mixed, &usable, &g, roll, pitch, 1);
            pr.silhouette_corners = corners;
            let f = gate_fix(&pr).unwrap();
            ((0..3).map(|k| (f.body_world_m[k] - body[k]).powi(2)).sum::<f64>()).sqrt()
        };
        let inner = [false, false, false, false, true, true, true, true];
        let (e_none, e_all, e_inner) = (err([false; 8]), err([true; 8]), err(inner));
        assert!(e_inner < 0.7 * e_none && e_inner < e_all, "inner {e_inner:.3}, none {e_none:.3}, all {e_all:.3}");
    }

    #[test]
    fn starts_from_opencv_when_finite_and_reports_its_body() {
        let g = gate();
        let (body, roll, pitch, yaw) = ([0.3, 0.4, -1.8], 0.05, -0.1, 0.2);
        let corners = seen(body, roll, pitch, yaw, &g.0);
        // OpenCV's pose of this camera: camera from gate, with the gate frame = the world here
        let wfb = pose(roll, pitch, yaw);
        let wfc = matmul(&wfb, &MOUNT.body_from_camera);
        let off = mul(&wfb, MOUNT.camera_in_body_m);
        let cam = [body[0] + off[0], body[1] + off[1], body[2] + off[2]];
        let cfw = transpose(&wfc);
        // rvec of cfw by the axis-angle of the rotation matrix
        let angle = ((cfw[0][0] + cfw[1][1] + cfw[2][2] - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
        let axis = [cfw[2][1] - cfw[1][2], cfw[0][2] - cfw[2][0], cfw[1][0] - cfw[0][1]];
        let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
        let rvec = [axis[0] / n * angle, axis[1] / n * angle, axis[2] / n * angle];
        let r = rodrigues(rvec);
        for i in 0..3 {
            for j in 0..3 {
                assert!((r[i][j] - cfw[i][j]).abs() < 1e-9);
            }
        }
        let t = mul(&cfw, [-cam[0], -cam[1], -cam[2]]);
        let identity = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let usable = [true; 8];
        let mut pr = problem(&corners, &usable, &g, roll, pitch, 0);
        pr.predicted_body_world_m = [5.0, -3.0, -1.0]; // far off: only OpenCV's start is good
        pr.opencv = Some(OpenCvPose { rvec, tvec: t, world_from_gate: identity, gate_center_world_m: [0.0; 3] });
        let f = gate_fix(&pr).unwrap();
        let ob = f.opencv_body_world_m.unwrap();
        for k in 0..3 {
            assert!((f.body_world_m[k] - body[k]).abs() < 1e-6 && (ob[k] - body[k]).abs() < 1e-9);
        }
        // a non-finite OpenCV pose falls back to the prediction
        pr.opencv = Some(OpenCvPose { rvec: [f64::NAN, 0.0, 0.0], tvec: t, world_from_gate: identity, gate_center_world_m: [0.0; 3] });
        pr.predicted_body_world_m = [0.5, 0.6, -1.6];
        let f = gate_fix(&pr).unwrap();
        assert!(f.opencv_body_world_m.is_none() && (f.body_world_m[0] - body[0]).abs() < 1e-6);
    }
}
