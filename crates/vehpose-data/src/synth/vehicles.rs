//! Vehicles: types and sizes, lane following with the Intelligent Driver Model (IDM),
//! yielding at crosswalks, and the hard no-collision guarantee.
//!
//! Each vehicle drives along its lane at a desired speed (7–14 m/s; trucks and buses ≤
//! 11 m/s) and accelerates by the IDM, `a = a_max · (1 − (v/v0)⁴ − max_i (s*_i / s_i)²)`
//! with `s* = s0 + v·T + v·Δv / (2·sqrt(a_max·b))`, where the obstacles `i` are the
//! leader in the lane (s0 = 2 m), pedestrians on the road whose path is in (or within 1.5 s
//! will be in) the lane corridor ahead (stand-still point 1 m before them), and the stop line
//! 1 m before a crosswalk the driver yields at. Every driver yields to pedestrians who are
//! crossing on a crosswalk and still have to pass the vehicle's lane, if it can stop with at
//! most 4 m/s² of braking; *courteous* drivers (a per-driver coin, probability
//! `courteous_prob`) also yield to pedestrians waiting at the curb of a crosswalk ahead (or
//! about to reach it), if they can stop with at most 3 m/s², and wait at the stop line until
//! nobody waits or crosses there any more. *Assertive* drivers keep going and leave the
//! pedestrian to find a gap. Braking is capped at 9 m/s².
//!
//! Hard guarantee: after the IDM step, a vehicle's advance is cut so that its box, grown by
//! the pedestrian's body extent and a 0.1 m margin, never reaches any pedestrian in its lane
//! corridor ahead, nor its leader; pedestrians obey the mirror rule (they never step into a
//! grown box), so no joint is ever inside a vehicle box.

use super::street::Street;
use rand::Rng;

/// Safety margin between a grown vehicle box and a pedestrian's body extent (m).
pub(crate) const SAFETY_MARGIN: f64 = 0.1;
/// Vehicles enter the simulation this far before the observed area (m).
pub(crate) const ENTRY_RUN_IN: f64 = 40.0;
/// Maximum braking (m/s²).
const MAX_BRAKE: f64 = 9.0;

/// Vehicle categories, with realistic size ranges.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum VehicleKind {
    Car,
    Suv,
    Van,
    Truck,
    Bus,
}

impl VehicleKind {
    /// The category string written to the scene.
    pub fn name(self) -> &'static str {
        match self {
            VehicleKind::Car => "car",
            VehicleKind::Suv => "suv",
            VehicleKind::Van => "van",
            VehicleKind::Truck => "truck",
            VehicleKind::Bus => "bus",
        }
    }
}

/// Everything about a vehicle that is fixed when it arrives.
#[derive(Clone, Debug)]
pub(crate) struct VehicleSpec {
    pub kind: VehicleKind,
    pub length: f64,
    pub width: f64,
    pub height: f64,
    /// Desired speed (m/s).
    pub v0: f64,
    pub a_max: f64,
    /// Comfortable deceleration (m/s²).
    pub b_comf: f64,
    /// Time headway (s).
    pub headway: f64,
    pub courteous: bool,
    /// Lateral offset of the vehicle from the lane centre, as a fraction of the free room.
    pub lat_frac: f64,
}

impl VehicleSpec {
    /// A random vehicle: car 50 %, SUV 25 %, van 12 %, truck 7 %, bus 6 %.
    pub fn random<R: Rng>(rng: &mut R, courteous_prob: f64) -> Self {
        let r: f64 = rng.random();
        let (kind, l, w, h, v0, a) = if r < 0.50 {
            (
                VehicleKind::Car,
                (4.2, 4.9),
                (1.75, 1.9),
                (1.4, 1.55),
                (8.0, 14.0),
                (1.2, 2.0),
            )
        } else if r < 0.75 {
            (
                VehicleKind::Suv,
                (4.6, 5.1),
                (1.85, 2.0),
                (1.65, 1.85),
                (8.0, 14.0),
                (1.2, 2.0),
            )
        } else if r < 0.87 {
            (
                VehicleKind::Van,
                (4.9, 6.0),
                (1.95, 2.1),
                (1.9, 2.6),
                (8.0, 13.0),
                (1.0, 1.6),
            )
        } else if r < 0.94 {
            (
                VehicleKind::Truck,
                (7.0, 10.0),
                (2.4, 2.5),
                (3.0, 3.8),
                (7.0, 11.0),
                (0.7, 1.1),
            )
        } else {
            (
                VehicleKind::Bus,
                (10.0, 12.5),
                (2.5, 2.55),
                (3.0, 3.3),
                (7.0, 11.0),
                (0.7, 1.0),
            )
        };
        VehicleSpec {
            kind,
            length: rng.random_range(l.0..l.1),
            width: rng.random_range(w.0..w.1),
            height: rng.random_range(h.0..h.1),
            v0: rng.random_range(v0.0..v0.1),
            a_max: rng.random_range(a.0..a.1),
            b_comf: rng.random_range(2.0..3.0),
            headway: rng.random_range(1.0..1.8),
            courteous: rng.random_bool(courteous_prob),
            lat_frac: rng.random_range(-1.0..1.0),
        }
    }
}

