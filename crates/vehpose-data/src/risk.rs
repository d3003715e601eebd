//! Pedestrian–vehicle risk from a forecast (issue 18): how close a forecast body comes to a
//! vehicle whose future is extrapolated, and when.
//!
//! **Assumption:** over the forecast horizon a vehicle keeps the velocity and yaw rate of its
//! last two observations (constant turn rate and speed: the box moves along a circular arc,
//! or a straight line when the yaw rate is below [`STRAIGHT_YAW_RATE`], its height
//! unchanged). This is the usual short-horizon model of a tracker's prediction step; it
//! misses braking and yielding, which is why the margin should not be taken for a
//! guarantee.

use crate::geometry::{VehicleBox, wrap_angle};
use crate::skeleton::Pose;

/// Yaw rates below this (rad/s) extrapolate on a straight line.
pub const STRAIGHT_YAW_RATE: f64 = 1e-6;

/// A pedestrian–vehicle pair is flagged when the body comes closer than this to the
/// vehicle within the forecast, unless told otherwise (m).
pub const MARGIN_M: f64 = 1.0;

/// The box whose 8 corners (Waymo order, as [`VehicleBox::corners`] gives them) are `c`:
/// the corners' mean, the bottom face's edges for length, width and heading, the vertical
/// edge for the height.
pub fn box_from_corners(c: &[[f64; 3]; 8]) -> VehicleBox {
    let mean = |a: usize| c.iter().map(|p| p[a]).sum::<f64>() / 8.0;
    let (dx, dy) = (c[0][0] - c[1][0], c[0][1] - c[1][1]);
    VehicleBox {
        center: [mean(0), mean(1), mean(2)],
        length: dx.hypot(dy),
        width: (c[1][0] - c[2][0]).hypot(c[1][1] - c[2][1]),
        height: c[4][2] - c[0][2],
        heading: dy.atan2(dx),
    }
}

/// How a risk flag agrees with the truth's over pedestrian–vehicle pairs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct FlagTally {
    pub true_positive: usize,
    pub false_positive: usize,
    pub false_negative: usize,
    pub true_negative: usize,
}

impl FlagTally {
    /// Counts one pair.
    pub fn add(&mut self, flagged: bool, truth: bool) {
        match (flagged, truth) {
            (true, true) => self.true_positive += 1,
            (true, false) => self.false_positive += 1,
            (false, true) => self.false_negative += 1,
            (false, false) => self.true_negative += 1,
        }
    }

    /// Flagged pairs that are flagged in the truth too (`None` when nothing is flagged).
    pub fn precision(&self) -> Option<f64> {
        let n = self.true_positive + self.false_positive;
        (n > 0).then(|| self.true_positive as f64 / n as f64)
    }

    /// Pairs flagged in the truth that are flagged (`None` when the truth flags none).
    pub fn recall(&self) -> Option<f64> {
        let n = self.true_positive + self.false_negative;
        (n > 0).then(|| self.true_positive as f64 / n as f64)
    }
}

/// The risk flag of a forecast against the truth's, over every (sample, vehicle) pair of an
/// evaluation: the truth's flag from the true future of the bodies and the boxes, the
/// forecast's from the forecast bodies and the boxes extrapolated from the last two observed
/// frames (module docs).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct RiskEvaluation {
    pub margin_m: f64,
    pub pairs: usize,
    /// Pairs the truth flags.
    pub truth_flagged: usize,
    pub model: FlagTally,
    pub constant_velocity: FlagTally,
}

impl RiskEvaluation {
    /// One paragraph for a report.
    pub fn markdown(&self) -> String {
        let pct = |x: Option<f64>| x.map_or("–".to_string(), |v| format!("{:.0} %", 100.0 * v));
        let line = |name: &str, t: &FlagTally| {
            format!(
                "| {name} | {} | {} | {} |\n",
                t.true_positive + t.false_positive,
                pct(t.precision()),
                pct(t.recall())
            )
        };
        format!(
            "Risk flag: a body within {} m of a vehicle during the forecast ({} of {} \
             pedestrian–vehicle pairs in the truth; the forecasts' vehicles extrapolated at \
             constant speed and yaw rate).\n\n| forecast | flagged | precision | recall |\n\
             | --- | --- | --- | --- |\n{}{}",
            self.margin_m,
            self.truth_flagged,
            self.pairs,
            line("network", &self.model),
            line("constant velocity", &self.constant_velocity)
        )
    }
}

/// The box `tau` seconds after `last` for a vehicle that was `prev` `dt` seconds before
/// `last`, at constant speed and yaw rate (see the module docs). With `dt` ≤ 0 (one
/// observation) the vehicle is taken to stand still.
pub fn extrapolate(prev: &VehicleBox, last: &VehicleBox, dt: f64, tau: f64) -> VehicleBox {
    if dt <= 0.0 {
        return *last;
    }
    let (vx, vy) = (
        (last.center[0] - prev.center[0]) / dt,
        (last.center[1] - prev.center[1]) / dt,
    );
    let turn = wrap_angle(last.heading - prev.heading);
    let omega = turn / dt;
    // On an arc the chord between the two observations lags the direction of travel at
    // the last one by half the turn, and is shorter than the arc by sin(x)/x.
    let half = turn / 2.0;
    let arc = if half.abs() < 1e-9 {
        1.0
    } else {
        half / half.sin()
    };
    let speed = vx.hypot(vy) * arc;
    let phi = vy.atan2(vx) + half;
    let (dx, dy) = if omega.abs() < STRAIGHT_YAW_RATE {
        (speed * phi.cos() * tau, speed * phi.sin() * tau)
    } else {
        let r = speed / omega;
        (
            r * ((phi + omega * tau).sin() - phi.sin()),
            r * (phi.cos() - (phi + omega * tau).cos()),
        )
    };
    VehicleBox {
        center: [last.center[0] + dx, last.center[1] + dy, last.center[2]],
        heading: wrap_angle(last.heading + omega * tau),
        ..*last
    }
}

