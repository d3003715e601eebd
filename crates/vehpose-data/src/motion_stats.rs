//! How pedestrians move in a scene set: speed, acceleration, turn rate and the angle between
//! where a body faces and where it travels, per frame. Issue 29: a recipe tuned on the
//! synthetic street met real tracks whose pedestrians move otherwise (22 % of the moving
//! ones in lifted real logs face more than 90° away from their travel, 0.3 % in the demo's
//! scenes); these distributions, drawn side by side (`vehpose_viz::motion_histograms`),
//! show where the synthetic world differs from a real one.

use serde::{Deserialize, Serialize};

use crate::format::SceneSet;
use crate::scene::Scene;
use crate::skeleton::{Pose, ROOT, Skeleton};

/// Half-width (s) of the central difference that gives a root's velocity.
pub const VELOCITY_HALF_WINDOW_S: f64 = 0.2;
/// A pedestrian counts as moving, for the turn rate and the facing angle, from this
/// horizontal speed (m/s): the lift's walking threshold.
pub const MOVING_SPEED: f64 = 0.4;

/// Per-frame motion values of every pedestrian of a set, pooled.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MotionStats {
    /// Horizontal root speed (m/s), every frame with a velocity.
    pub speed: Vec<f64>,
    /// Magnitude of the horizontal acceleration (m/s²), from velocities
    /// 2 · [`VELOCITY_HALF_WINDOW_S`] apart.
    pub acceleration: Vec<f64>,
    /// Absolute turn rate of the direction of travel (°/s), while moving.
    pub turn_rate: Vec<f64>,
    /// Angle between the body's facing (hips and shoulders) and the direction of travel
    /// (°, 0–180), while moving.
    pub facing_vs_travel: Vec<f64>,
}

impl MotionStats {
    /// Share of the moving frames whose facing is more than `deg` away from the travel.
    pub fn share_facing_away(&self, deg: f64) -> f64 {
        share(&self.facing_vs_travel, |v| v > deg)
    }

    /// Share of the frames with a velocity where the pedestrian moves.
    pub fn share_moving(&self) -> f64 {
        share(&self.speed, |v| v >= MOVING_SPEED)
    }

    /// The values of every scene of `set` ([`MotionStats::add_scene`]).
    pub fn of_set(set: &SceneSet) -> crate::Result<Self> {
        let mut out = Self::default();
        for i in 0..set.len() {
            out.add_scene(&set.read_scene(i)?, set.skeleton());
        }
        Ok(out)
    }

    /// Adds the frames of every pedestrian of `scene` whose poses are in `skeleton`.
    pub fn add_scene(&mut self, scene: &Scene, skeleton: Skeleton) {
        let ts: Vec<f64> = scene
            .timestamps_us
            .iter()
            .map(|&t| t as f64 * 1e-6)
            .collect();
        if ts.len() < 3 {
            return;
        }
        let dt = (ts[ts.len() - 1] - ts[0]) / (ts.len() - 1) as f64;
        let h = ((VELOCITY_HALF_WINDOW_S / dt).round() as usize).max(1);
        for track in &scene.pedestrians {
            let v: Vec<Option<[f64; 2]>> = (0..track.poses.len())
                .map(|t| velocity(&track.poses, &ts, t, h))
                .collect();
            for t in 0..v.len() {
                let Some(vt) = v[t] else { continue };
                let speed = vt[0].hypot(vt[1]);
                self.speed.push(speed);
                let (before, after) = (
                    t.checked_sub(h).and_then(|a| v[a]),
                    v.get(t + h).copied().flatten(),
                );
                if let (Some(a), Some(b)) = (before, after) {
                    let span = ts[t + h] - ts[t - h];
                    self.acceleration
                        .push((b[0] - a[0]).hypot(b[1] - a[1]) / span);
                    let moving = |w: [f64; 2]| w[0].hypot(w[1]) >= MOVING_SPEED;
                    if moving(a) && moving(b) {
                        let turn = angle_between(a, b);
                        self.turn_rate.push(turn / span);
                    }
                }
                if speed >= MOVING_SPEED
                    && let Some(Some(pose)) = track.poses.get(t)
                    && let Some(f) = facing(pose, skeleton)
                {
                    self.facing_vs_travel.push(angle_between(f, vt));
                }
            }
        }
    }
}

fn share(values: &[f64], pick: impl Fn(f64) -> bool) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.iter().filter(|&&v| pick(v)).count() as f64 / values.len() as f64
}

/// The horizontal root velocity at frame `t` by the central difference over ±`h` frames,
/// when the pose is present at both ends.
fn velocity(poses: &[Option<Pose>], ts: &[f64], t: usize, h: usize) -> Option<[f64; 2]> {
    let (a, b) = (t.checked_sub(h)?, t + h);
    let (pa, pb) = (poses.get(a)?.as_ref()?, poses.get(b)?.as_ref()?);
    let span = ts[b] - ts[a];
    (span > 0.0).then(|| {
        [
            (pb[ROOT][0] - pa[ROOT][0]) / span,
            (pb[ROOT][1] - pa[ROOT][1]) / span,
        ]
    })
}