/// What a vehicle sees of a pedestrian (a per-step snapshot).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct PedView {
    pub alive: bool,
    /// On the road or close enough to the curb to matter to vehicles; views that are not
    /// are left out of the per-step list.
    pub near_road: bool,
    pub x: f64,
    pub y: f64,
    pub vy: f64,
    /// Body extent along the street x and y axes (m).
    pub ext_x: f64,
    pub ext_y: f64,
    /// On the road surface (crossing, stepping back or hesitating).
    pub on_road: bool,
    /// Waiting at, or about to reach, the curb of this crosswalk.
    pub waiting_cw: Option<usize>,
    /// Crossing (or stepping back) on this crosswalk.
    pub crossing_cw: Option<usize>,
    /// Direction of the crossing along y (+1 towards the high side), 0 if not crossing.
    pub cross_sign: f64,
}

/// A vehicle in the simulation.
#[derive(Clone, Debug)]
pub(crate) struct Vehicle {
    /// Arrival order in the scene (output ids follow it).
    pub order: usize,
    pub spec: VehicleSpec,
    pub lane: usize,
    /// Driving direction along the street x axis.
    pub dir: f64,
    /// Lateral position (street y) of the box centre.
    pub y: f64,
    /// Progress along the lane (street x = dir · s) of the box centre.
    pub s: f64,
    pub v: f64,
    /// Acceleration of the last step (what others perceive).
    pub a: f64,
    pub alive: bool,
    /// The crosswalk this vehicle is currently yielding at.
    pub yield_cw: Option<usize>,
    /// Whether it slowed below 3 m/s while yielding inside the observed time window.
    pub yielded_in_window: bool,
    /// Recorded progress `s` per internal step from `rec_first` on.
    pub rec_first: usize,
    pub rec: Vec<f64>,
}

impl Vehicle {
    /// A vehicle placed in `lane` at progress `s` with speed `v`.
    pub fn new(
        order: usize,
        spec: VehicleSpec,
        street: &Street,
        lane: usize,
        s: f64,
        v: f64,
    ) -> Self {
        let l = &street.lanes[lane];
        let room = ((street.lane_width - spec.width) / 2.0 - 0.2).clamp(0.0, 0.2);
        let y = l.y + spec.lat_frac * room;
        Vehicle {
            order,
            lane,
            dir: l.dir,
            y,
            s,
            v,
            a: 0.0,
            alive: true,
            yield_cw: None,
            yielded_in_window: false,
            rec_first: 0,
            rec: Vec::new(),
            spec,
        }
    }

    /// Street x of the box centre.
    #[inline]
    pub fn x(&self) -> f64 {
        self.dir * self.s
    }

    #[inline]
    pub fn front(&self) -> f64 {
        self.s + self.spec.length / 2.0
    }

    #[inline]
    pub fn rear(&self) -> f64 {
        self.s - self.spec.length / 2.0
    }

    /// Whether the vehicle is in the observed area (and so written to the scene and seen by
    /// pedestrians).
    #[inline]
    pub fn visible(&self, street: &Street) -> bool {
        self.alive && self.s.abs() <= street.vehicle_half_length
    }