/// Distance from `p` to the box (0 inside), metres.
pub fn distance_to_box(p: [f64; 3], b: &VehicleBox) -> f64 {
    let (s, c) = b.heading.sin_cos();
    let d = [p[0] - b.center[0], p[1] - b.center[1], p[2] - b.center[2]];
    let local = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]];
    let half = [b.length / 2.0, b.width / 2.0, b.height / 2.0];
    let out: f64 = (0..3)
        .map(|a| (local[a].abs() - half[a]).max(0.0).powi(2))
        .sum();
    out.sqrt()
}

/// The closest approach of a body's future to a vehicle's.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Approach {
    /// Least distance between any joint and the box, metres.
    pub distance_m: f64,
    /// Future frame (1-based) where it happens.
    pub frame: usize,
    /// The joint closest then.
    pub joint: usize,
    /// The closest point of the body then (world frame).
    pub point: [f64; 3],
}

/// The closest approach between the future poses `poses[k]` and the boxes `boxes[k]` (frame
/// `k + 1` of the horizon each); `None` when either is empty.
pub fn closest_approach(poses: &[Pose], boxes: &[VehicleBox]) -> Option<Approach> {
    let mut best: Option<Approach> = None;
    for (k, (pose, b)) in poses.iter().zip(boxes).enumerate() {
        for (j, &p) in pose.iter().enumerate() {
            let d = distance_to_box(p, b);
            if best.is_none_or(|a| d < a.distance_m) {
                best = Some(Approach {
                    distance_m: d,
                    frame: k + 1,
                    joint: j,
                    point: p,
                });
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car(x: f64, y: f64, heading: f64) -> VehicleBox {
        VehicleBox {
            center: [x, y, 0.8],
            length: 4.0,
            width: 2.0,
            height: 1.6,
            heading,
        }
    }

    #[test]
    fn distance_is_zero_inside_and_euclidean_outside() {
        let b = car(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        assert_eq!(distance_to_box([0.5, 1.0, 0.8], &b), 0.0);
        // Turned by 90°: the box spans x ±1, y ±2.
        assert!((distance_to_box([3.0, 0.0, 0.8], &b) - 2.0).abs() < 1e-12);
        assert!((distance_to_box([0.0, 5.0, 0.8], &b) - 3.0).abs() < 1e-12);
        assert!((distance_to_box([4.0, 6.0, 0.8], &b) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn extrapolation_keeps_speed_and_yaw_rate() {
        // Straight at 10 m/s along x.
        let b = extrapolate(&car(0.0, 0.0, 0.0), &car(1.0, 0.0, 0.0), 0.1, 0.5);
        assert!((b.center[0] - 6.0).abs() < 1e-9 && b.center[1].abs() < 1e-9);
        // A quarter circle of radius 10 m at 1 rad/s: after π/2 s the car has turned 90°
        // and moved (10, 10) from where it was.
        let r = 10.0_f64;
        let dt: f64 = 0.01;
        let prev = car(r * (-dt).sin(), r - r * (-dt).cos(), -dt);
        let last = car(0.0, 0.0, 0.0);
        let b = extrapolate(&prev, &last, dt, std::f64::consts::FRAC_PI_2);
        assert!(
            (b.center[0] - r).abs() < 1e-9 && (b.center[1] - r).abs() < 1e-9,
            "{b:?}"
        );
        assert!((b.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        // One observation: standing.
        assert_eq!(extrapolate(&last, &last, 0.0, 3.0), last);
    }

    #[test]
    fn a_box_is_read_back_from_its_corners_and_the_tally_counts() {
        let b = car(3.0, -2.0, 2.5);
        let back = box_from_corners(&b.corners());
        for (x, y) in [
            (back.center[0], b.center[0]),
            (back.center[1], b.center[1]),
            (back.center[2], b.center[2]),
            (back.length, b.length),
            (back.width, b.width),
            (back.height, b.height),
            (back.heading, b.heading),
        ] {
            assert!((x - y).abs() < 1e-12, "{back:?} vs {b:?}");
        }
        let mut t = FlagTally::default();
        for (f, truth) in [(true, true), (true, false), (false, true), (false, true)] {
            t.add(f, truth);
        }
        assert_eq!(t.precision(), Some(0.5));
        assert_eq!(t.recall(), Some(1.0 / 3.0));
        assert_eq!(FlagTally::default().precision(), None);
    }

    #[test]
    fn the_closest_approach_names_frame_joint_and_point() {
        let mut poses = vec![[[10.0, 0.0, 1.0]; 15]; 3];
        poses[2][7] = [3.5, 0.0, 1.0];
        let boxes = vec![car(0.0, 0.0, 0.0); 3];
        let a = closest_approach(&poses, &boxes).unwrap();
        assert_eq!((a.frame, a.joint, a.point), (3, 7, [3.5, 0.0, 1.0]));
        assert!((a.distance_m - 1.5).abs() < 1e-12);
        assert!(closest_approach(&[], &boxes).is_none());
    }
}