/// The body's horizontal facing: the forward normal of the sum of its hip and shoulder
/// lines (left minus right, crossed with z up), as the network's facing frame reads it.
pub fn facing(pose: &Pose, skeleton: Skeleton) -> Option<[f64; 2]> {
    let [lh, rh, ls, rs] = skeleton.hips_and_shoulders();
    let across = |a: usize| pose[lh][a] - pose[rh][a] + pose[ls][a] - pose[rs][a];
    let (fx, fy) = (across(1), -across(0));
    let n = fx.hypot(fy);
    (n > 1e-6).then(|| [fx / n, fy / n])
}

/// The angle between two horizontal directions, degrees in 0–180.
fn angle_between(a: [f64; 2], b: [f64; 2]) -> f64 {
    let cross = a[0] * b[1] - a[1] * b[0];
    let dot = a[0] * b[0] + a[1] * b[1];
    cross.atan2(dot).abs().to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::PedestrianTrack;

    /// A body facing `yaw` with its root at `(x, y)`: hips and shoulders 0.3 m across.
    fn body(yaw: f64, x: f64, y: f64) -> Pose {
        let mut p = [[0.0; 3]; crate::skeleton::NUM_JOINTS];
        let left = [-(yaw.sin()), yaw.cos()];
        let [lh, rh, ls, rs] = Skeleton::Mrt.hips_and_shoulders();
        for (j, s) in [(lh, 0.15), (rh, -0.15), (ls, 0.15), (rs, -0.15)] {
            p[j] = [x + s * left[0], y + s * left[1], 1.0];
        }
        p[ROOT] = [x, y, 1.0];
        p
    }

    fn scene(poses: Vec<Option<Pose>>) -> Scene {
        Scene {
            id: "s".into(),
            source: "test".into(),
            split: None,
            timestamps_us: (0..poses.len() as i64).map(|t| t * 100_000).collect(),
            pedestrians: vec![PedestrianTrack {
                id: "p".into(),
                poses,
            }],
            vehicles: Vec::new(),
            box_tracks: Vec::new(),
            interactions: Default::default(),
        }
    }

    #[test]
    fn a_sidestepper_at_constant_speed() {
        // 1.2 m/s along +x for 3 s, facing +y (sideways): speed 1.2, no acceleration, no
        // turn, facing 90° from travel.
        let poses = (0..30)
            .map(|t| Some(body(std::f64::consts::FRAC_PI_2, 0.12 * t as f64, 0.0)))
            .collect();
        let mut m = MotionStats::default();
        m.add_scene(&scene(poses), Skeleton::Mrt);
        assert_eq!(m.speed.len(), 26);
        assert!(m.speed.iter().all(|v| (v - 1.2).abs() < 1e-9));
        assert!(m.acceleration.iter().all(|v| v.abs() < 1e-9));
        assert_eq!(m.acceleration.len(), 22);
        assert!(m.turn_rate.iter().all(|v| v.abs() < 1e-6));
        assert!(m.facing_vs_travel.iter().all(|v| (v - 90.0).abs() < 1e-6));
        assert_eq!(m.share_facing_away(89.0), 1.0);
        assert_eq!(m.share_moving(), 1.0);
    }

    #[test]
    fn a_walker_on_a_circle_turns_at_its_angular_rate_and_gaps_break_velocities() {
        // Radius 2 m at 0.5 rad/s: speed 1 m/s, turn 28.6°/s, centripetal 0.5 m/s².
        let w = 0.5f64;
        let mut poses: Vec<Option<Pose>> = (0..40)
            .map(|t| {
                let a = w * t as f64 * 0.1;
                Some(body(
                    a + std::f64::consts::FRAC_PI_2,
                    2.0 * a.cos(),
                    2.0 * a.sin(),
                ))
            })
            .collect();
        poses[20] = None;
        let mut m = MotionStats::default();
        m.add_scene(&scene(poses), Skeleton::Mrt);
        // Frames 18 and 22 lose their velocity to the gap (and 20 has no pose to centre on,
        // but its neighbours 18..22 are what the ±2 difference needs).
        assert_eq!(m.speed.len(), 36 - 2);
        for v in &m.speed {
            assert!((v - 1.0).abs() < 0.01, "{v}");
        }
        for v in &m.turn_rate {
            assert!((v - w.to_degrees()).abs() < 0.5, "{v}");
        }
        for v in &m.acceleration {
            assert!((v - 0.5).abs() < 0.02, "{v}");
        }
        for v in &m.facing_vs_travel {
            assert!(v.abs() < 1.0, "{v}");
        }
    }
}