    /// Whether a pedestrian body at (`x`, `y`) with extent (`ex`, `ey`) overlaps the box grown
    /// by the safety margin.
    #[inline]
    pub fn conflicts(&self, x: f64, y: f64, ex: f64, ey: f64) -> bool {
        self.alive
            && (x - self.x()).abs() < self.spec.length / 2.0 + ex + SAFETY_MARGIN
            && (y - self.y).abs() < self.spec.width / 2.0 + ey + SAFETY_MARGIN
    }

    /// The IDM interaction term `(s*/s)²` for an obstacle at bumper gap `gap` approached at
    /// relative speed `dv`, with stand-still distance `s0`.
    fn idm_term(&self, gap: f64, dv: f64, s0: f64) -> f64 {
        if gap <= 0.05 {
            return 1e3;
        }
        let p = &self.spec;
        let s_star =
            s0 + (self.v * p.headway + self.v * dv / (2.0 * (p.a_max * p.b_comf).sqrt())).max(0.0);
        (s_star / gap).powi(2)
    }

    fn idm_accel(&self, term: f64) -> f64 {
        let p = &self.spec;
        (p.a_max * (1.0 - (self.v / p.v0).powi(4) - term)).clamp(-MAX_BRAKE, p.a_max)
    }
}

/// Advances every (living) vehicle by one step `dt`, lane by lane from the front, in place:
/// a follower sees its leader's new position, which is conservative since vehicles only move
/// forward. `peds` holds the pedestrians near the road; `order` is a scratch buffer.
pub(crate) fn step_vehicles(
    vehicles: &mut [Vehicle],
    street: &Street,
    peds: &[PedView],
    dt: f64,
    in_window: bool,
    order: &mut Vec<usize>,
) {
    order.clear();
    order.extend(0..vehicles.len());
    order.sort_by(|&a, &b| {
        let (va, vb) = (&vehicles[a], &vehicles[b]);
        va.lane.cmp(&vb.lane).then(vb.s.total_cmp(&va.s))
    });
    for k in 0..order.len() {
        let i = order[k];
        if !vehicles[i].alive {
            continue;
        }
        let lane = vehicles[i].lane;
        // Leader in the lane: the previous living vehicle in the order.
        let leader = (k > 0)
            .then(|| order[k - 1])
            .filter(|&j| vehicles[j].lane == lane && vehicles[j].alive)
            .map(|j| (vehicles[j].rear() - vehicles[i].front(), vehicles[j].v));
        let veh = &mut vehicles[i];
        let mut term = 0.0f64;
        if let Some((gap, vl)) = leader {
            term = term.max(veh.idm_term(gap, veh.v - vl, 2.0));
        }
        term = veh.pedestrians_ahead_term(peds, term);
        term = veh.crosswalk_yield_term(street, peds, term);
        veh.advance(street, peds, leader.map(|l| l.0), term, dt, in_window);
    }
}

/// The parts of one vehicle's step in [`step_vehicles`].
impl Vehicle {
    /// `term` raised by the IDM terms of the pedestrians on the road whose path is (or will
    /// soon be) in the corridor ahead.
    fn pedestrians_ahead_term(&self, peds: &[PedView], mut term: f64) -> f64 {
        let front = self.front();
        for p in peds.iter().filter(|p| p.alive && p.on_road) {
            let sp = self.dir * p.x;
            if sp - p.ext_x < front - 0.5 {
                continue;
            }
            let cs = self.spec.width / 2.0 + p.ext_y + 0.6;
            let dy = p.y - self.y;
            if dy.abs() >= cs {
                // Moving towards the corridor and entering it within 1.5 s?
                if p.vy * dy >= 0.0 {
                    continue;
                }
                let t_enter = (dy.abs() - cs) / p.vy.abs();
                if t_enter > 1.5 {
                    continue;
                }
                let t_pass = (sp + p.ext_x - self.rear()) / self.v.max(0.1);
                if t_pass < t_enter - 0.3 {
                    continue;
                }
            }
            let gap = sp - p.ext_x - front - 1.0;
            term = term.max(self.idm_term(gap, self.v, 1.0));
        }
        term
    }

