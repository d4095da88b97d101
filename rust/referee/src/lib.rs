//! The referee's screen of a batch of truth samples (racer/sim/referee.py's `judge`): every
//! sample in every gate's frame, whether the drone is airborne by it, and which samples may
//! end the run or pass a gate ("odd": not finite, at the floor, out of the hall, within the
//! collision radius of a gate's frame, or across a gate's plane). Only the odd samples go on
//! to the referee's sample-by-sample rules, in Python. NaN compares false everywhere, as in
//! numpy.

/// Bars and legs of one gate as boxes in its frame (x along its normal, y right, z down).
pub const BOXES: usize = 6;

#[derive(Debug, Clone)]
pub struct Gate {
    pub centre_ned_m: [f64; 3],
    /// Columns are the gate's axes in the world: gate-frame q = (p - centre) · world_from_gate.
    pub world_from_gate: [[f64; 3]; 3],
    pub box_centres_m: [[f64; 3]; BOXES],
    pub box_halves_m: [[f64; 3]; BOXES],
    /// How far along its normal any part of the gate reaches.
    pub reach_x_m: f64,
}

#[derive(Debug, Clone)]
pub struct Limits {
    pub podium_height_m: f64,
    pub airborne_height_m: f64,
    pub floor_clearance_m: f64,
    pub ceiling_m: f64,
    /// The hall's north-east bounds.
    pub lo_ne_m: [f64; 2],
    pub hi_ne_m: [f64; 2],
    pub collision_radius_m: f64,
}

/// What the screen finds for a batch of N samples over G gates.
#[derive(Debug, Clone, PartialEq)]
pub struct Screen {
    /// Row-major (N, G, 3): sample n in gate g's frame.
    pub q_gate_m: Vec<f64>,
    pub airborne: Vec<bool>,
    pub odd: Vec<bool>,
}

/// A point in a gate's frame.
pub fn to_gate(gate: &Gate, p_ned_m: &[f64; 3]) -> [f64; 3] {
    let rel = [
        p_ned_m[0] - gate.centre_ned_m[0],
        p_ned_m[1] - gate.centre_ned_m[1],
        p_ned_m[2] - gate.centre_ned_m[2],
    ];
    let r = &gate.world_from_gate;
    let mut q = [0.0; 3];
    for (i, qi) in q.iter_mut().enumerate() {
        *qi = rel[0] * r[0][i] + rel[1] * r[1][i] + rel[2] * r[2][i];
    }
    q
}

