//! The street of a synthetic scene and its placement in the world.
//!
//! Street frame: x runs along the road, y across it, z up, metres, ground at z = 0. The road
//! is centred on y = 0 with traffic on the right: lanes driving towards +x lie at y < 0,
//! lanes driving towards −x at y > 0. A sidewalk runs along each road edge (the *curb*);
//! its far side is the building line, where doors let pedestrians in and out. Crosswalks
//! span the road at fixed x. Pedestrians live in |x| ≤ `half_length`; vehicles are observed
//! (written to the scene) in |x| ≤ `vehicle_half_length` and simulated a little beyond so
//! that they enter the observed area at speed. The whole street is then placed in the world
//! by a random yaw and offset (small in z), so that nothing downstream can rely on the road
//! being axis-aligned or at the origin.

use rand::Rng;
use std::f64::consts::{PI, TAU};

/// The low-y side of the street (next to the +x lanes).
pub(crate) const LOW: usize = 0;
/// The high-y side of the street (next to the −x lanes).
pub(crate) const HIGH: usize = 1;

/// One traffic lane.
#[derive(Clone, Debug)]
pub(crate) struct Lane {
    /// Driving direction along the street x axis: +1 or −1.
    pub dir: f64,
    /// y of the lane centre line.
    pub y: f64,
}

/// A marked pedestrian crossing across the whole road.
#[derive(Clone, Debug)]
pub(crate) struct Crosswalk {
    /// x of its centre line.
    pub x: f64,
    /// Extent along x (m).
    pub width: f64,
}

/// A straight street and its world placement.
#[derive(Clone, Debug)]
pub(crate) struct Street {
    /// Pedestrians appear and leave at |x| = `half_length`.
    pub half_length: f64,
    /// Vehicles are observed while their centre is within |x| ≤ this.
    pub vehicle_half_length: f64,
    pub lane_width: f64,
    pub lanes: Vec<Lane>,
    /// Road edge (curb) y of each side, [`LOW`] then [`HIGH`].
    pub curb: [f64; 2],
    /// Building line y of each side's sidewalk.
    pub outer: [f64; 2],
    pub crosswalks: Vec<Crosswalk>,
    /// World yaw of the street x axis.
    pub yaw: f64,
    pub cos_yaw: f64,
    pub sin_yaw: f64,
    /// World position of the street-frame origin (z: ground height).
    pub offset: [f64; 3],
}

impl Street {
    /// A random street: 1–2 lanes per direction of 3.2–3.7 m, sidewalks of 2.5–4 m, a
    /// pedestrian area 30–56 m long with 1–3 crosswalks (3–4 m wide, ≥ 14 m apart, ≥ 5 m
    /// from the area's ends), placed at a random yaw, a horizontal offset within ±300 m and
    /// a ground height within ±0.3 m.
    pub fn random<R: Rng>(rng: &mut R) -> Self {
        let lanes_fwd = if rng.random_bool(0.4) { 2 } else { 1 };
        let lanes_back = if rng.random_bool(0.15) {
            3 - lanes_fwd
        } else {
            lanes_fwd
        };
        let lane_width = rng.random_range(3.2..3.7);
        let walks = [rng.random_range(2.5..4.0), rng.random_range(2.5..4.0)];
        let half_length = rng.random_range(15.0..28.0);
        let wanted = match rng.random_range(0.0..1.0) {
            x if x < 0.4 => 1,
            x if x < 0.8 => 2,
            _ => 3,
        };
        let mut xs: Vec<f64> = Vec::new();
        let lim = half_length - 5.0;
        for _ in 0..200 {
            if xs.len() == wanted {
                break;
            }
            let x = rng.random_range(-lim..lim);
            if xs.iter().all(|&o| (o - x).abs() >= 14.0) {
                xs.push(x);
            }
        }
        xs.sort_by(f64::total_cmp);
        let crosswalks = xs
            .into_iter()
            .map(|x| Crosswalk {
                x,
                width: rng.random_range(3.0..4.0),
            })
            .collect();
        let yaw = rng.random_range(-PI..PI);
        let offset = [
            rng.random_range(-300.0..300.0),
            rng.random_range(-300.0..300.0),
            rng.random_range(-0.3..0.3),
        ];
        Self::build(
            lanes_fwd,
            lanes_back,
            lane_width,
            walks,
            half_length,
            crosswalks,
            yaw,
            offset,
        )
    }

    /// A street with the given layout; `crosswalks` as (x, width).
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        lanes_fwd: usize,
        lanes_back: usize,
        lane_width: f64,
        sidewalks: [f64; 2],
        half_length: f64,
        crosswalks: Vec<Crosswalk>,
        yaw: f64,
        offset: [f64; 3],
    ) -> Self {
        let mut lanes = Vec::with_capacity(lanes_fwd + lanes_back);
        for j in 0..lanes_fwd {
            lanes.push(Lane {
                dir: 1.0,
                y: -(j as f64 + 0.5) * lane_width,
            });
        }
        for j in 0..lanes_back {
            lanes.push(Lane {
                dir: -1.0,
                y: (j as f64 + 0.5) * lane_width,
            });
        }
        let curb = [
            -(lanes_fwd as f64) * lane_width,
            lanes_back as f64 * lane_width,
        ];
        let outer = [curb[0] - sidewalks[0], curb[1] + sidewalks[1]];
        let yaw = (yaw + PI).rem_euclid(TAU) - PI;
        Street {
            half_length,
            vehicle_half_length: half_length + 45.0,
            lane_width,
            lanes,
            curb,
            outer,
            crosswalks,
            yaw,
            cos_yaw: yaw.cos(),
            sin_yaw: yaw.sin(),
            offset,
        }
    }

    /// Direction from the curb into the sidewalk of `side` (−1 for [`LOW`], +1 for [`HIGH`]).
    pub fn side_sign(side: usize) -> f64 {
        if side == LOW { -1.0 } else { 1.0 }
    }

    /// y at `back` metres from the curb into the sidewalk of `side`.
    pub fn curb_offset(&self, side: usize, back: f64) -> f64 {
        self.curb[side] + Self::side_sign(side) * back
    }

    /// Width of the sidewalk of `side`.
    pub fn sidewalk_width(&self, side: usize) -> f64 {
        (self.outer[side] - self.curb[side]).abs()
    }

    /// A walking line on the sidewalk of `side`: `frac` 0 runs 0.5 m from the curb, 1 runs
    /// 0.5 m from the buildings.
    pub fn walk_y(&self, side: usize, frac: f64) -> f64 {
        let w = self.sidewalk_width(side);
        self.curb_offset(side, 0.5 + frac * (w - 1.0))
    }

    /// The side whose sidewalk contains `y`, `None` on the road.
    pub fn side_of(&self, y: f64) -> Option<usize> {
        if y < self.curb[LOW] {
            Some(LOW)
        } else if y > self.curb[HIGH] {
            Some(HIGH)
        } else {
            None
        }
    }

    /// Street-frame point to world (x, y).
    pub fn to_world(&self, x: f64, y: f64) -> [f64; 2] {
        [
            self.offset[0] + self.cos_yaw * x - self.sin_yaw * y,
            self.offset[1] + self.sin_yaw * x + self.cos_yaw * y,
        ]
    }

    /// Index of the crosswalk whose extent (grown by `margin`) contains `x`.
    pub fn crosswalk_at(&self, x: f64, margin: f64) -> Option<usize> {
        self.crosswalks
            .iter()
            .position(|c| (x - c.x).abs() <= c.width / 2.0 + margin)
    }
}