    /// Yielding at crosswalks: `term` raised by the stop line of each crosswalk where a
    /// pedestrian is crossing in (or towards) this lane, or — for a courteous driver — waiting,
    /// when the vehicle can still brake for it (or already yields there); updates `yield_cw`.
    fn crosswalk_yield_term(&mut self, street: &Street, peds: &[PedView], mut term: f64) -> f64 {
        let front = self.front();
        for (c, cw) in street.crosswalks.iter().enumerate() {
            let stop = self.dir * cw.x - cw.width / 2.0 - 1.0;
            let d = stop - front;
            if d < -0.3 {
                if self.yield_cw == Some(c) {
                    self.yield_cw = None;
                }
                continue;
            }
            if d > 60.0 && self.yield_cw != Some(c) {
                continue;
            }
            let lane_y = street.lanes[self.lane].y;
            let half = street.lane_width / 2.0;
            let mut courtesy = false;
            let mut legal = false;
            for p in peds.iter().filter(|p| p.alive) {
                if p.waiting_cw == Some(c) && self.spec.courteous {
                    courtesy = true;
                }
                if p.crossing_cw == Some(c) {
                    // Still has to pass (or is in) this lane?
                    let q_far = p.cross_sign * lane_y + half;
                    if q_far > p.cross_sign * p.y - p.ext_y {
                        legal = true;
                    }
                }
            }
            if courtesy || legal {
                let tc = self.idm_term(d, self.v, 0.5);
                let limit = if legal { -4.0 } else { -3.0 };
                if self.yield_cw == Some(c) || self.idm_accel(term.max(tc)) >= limit {
                    self.yield_cw = Some(c);
                    term = term.max(tc);
                }
            } else if self.yield_cw == Some(c) {
                self.yield_cw = None;
            }
        }
        term
    }

    /// Moves by one step `dt` with the IDM acceleration of `term`, never closer than 0.3 m to
    /// the leader (at bumper gap `leader_gap`) nor into a pedestrian's grown body ahead; it
    /// leaves 15 m past the street's end, and records a yield inside the window.
    fn advance(
        &mut self,
        street: &Street,
        peds: &[PedView],
        leader_gap: Option<f64>,
        term: f64,
        dt: f64,
        in_window: bool,
    ) {
        let front = self.front();
        let a = self.idm_accel(term);
        let v_new = (self.v + a * dt).max(0.0);
        let mut adv = if v_new == 0.0 && self.v > 0.0 {
            // Stops within the step.
            (self.v * self.v / (2.0 * (-a).max(1e-9))).min(self.v * dt)
        } else {
            0.5 * (self.v + v_new) * dt
        };
        let mut limit = f64::INFINITY;
        if let Some(gap) = leader_gap {
            limit = limit.min(gap - 0.3);
        }
        for p in peds.iter().filter(|p| p.alive) {
            if (p.y - self.y).abs() >= self.spec.width / 2.0 + p.ext_y + SAFETY_MARGIN {
                continue;
            }
            let sp = self.dir * p.x;
            if sp < self.s {
                continue;
            }
            limit = limit.min(sp - p.ext_x - SAFETY_MARGIN - front);
        }
        let mut v_out = v_new;
        if adv > limit {
            adv = limit.max(0.0);
            v_out = v_new.min(adv / dt);
        }
        self.s += adv;
        self.a = (v_out - self.v) / dt;
        self.v = v_out;
        if self.s > street.vehicle_half_length + 15.0 {
            self.alive = false;
        }
        if in_window && self.yield_cw.is_some() && self.v < 3.0 && self.visible(street) {
            self.yielded_in_window = true;
        }
    }
}

/// Whether a new vehicle of `spec` can enter `lane` at progress `s` now; returns its entry
/// speed.
pub(crate) fn entry_speed(
    vehicles: &[Vehicle],
    lane: usize,
    s: f64,
    spec: &VehicleSpec,
) -> Option<f64> {
    let mut best: Option<(f64, f64)> = None; // (gap, speed) of the nearest vehicle ahead
    for o in vehicles.iter().filter(|o| o.alive && o.lane == lane) {
        let gap = o.rear() - (s + spec.length / 2.0);
        if best.is_none_or(|(g, _)| gap < g) {
            best = Some((gap, o.v));
        }
    }
    match best {
        None => Some(spec.v0),
        Some((gap, vl)) => {
            if gap < 4.0 {
                return None;
            }
            // A speed the IDM would accept at this gap.
            let v = if gap > 100.0 {
                spec.v0
            } else {
                spec.v0.min(vl + 1.0).min((gap - 2.0) / spec.headway)
            };
            (v >= 0.0).then_some(v.max(0.0))
        }
    }
}