/// Distance from a gate-frame point to the nearest of the gate's boxes (0 inside one).
pub fn frame_distance(gate: &Gate, q: &[f64; 3]) -> f64 {
    (0..BOXES)
        .map(|b| {
            let s: f64 = (0..3)
                .map(|k| {
                    ((q[k] - gate.box_centres_m[b][k]).abs() - gate.box_halves_m[b][k])
                        .max(0.0)
                        .powi(2)
                })
                .sum();
            s.sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

/// The screen of consecutive samples `positions_ned_m`; `airborne` and `last_x_m` (each
/// gate's normal coordinate of the sample before the batch, None for the first batch) carry
/// the referee's state across batches.
pub fn screen(
    gates: &[Gate],
    limits: &Limits,
    positions_ned_m: &[[f64; 3]],
    airborne: bool,
    last_x_m: Option<&[f64]>,
) -> Screen {
    let g_n = gates.len();
    let n = positions_ned_m.len();
    let mut q_gate_m = Vec::with_capacity(n * g_n * 3);
    let mut air = Vec::with_capacity(n);
    let mut odd = Vec::with_capacity(n);
    let mut was_air = airborne;
    let mut x_prev: Vec<f64> = match last_x_m {
        Some(x) if x.len() == g_n => x.to_vec(),
        _ => vec![f64::NAN; g_n],
    };
    for p in positions_ned_m {
        let h = -p[2];
        was_air = was_air || h > limits.podium_height_m + limits.airborne_height_m;
        let finite = p.iter().all(|v| v.is_finite());
        let mut o = !finite
            || (was_air && h < limits.floor_clearance_m)
            || h < limits.podium_height_m - 0.05
            || h > limits.ceiling_m
            || p[0] < limits.lo_ne_m[0]
            || p[1] < limits.lo_ne_m[1]
            || p[0] > limits.hi_ne_m[0]
            || p[1] > limits.hi_ne_m[1];
        let mut near_frame = f64::INFINITY;
        for (gate, xp) in gates.iter().zip(x_prev.iter_mut()) {
            let q = to_gate(gate, p);
            if q[0].abs() < gate.reach_x_m + limits.collision_radius_m {
                near_frame = near_frame.min(frame_distance(gate, &q));
            }
            o |= *xp < 0.0 && q[0] >= 0.0;
            *xp = q[0];
            q_gate_m.extend_from_slice(&q);
        }
        o |= near_frame < limits.collision_radius_m;
        air.push(was_air);
        odd.push(o);
    }
    Screen {
        q_gate_m,
        airborne: air,
        odd,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gate_at(north_m: f64) -> Gate {
        // facing north: the gate's x is the world's north
        let mut box_centres_m = [[0.0, 0.0, 1e9]; BOXES];
        let mut box_halves_m = [[0.0; 3]; BOXES];
        box_centres_m[0] = [0.0, 0.0, -0.75]; // top bar
        box_halves_m[0] = [0.05, 0.85, 0.1];
        box_centres_m[1] = [0.0, 0.0, 0.75]; // bottom bar
        box_halves_m[1] = [0.05, 0.85, 0.1];
        Gate {
            centre_ned_m: [north_m, 0.0, -2.0],
            world_from_gate: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            box_centres_m,
            box_halves_m,
            reach_x_m: 0.05,
        }
    }

    fn limits() -> Limits {
        Limits {
            podium_height_m: 0.0,
            airborne_height_m: 0.3,
            floor_clearance_m: 0.05,
            ceiling_m: 8.0,
            lo_ne_m: [-20.0, -20.0],
            hi_ne_m: [20.0, 20.0],
            collision_radius_m: 0.2,
        }
    }

    #[test]
    fn a_clean_climb_is_not_odd_and_becomes_airborne() {
        let s = screen(
            &[gate_at(10.0)],
            &limits(),
            &[[0.0, 0.0, -0.1], [0.0, 0.0, -0.5], [0.0, 0.0, -1.0]],
            false,
            None,
        );
        assert_eq!(s.odd, vec![false, false, false]);
        assert_eq!(s.airborne, vec![false, true, true]);
        assert_eq!(&s.q_gate_m[..3], &[-10.0, 0.0, 1.9]);
    }

    #[test]
    fn the_floor_the_hall_a_bar_a_plane_and_nan_are_odd() {
        let l = limits();
        let g = [gate_at(10.0)];
        // airborne, then down to the floor
        assert_eq!(
            screen(&g, &l, &[[0.0, 0.0, -0.01]], true, None).odd,
            vec![true]
        );
        // out of the hall, above the ceiling
        assert_eq!(
            screen(&g, &l, &[[25.0, 0.0, -2.0], [0.0, 0.0, -9.0]], true, None).odd,
            vec![true, true]
        );
        // through the top bar's box
        assert_eq!(
            screen(&g, &l, &[[10.0, 0.0, -2.75]], true, None).odd,
            vec![true]
        );
        // across the plane inside the opening: odd only on the sample that crosses
        let s = screen(
            &g,
            &l,
            &[
                [9.0, 0.0, -2.0],
                [9.9, 0.0, -2.0],
                [10.1, 0.0, -2.0],
                [10.5, 0.0, -2.0],
            ],
            true,
            None,
        );
        assert_eq!(s.odd, vec![false, false, true, false]);
        // the crossing between two batches, carried by last_x
        assert_eq!(
            screen(&g, &l, &[[10.1, 0.0, -2.0]], true, Some(&[-0.1])).odd,
            vec![true]
        );
        assert_eq!(
            screen(&g, &l, &[[f64::NAN, 0.0, -2.0]], true, None).odd,
            vec![true]
        );
    }

    #[test]
    fn frame_distance_is_zero_inside_a_box_and_euclidean_outside() {
        let g = gate_at(0.0);
        assert_eq!(frame_distance(&g, &[0.0, 0.0, -0.75]), 0.0);
        let d = frame_distance(&g, &[0.35, 0.0, -0.75]);
        assert!((d - 0.3).abs() < 1e-12, "{d}");
    }
}
