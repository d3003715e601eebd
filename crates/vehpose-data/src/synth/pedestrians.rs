//! Pedestrians: who they are (walkers, crossers, jaywalkers, idle groups), their plans, and
//! their per-step behaviour — walking, waiting at the curb with gap acceptance, crossing,
//! and reacting to vehicles on the road — plus the mirror half of the no-collision rule.
//!
//! A pedestrian follows a list of [`Task`]s. Motion is a polar controller: the walking
//! direction turns towards the goal at a limited rate (faster when slow), the speed relaxes
//! towards the goal speed with limited acceleration (slower when turning sharply), a light
//! lateral social force steers walkers around each other, and the body heading follows the
//! walking direction (or a facing direction when standing, or stays facing the road while
//! stepping back).

use super::SynthConfig;
use super::body::{BodyParams, BodySample};
use super::sim::Xoshiro;
use super::street::{HIGH, LOW, Street};
use super::vehicles::{PedView, SAFETY_MARGIN, Vehicle};
use crate::interactions::EventKind;
use rand::Rng;
use rand_distr::{Distribution, Normal, Poisson};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Wraps an angle to (−π, π] (fast for angles a few turns off, which is all this module
/// produces).
#[inline]
pub(crate) fn wrap_angle(mut a: f64) -> f64 {
    while a > PI {
        a -= TAU;
    }
    while a <= -PI {
        a += TAU;
    }
    a
}

/// Pedestrians farther than this into a sidewalk (m) cannot touch a vehicle box grown by
/// their extent: vehicle boxes stay ≥ 0.2 m inside the road edge and body extents are < 0.8 m.
pub(crate) const ROAD_REACH: f64 = 1.0;

/// Earliest spawn time (s before the window). Pedestrians spawned before the simulation's
/// warm-up start are moved along their plans to it ([`Ped::fast_forward`]), so this costs
/// no simulation time.
pub(crate) const MAX_WARMUP: f64 = 45.0;
/// Probability that a pedestrian enters (and, independently, leaves) through a building door
/// rather than at an end of the area.
pub(crate) const DOOR_PROB: f64 = 0.35;
/// Share of the pedestrians standing in idle groups.
pub(crate) const GROUP_FRACTION: f64 = 0.12;
/// Default share of crossers who walk straight onto the road when it looks clear as they
/// approach the curb, instead of stopping there to look (most people at a clear crossing
/// do); [`SynthConfig::rolling_prob`](super::SynthConfig::rolling_prob) sets it per set.
pub(crate) const ROLLING_PROB: f64 = 0.6;
/// How far before the curb point (m) a rolling crosser decides whether to stop.
pub(crate) const ROLL_LOOK_M: f64 = 2.5;
/// Most lanes a street has.
pub(crate) const MAX_LANES: usize = 4;

/// What kind of pedestrian (for the plan and the statistics).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum PedKind {
    Walker,
    Crosser,
    Jaywalker,
    Group,
}

/// Where a pedestrian crosses: street x, the side they start from, the crosswalk (None when
/// jaywalking).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Spot {
    pub x: f64,
    pub side: usize,
    pub cw: Option<usize>,
}

impl Spot {
    /// Crossing direction along y: +1 from the low side, −1 from the high side.
    pub fn sign(&self) -> f64 {
        if self.side == LOW { 1.0 } else { -1.0 }
    }
}

/// One step of a pedestrian's plan.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Task {
    /// Walk to a point; `arrive`: slow down and stop there; `exit`: leave the scene there.
    Walk {
        to: [f64; 2],
        speed: f64,
        arrive: bool,
        exit: bool,
    },
    /// Stand for `dur` seconds (`until` is set on the first step), facing `face`.
    Pause {
        dur: f64,
        until: f64,
        face: Option<f64>,
    },
    /// Wait at the curb until the gap allows crossing.
    Curb {
        spot: Spot,
        arrived: f64,
        look: f64,
        clear_since: f64,
        blocked: f64,
    },
    /// Cross the road (started at `since`).
    Cross {
        spot: Spot,
        since: f64,
        hurry: bool,
        hesitating: bool,
        clear_since: f64,
    },
    /// Walk backwards to the curb point, still facing the road.
    StepBack { spot: Spot, to: [f64; 2] },
}

impl Task {
    /// A fresh curb wait at `spot`.
    pub fn curb(spot: Spot) -> Task {
        Task::Curb {
            spot,
            arrived: f64::NAN,
            look: 0.0,
            clear_since: f64::NAN,
            blocked: 0.0,
        }
    }
}

/// Vehicle-triggered changes of motion (and crossings) that happened inside the observed
/// time window.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Events {
    pub waited: bool,
    pub started_after: bool,
    pub started_on_yield: bool,
    pub sped_up: bool,
    pub stepped_back: bool,
    pub hesitated: bool,
    pub crossed: bool,
    pub jaywalked: bool,
    /// Stepped onto the road without stopping at the curb: it looked clear on approach.
    pub rolled: bool,
}

impl Events {
    pub fn vehicle_triggered(&self) -> bool {
        self.waited || self.started_after || self.sped_up || self.stepped_back || self.hesitated
    }
}

/// A pedestrian in the simulation.
#[derive(Clone, Debug)]
pub(crate) struct Ped {
    pub kind: PedKind,
    pub body: BodyParams,
    pub spawn_time: f64,
    pub spawned: bool,
    pub alive: bool,
    pub pos: [f64; 2],
    /// Walking speed (m/s) and direction (rad).
    pub u: f64,
    pub chi: f64,
    pub heading: f64,
    pub twist: f64,
    pub phase: f64,
    pub v_fwd: f64,
    pub vel: [f64; 2],
    /// Preferred walking speed (m/s).
    pub pref: f64,
    /// Critical gap (s): vehicles arriving sooner block the start of a crossing.
    pub crit_gap: f64,
    /// Reaction delay (s) between the gap opening and starting to walk.
    pub reaction: f64,
    /// Inattentive at the first curb decision (accepts much shorter gaps and does not check
    /// the whole crossing).
    pub distracted: bool,
    /// Crosses without stopping at the curb when the road looks clear [`ROLL_LOOK_M`] before
    /// it (a crosser's trait, drawn with `rolling_prob`); blocked, they stop and wait like the others.
    pub rolling: bool,
    pub cross_factor: f64,
    pub look_phase: f64,
    pub step_backs: u8,
    pub tasks: Vec<Task>,
    pub ti: usize,
    pub events: Events,
    /// Time of the first start of a crossing (any time, for tests and demos).
    pub cross_start: Option<f64>,
    pub rec_first: usize,
    pub rec: Vec<BodySample>,
    /// The pedestrian's own stream of in-simulation random decisions (how long to look at a
    /// curb), so a replay with other vehicles draws the same numbers (issue 30).
    pub rng: Xoshiro,
    /// Interaction events inside the window, in time order (issue 30).
    pub log: Vec<EventMark>,
}

/// One logged interaction event: `kind` because of the vehicle of arrival order `vehicle`,
/// from `start` to `end` (s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct EventMark {
    pub kind: EventKind,
    pub vehicle: Option<usize>,
    pub start: f64,
    pub end: f64,
}

/// What a pedestrian wants this step.
struct Desire {
    speed: f64,
    dir: f64,
    face: Option<f64>,
    backward: bool,
    accel: f64,
    social: bool,
    look: f64,
}

impl Desire {
    fn stand(face: Option<f64>, look: f64) -> Self {
        Desire {
            speed: 0.0,
            dir: 0.0,
            face,
            backward: false,
            accel: 1.2,
            social: false,
            look,
        }
    }
}

/// Read-only context of one pedestrian step.
pub(crate) struct StepCtx<'a> {
    pub street: &'a Street,
    pub vehicles: &'a [Vehicle],
    /// Position snapshot of every pedestrian at the start of the step: x, y, alive (1/0).
    pub others: &'a [[f64; 3]],
    pub t: f64,
    pub dt: f64,
    pub in_window: bool,
}

/// What the plan's current task gives for one step.
enum TaskStep {
    /// The task ended or turned into another: run the plan's current task next.
    Continue,
    /// The pedestrian leaves the scene.
    Leave,
    /// What the pedestrian wants this step.
    Want(Desire),
}

/// How a crosser reacts to a vehicle threatening the rest of the crossing.
enum Reaction {
    /// Walk backwards to the curb and wait there again.
    StepBack,
    /// Stop on the road and let it pass.
    Hesitate,
    /// Speed up to get across first.
    Hurry,
}

/// A vehicle that conflicts with a planned crossing.
struct Threat {
    in_path: bool,
    /// Lateral distance until entering its path, and until having cleared it (m).
    enter: f64,
    clear: f64,
    tta: f64,
}

impl Ped {
    /// A pedestrian of `kind` starting at `pos` with walking speed `u` and heading `heading`;
    /// a crosser rolls through clear crossings with probability `rolling_prob`.
    #[allow(clippy::too_many_arguments)]
    pub fn new<R: Rng>(
        rng: &mut R,
        rolling_prob: f64,
        kind: PedKind,
        body: BodyParams,
        pref: f64,
        pos: [f64; 2],
        heading: f64,
        u: f64,
        tasks: Vec<Task>,
        spawn_time: f64,
    ) -> Self {
        let crosser = matches!(kind, PedKind::Crosser | PedKind::Jaywalker);
        let distracted = crosser && rng.random_bool(0.2);
        let rolling = crosser && rng.random_bool(rolling_prob);
        Ped {
            kind,
            body,
            spawn_time,
            spawned: false,
            alive: false,
            pos,
            u,
            chi: heading,
            heading,
            twist: 0.0,
            phase: rng.random(),
            v_fwd: u,
            vel: [u * heading.cos(), u * heading.sin()],
            pref,
            crit_gap: rng.random_range(3.0..6.0),
            reaction: rng.random_range(0.3..0.8),
            distracted,
            rolling,
            cross_factor: rng.random_range(1.1..1.25),
            look_phase: rng.random_range(0.0..TAU),
            step_backs: 0,
            tasks,
            ti: 0,
            events: Events::default(),
            cross_start: None,
            rec_first: 0,
            rec: Vec::new(),
            rng: Xoshiro::new(rng.random(), 0),
            log: Vec::new(),
        }
    }

    /// Moves the pedestrian `skip` seconds along its plan without simulating (walking at
    /// the task speed, pausing), stopping at a curb wait; the warm-up starts where it ends.
    /// Returns false if the pedestrian has left the scene by then.
    pub fn fast_forward(&mut self, skip: f64, street: &Street) -> bool {
        let mut left = skip;
        while left > 0.0 {
            let Some(task) = self.tasks.get(self.ti).copied() else {
                return false;
            };
            match task {
                Task::Walk {
                    to, speed, exit, ..
                } => {
                    let (dx, dy) = (to[0] - self.pos[0], to[1] - self.pos[1]);
                    let d = dx.hypot(dy);
                    if d > 1e-9 {
                        self.chi = dy.atan2(dx);
                        self.heading = self.chi;
                    }
                    if d <= speed * left {
                        self.pos = to;
                        left -= d / speed;
                        if exit {
                            return false;
                        }
                        self.ti += 1;
                    } else {
                        self.pos = [
                            self.pos[0] + dx / d * speed * left,
                            self.pos[1] + dy / d * speed * left,
                        ];
                        self.u = speed;
                        left = 0.0;
                    }
                }
                Task::Pause { dur, face, .. } => {
                    self.u = 0.0;
                    if let Some(f) = face {
                        self.heading = f;
                    }
                    if dur <= left {
                        left -= dur;
                        self.ti += 1;
                    } else {
                        self.tasks[self.ti] = Task::Pause {
                            dur: dur - left,
                            until: f64::NAN,
                            face,
                        };
                        left = 0.0;
                    }
                }
                _ => {
                    self.u = 0.0;
                    break;
                }
            }
        }
        self.vel = [self.u * self.chi.cos(), self.u * self.chi.sin()];
        self.v_fwd = self.u;
        self.pos[0].abs() <= street.half_length
    }

    /// The body sample of the current state.
    pub fn sample(&self) -> BodySample {
        BodySample {
            x: self.pos[0],
            y: self.pos[1],
            heading: self.heading,
            v_fwd: self.v_fwd,
            phase: self.phase,
            twist: self.twist,
        }
    }

    /// Body extent along the street x and y axes at `heading` and speed `u`.
    pub fn ext(&self, heading: f64, u: f64) -> (f64, f64) {
        let (long, lat) = self.body.reach(u);
        let (s, c) = heading.sin_cos();
        (
            c.abs() * long + s.abs() * lat,
            s.abs() * long + c.abs() * lat,
        )
    }

    /// Whether the pedestrian is on the road or close enough to it to matter to vehicles.
    pub fn near_road(&self, street: &Street) -> bool {
        self.curb_distance(street) < ROAD_REACH
            || matches!(
                self.tasks.get(self.ti),
                Some(Task::Cross { .. }) | Some(Task::StepBack { .. })
            )
    }

    /// Distance from the nearest curb into the sidewalk (0 on the road).
    pub fn curb_distance(&self, street: &Street) -> f64 {
        match street.side_of(self.pos[1]) {
            Some(side) => (self.pos[1] - street.curb[side]).abs(),
            None => 0.0,
        }
    }

    fn cross_speed(&self) -> f64 {
        (self.pref * self.cross_factor).min(2.0)
    }

    fn hurry_speed(&self) -> f64 {
        (self.pref * 1.6).clamp(2.0, 2.5)
    }

    /// What vehicles see of this pedestrian.
    pub fn view(&self, street: &Street) -> PedView {
        if !self.alive {
            return PedView::default();
        }
        let (ext_x, ext_y) = self.ext(self.heading, self.u);
        let task = self.tasks.get(self.ti);
        let mut v = PedView {
            alive: true,
            x: self.pos[0],
            y: self.pos[1],
            vy: self.vel[1],
            ext_x,
            ext_y,
            on_road: street.side_of(self.pos[1]).is_none(),
            ..Default::default()
        };
        v.near_road = self.near_road(street);
        match task {
            Some(Task::Curb { spot, .. }) => v.waiting_cw = spot.cw,
            Some(Task::Walk {
                to, arrive: true, ..
            }) => {
                if let Some(Task::Curb { spot, .. }) = self.tasks.get(self.ti + 1) {
                    let d = (to[0] - self.pos[0]).hypot(to[1] - self.pos[1]);
                    if d < 2.5 {
                        v.waiting_cw = spot.cw;
                    }
                }
            }
            Some(Task::Cross { spot, .. }) | Some(Task::StepBack { spot, .. }) => {
                v.crossing_cw = spot.cw;
                v.cross_sign = spot.sign();
                v.on_road = true;
            }
            _ => {}
        }
        v
    }

    /// One simulation step.
    pub fn step(&mut self, c: &StepCtx, me: usize) {
        if !self.alive {
            return;
        }
        let Some(d) = self.decide(c) else {
            self.alive = false;
            return;
        };
        self.apply(&d, c, me);
        if self.pos[0].abs() > c.street.half_length {
            self.alive = false;
        }
    }

    /// Runs the plan: returns what the pedestrian wants now, `None` when it leaves the scene.
    /// Up to 8 tasks may end or turn into others in one step; after that the pedestrian stands.
    fn decide(&mut self, c: &StepCtx) -> Option<Desire> {
        for _ in 0..8 {
            let task = *self.tasks.get(self.ti)?;
            let step = match task {
                Task::Walk {
                    to,
                    speed,
                    arrive,
                    exit,
                } => self.follow_walk(c, to, speed, arrive, exit),
                Task::Pause { dur, until, face } => self.hold_pause(c.t, dur, until, face),
                Task::Curb {
                    spot,
                    mut arrived,
                    mut look,
                    clear_since,
                    blocked,
                } => {
                    // Just arrived: note when, and draw how long to look before crossing.
                    if arrived.is_nan() {
                        arrived = c.t;
                        look = self.rng.random_range(0.4..1.5);
                    }
                    self.wait_at_curb(c, spot, arrived, look, clear_since, blocked)
                }
                Task::Cross {
                    spot,
                    since,
                    hurry,
                    hesitating,
                    clear_since,
                } => self.keep_crossing(c, spot, since, hurry, hesitating, clear_since),
                Task::StepBack { spot, to } => self.step_back_to_curb(spot, to),
            };
            match step {
                TaskStep::Continue => {}
                TaskStep::Leave => return None,
                TaskStep::Want(d) => return Some(d),
            }
        }
        Some(Desire::stand(None, 0.0))
    }

    /// A walk task: towards its target (slowing down to arrive), done there, leaving the
    /// scene at an exit; a rolling crosser may turn the approach into a crossing first.
    fn follow_walk(
        &mut self,
        c: &StepCtx,
        to: [f64; 2],
        speed: f64,
        arrive: bool,
        exit: bool,
    ) -> TaskStep {
        let (dx, dy) = (to[0] - self.pos[0], to[1] - self.pos[1]);
        let dist = dx.hypot(dy);
        if dist < if arrive { 0.1 } else { 0.5 } {
            if exit {
                return TaskStep::Leave;
            }
            self.ti += 1;
            return TaskStep::Continue;
        }
        // A rolling crosser's decision before the curb: clear → straight on.
        if arrive
            && self.rolling
            && dist < ROLL_LOOK_M
            && self.roll_onto_road(c, to, speed, exit, dist)
        {
            return TaskStep::Continue;
        }
        let sp = if arrive {
            speed * (dist / 0.8).clamp(0.15, 1.0)
        } else {
            speed
        };
        TaskStep::Want(Desire {
            speed: sp,
            dir: dy.atan2(dx),
            face: None,
            backward: false,
            accel: 1.2,
            social: true,
            look: 0.0,
        })
    }

    /// A rolling crosser's one look at the road `dist` before a fresh curb wait: when clear,
    /// the approach walks straight on into the crossing (returns true). Either way they do not
    /// roll again; without a fresh curb wait next, nothing happens.
    fn roll_onto_road(
        &mut self,
        c: &StepCtx,
        to: [f64; 2],
        speed: f64,
        exit: bool,
        dist: f64,
    ) -> bool {
        let Some(&Task::Curb { spot, arrived, .. }) = self.tasks.get(self.ti + 1) else {
            return false;
        };
        if !arrived.is_nan() {
            return false;
        }
        self.rolling = false;
        let (blocked, _, _) = self.curb_check(c, &spot);
        if blocked {
            return false;
        }
        let t = c.t;
        if c.in_window {
            self.events.crossed = true;
            self.events.jaywalked = spot.cw.is_none();
            self.events.rolled = true;
        }
        self.cross_start.get_or_insert(t + dist / speed.max(0.3));
        self.distracted = false;
        self.tasks[self.ti] = Task::Walk {
            to,
            speed,
            arrive: false,
            exit,
        };
        self.tasks[self.ti + 1] = Task::Cross {
            spot,
            since: t + dist / speed.max(0.3),
            hurry: false,
            hesitating: false,
            clear_since: f64::NAN,
        };
        true
    }

    /// Logs `kind` now, because of vehicle `j` (of `c.vehicles`): one more step of the last
    /// event when it is the same kind and vehicle and ended the step before.
    fn mark(&mut self, c: &StepCtx, kind: EventKind, j: Option<usize>) {
        let vehicle = j.map(|j| c.vehicles[j].order);
        let t = c.t;
        match self.log.last_mut() {
            Some(e) if e.kind == kind && e.vehicle == vehicle && e.end >= t - 1.5 * c.dt => {
                e.end = t;
            }
            _ => self.log.push(EventMark {
                kind,
                vehicle,
                start: t,
                end: t,
            }),
        }
    }

    /// A pause task: stand (looking about a little) until its end time, set on its first step.
    fn hold_pause(&mut self, t: f64, dur: f64, until: f64, face: Option<f64>) -> TaskStep {
        let until = if until.is_nan() { t + dur } else { until };
        if t >= until {
            self.ti += 1;
            return TaskStep::Continue;
        }
        self.tasks[self.ti] = Task::Pause { dur, until, face };
        let look = 0.15 * (TAU * t / 4.0 + self.look_phase).sin();
        TaskStep::Want(Desire::stand(face, look))
    }

    /// A curb wait (`arrived` and `look` already set): stand facing the road and look until
    /// the gap has stayed open for the reaction time after looking long enough, then cross.
    fn wait_at_curb(
        &mut self,
        c: &StepCtx,
        spot: Spot,
        arrived: f64,
        look: f64,
        mut clear_since: f64,
        mut blocked: f64,
    ) -> TaskStep {
        let t = c.t;
        let sigma = spot.sign();
        let (is_blocked, look_at, yielding) = self.curb_check(c, &spot);
        let ready = t - arrived >= look;
        if is_blocked {
            clear_since = f64::NAN;
            if ready {
                blocked += c.dt;
            }
        } else if clear_since.is_nan() {
            clear_since = t;
        }
        if blocked >= 0.4 && c.in_window {
            self.events.waited = true;
            if is_blocked {
                self.mark(c, EventKind::WaitedAtCurb, look_at);
            }
        }
        if ready && !clear_since.is_nan() && t - clear_since >= self.reaction {
            self.start_crossing(c, spot, blocked >= 0.4, yielding);
            return TaskStep::Continue;
        }
        self.tasks[self.ti] = Task::Curb {
            spot,
            arrived,
            look,
            clear_since,
            blocked,
        };
        let look = self.look_twist(c, sigma * FRAC_PI_2, look_at, t);
        TaskStep::Want(Desire::stand(Some(sigma * FRAC_PI_2), look))
    }

    /// Turns the curb wait into a crossing from now on, recording the crossing (and whether
    /// it started after waiting for a vehicle, or on one yielding) inside the window.
    fn start_crossing(&mut self, c: &StepCtx, spot: Spot, waited: bool, yielding: Option<usize>) {
        let t = c.t;
        if c.in_window {
            self.events.crossed = true;
            self.events.jaywalked = spot.cw.is_none();
            if waited {
                self.events.started_after = true;
                if yielding.is_some() {
                    self.events.started_on_yield = true;
                    self.mark(c, EventKind::CrossedOnYield, yielding);
                }
            }
        }
        self.cross_start.get_or_insert(t);
        self.distracted = false;
        self.tasks[self.ti] = Task::Cross {
            spot,
            since: t,
            hurry: false,
            hesitating: false,
            clear_since: f64::NAN,
        };
    }

    /// A crossing task: walk across (done past the far curb), reacting to a threatening
    /// vehicle by stepping back, hesitating or hurrying (see [`Ped::reaction`]).
    fn keep_crossing(
        &mut self,
        c: &StepCtx,
        spot: Spot,
        since: f64,
        mut hurry: bool,
        mut hesitating: bool,
        mut clear_since: f64,
    ) -> TaskStep {
        let t = c.t;
        let sigma = spot.sign();
        let far = 1 - spot.side;
        if sigma * (self.pos[1] - c.street.curb[far]) >= 0.3 {
            self.ti += 1;
            return TaskStep::Continue;
        }
        // Threats are noticed a reaction delay after stepping off.
        let (threat, look_at) = self.crossing_threat(c, &spot, self.cross_speed());
        let threat = threat.filter(|_| t - since >= self.reaction);
        let mark = |p: &mut Self, kind| {
            if c.in_window {
                p.mark(c, kind, look_at);
            }
        };
        let off_curb = sigma * (self.pos[1] - c.street.curb[spot.side]);
        if let Some(th) = threat {
            match self.reaction(&th, off_curb, hurry) {
                Reaction::StepBack => {
                    self.step_backs += 1;
                    if c.in_window {
                        self.events.stepped_back = true;
                    }
                    mark(self, EventKind::SteppedBack);
                    let to = [self.pos[0], c.street.curb_offset(spot.side, 0.5)];
                    self.tasks[self.ti] = Task::StepBack { spot, to };
                    return TaskStep::Continue;
                }
                Reaction::Hesitate => {
                    if !hesitating && c.in_window {
                        self.events.hesitated = true;
                    }
                    hesitating = true;
                    clear_since = f64::NAN;
                    mark(self, EventKind::StoppedOnRoad);
                }
                Reaction::Hurry => {
                    if !hurry && c.in_window {
                        self.events.sped_up = true;
                    }
                    hurry = true;
                    hesitating = false;
                    mark(self, EventKind::Hurried);
                }
            }
        } else if hesitating {
            if clear_since.is_nan() {
                clear_since = t;
            }
            if t - clear_since >= self.reaction {
                hesitating = false;
            }
        }
        self.tasks[self.ti] = Task::Cross {
            spot,
            since,
            hurry,
            hesitating,
            clear_since,
        };
        let speed = if hesitating {
            0.0
        } else if hurry {
            self.hurry_speed()
        } else {
            self.cross_speed()
        };
        let dir = sigma.atan2(0.5 * (spot.x - self.pos[0]));
        let look = self.look_twist(c, sigma * FRAC_PI_2, look_at, t) * 0.7;
        TaskStep::Want(Desire {
            speed,
            dir,
            face: Some(sigma * FRAC_PI_2),
            backward: false,
            accel: if hurry { 2.0 } else { 1.2 },
            social: false,
            look,
        })
    }

    /// How a crosser `off_curb` m onto the road reacts to threat `th`: step back when still
    /// near the curb and hurrying would not get them through first (at most twice), hesitate
    /// when the vehicle is not yet in their path and they can wait, else hurry across.
    fn reaction(&self, th: &Threat, off_curb: f64, hurry: bool) -> Reaction {
        // Hurrying gets them through before it arrives?
        let can_beat = th.tta > th.clear / self.hurry_speed() + 0.3;
        if off_curb < 1.2 && self.step_backs < 2 && !hurry && th.tta > 0.0 && !can_beat {
            Reaction::StepBack
        } else if !th.in_path && th.enter > 0.2 && !hurry && !can_beat {
            Reaction::Hesitate
        } else {
            Reaction::Hurry
        }
    }

    /// A step-back task: walk backwards to the curb point, facing the road, then wait at the
    /// curb afresh.
    fn step_back_to_curb(&mut self, spot: Spot, to: [f64; 2]) -> TaskStep {
        let (dx, dy) = (to[0] - self.pos[0], to[1] - self.pos[1]);
        let dist = dx.hypot(dy);
        if dist < 0.1 {
            self.tasks[self.ti] = Task::curb(spot);
            return TaskStep::Continue;
        }
        let face = spot.sign() * FRAC_PI_2;
        TaskStep::Want(Desire {
            speed: (dist / 0.4).clamp(0.2, 1.0),
            dir: dy.atan2(dx),
            face: Some(face),
            backward: true,
            accel: 2.0,
            social: false,
            look: 0.0,
        })
    }

    /// Trunk twist towards vehicle `look_at` (relative to facing `face`), or a slow scan of
    /// the road when none.
    fn look_twist(&self, c: &StepCtx, face: f64, look_at: Option<usize>, t: f64) -> f64 {
        match look_at {
            Some(j) => {
                let v = &c.vehicles[j];
                let b = (v.y - self.pos[1]).atan2(v.x() - self.pos[0]);
                wrap_angle(b - face).clamp(-0.4, 0.4)
            }
            None => 0.3 * (TAU * t / 2.8 + self.look_phase).sin(),
        }
    }

    /// For each lane, the visible vehicle nearest upstream of (or on) the crossing line at
    /// street x `x`: only it can reach the pedestrian next, the ones behind are held up by it.
    fn nearest_per_lane(c: &StepCtx, x: f64, band: f64) -> [Option<usize>; MAX_LANES] {
        let mut best: [Option<usize>; MAX_LANES] = [None; MAX_LANES];
        for (j, v) in c.vehicles.iter().enumerate() {
            if v.lane >= MAX_LANES || !v.visible(c.street) || v.rear() > v.dir * x + band {
                continue;
            }
            if best[v.lane].is_none_or(|b| c.vehicles[b].s < v.s) {
                best[v.lane] = Some(j);
            }
        }
        best
    }

    /// Gap acceptance at the curb: returns (blocked, the most urgent vehicle to look at,
    /// whether a vehicle is visibly yielding at this crosswalk). The nearest vehicle of each
    /// lane blocks if it would meet the pedestrian anywhere on the planned crossing, or — in
    /// the lanes of the near half of the road — if it reaches the crossing line within the
    /// critical gap; unless it is visibly stopping for them (yielding at this crosswalk and
    /// slow or braking).
    fn curb_check(&self, c: &StepCtx, spot: &Spot) -> (bool, Option<usize>, Option<usize>) {
        let gap = if self.distracted {
            0.45 * self.crit_gap
        } else {
            self.crit_gap
        };
        let mut blocked = false;
        let mut yielding = None;
        let mut best: Option<(f64, usize)> = None;
        let band = 1.0;
        for j in Self::nearest_per_lane(c, spot.x, band)
            .into_iter()
            .flatten()
        {
            let v = &c.vehicles[j];
            let sp = v.dir * spot.x;
            let d = (sp - band) - v.front();
            let tta = if d <= 0.0 { 0.0 } else { d / v.v.max(0.1) };
            if best.is_none_or(|(b, _)| tta < b) && tta < 12.0 {
                best = Some((tta, j));
            }
            if spot.cw.is_some() && v.yield_cw == spot.cw && (v.v < 2.0 || v.a < -0.5) {
                yielding.get_or_insert(j);
                continue;
            }
            let near_half = spot.sign() * c.street.lanes[v.lane].y < 0.0;
            if (near_half && tta < gap)
                || (!self.distracted && self.conflict(v, spot, self.cross_speed()).is_some())
            {
                blocked = true;
            }
        }
        (blocked, best.map(|b| b.1), yielding)
    }

    /// Whether vehicle `v` would be in this pedestrian's path while they cross at `speed`.
    fn conflict(&self, v: &Vehicle, spot: &Spot, speed: f64) -> Option<Threat> {
        let sigma = spot.sign();
        let (ex, ey) = self.ext(sigma * FRAC_PI_2, speed);
        let sp = v.dir * self.pos[0];
        if v.rear() > sp + ex + 0.3 || v.v < 0.5 {
            return None;
        }
        if spot.cw.is_some() && v.yield_cw == spot.cw && (v.v < 2.0 || v.a < -0.5) {
            return None;
        }
        let d = sp - ex - SAFETY_MARGIN - v.front();
        if v.a < -1.0 && d > 0.0 && v.v * v.v / (2.0 * -v.a) < d {
            return None; // visibly braking to a stop before the crossing line
        }
        let tta = if d <= 0.0 { 0.0 } else { d / v.v };
        let t_pass = tta + (v.spec.length + 2.0 * ex) / v.v;
        let q_p = sigma * self.pos[1];
        let q_v = sigma * v.y;
        let hw = v.spec.width / 2.0;
        let enter = (q_v - hw) - (q_p + ey) - SAFETY_MARGIN;
        let clear = (q_v + hw) - (q_p - ey) + SAFETY_MARGIN;
        if clear <= 0.0 {
            return None;
        }
        let t_enter = enter.max(0.0) / speed;
        let t_clear = clear / speed;
        (tta < t_clear + 0.8 && t_pass > t_enter - 0.5).then_some(Threat {
            in_path: enter <= 0.0,
            enter,
            clear,
            tta,
        })
    }

    /// The most urgent visible vehicle conflicting with the rest of the crossing (of the
    /// nearest vehicle of each lane), and the vehicle to look at.
    fn crossing_threat(
        &self,
        c: &StepCtx,
        spot: &Spot,
        speed: f64,
    ) -> (Option<Threat>, Option<usize>) {
        let mut best: Option<(Threat, usize)> = None;
        for j in Self::nearest_per_lane(c, self.pos[0], 1.0)
            .into_iter()
            .flatten()
        {
            if let Some(th) = self.conflict(&c.vehicles[j], spot, speed)
                && best.as_ref().is_none_or(|(b, _)| th.tta < b.tta)
            {
                best = Some((th, j));
            }
        }
        match best {
            Some((th, j)) => (Some(th), Some(j)),
            None => (None, None),
        }
    }

    /// Lateral push (m/s, positive to the left of the walking direction (`sc`, `cc` = sin, cos))
    /// away from other pedestrians ahead within 2 m.
    fn social_push(&self, c: &StepCtx, me: usize, sc: f64, cc: f64) -> f64 {
        let (mut px, mut py) = (0.0, 0.0);
        for (j, o) in c.others.iter().enumerate() {
            if j == me || o[2] == 0.0 {
                continue;
            }
            let (dx, dy) = (self.pos[0] - o[0], self.pos[1] - o[1]);
            if dx.abs() > 2.0 || dy.abs() > 2.0 {
                continue;
            }
            let dist = dx.hypot(dy);
            if dist < 1e-6 || -(dx * cc + dy * sc) / dist < -0.2 {
                continue;
            }
            let f = 0.9 * ((0.6 - dist) / 0.3).exp();
            px += f * dx / dist;
            py += f * dy / dist;
        }
        (-px * sc + py * cc).clamp(-0.6, 0.6)
    }

    /// Integrates the motion towards desire `d`, with the social force, the sidewalk bounds and
    /// the no-collision rule.
    fn apply(&mut self, d: &Desire, c: &StepCtx, me: usize) {
        let dt = c.dt;
        let mut diff = 0.0;
        if d.speed > 0.0 {
            diff = wrap_angle(d.dir - self.chi);
            let rate = if self.u < 0.4 { 6.0 } else { 2.5 };
            self.chi = wrap_angle(self.chi + diff.clamp(-rate * dt, rate * dt));
            diff = wrap_angle(d.dir - self.chi);
        }
        let target = if d.speed > 0.0 {
            d.speed * diff.cos().max(0.1)
        } else {
            0.0
        };
        let u_new = (self.u + (target - self.u).clamp(-2.5 * dt, d.accel * dt)).max(0.0);
        let mut np = self.pos;
        let mut vel = [0.0, 0.0];
        if u_new > 0.0 {
            let (sc, cc) = self.chi.sin_cos();
            vel = [u_new * cc, u_new * sc];
            if d.social && u_new > 0.05 {
                let lat = self.social_push(c, me, sc, cc);
                vel[0] -= lat * sc;
                vel[1] += lat * cc;
            }
            np = [self.pos[0] + vel[0] * dt, self.pos[1] + vel[1] * dt];
            if d.social
                && let Some(side) = c.street.side_of(self.pos[1])
            {
                let sg = Street::side_sign(side);
                let w = c.street.sidewalk_width(side);
                let q = (sg * (np[1] - c.street.curb[side])).clamp(0.4, w - 0.05);
                np[1] = c.street.curb[side] + sg * q;
            }
        }
        let target_h = if d.backward {
            d.face.unwrap_or(self.heading)
        } else if u_new > 0.3 {
            vel[1].atan2(vel[0])
        } else if let Some(f) = d.face {
            f
        } else if d.speed > 0.0 {
            self.chi
        } else {
            self.heading
        };
        let dh = wrap_angle(target_h - self.heading);
        let h_new = if dh == 0.0 {
            self.heading
        } else {
            wrap_angle(self.heading + (dh * (dt / 0.25).min(1.0)).clamp(-4.0 * dt, 4.0 * dt))
        };
        let moved = np != self.pos;
        let near = match c.street.side_of(np[1]) {
            Some(side) => (np[1] - c.street.curb[side]).abs() < ROAD_REACH,
            None => true,
        };
        // Standing still with the same heading cannot create a conflict (the extent only
        // shrinks when slowing down); otherwise check the grown vehicle boxes.
        let blocked = near && (moved || h_new != self.heading) && {
            let speed = (np[0] - self.pos[0]).hypot(np[1] - self.pos[1]) / dt;
            let (ex, ey) = self.ext(h_new, speed);
            c.vehicles.iter().any(|v| v.conflicts(np[0], np[1], ex, ey))
        };
        if blocked {
            self.u = 0.0;
            self.vel = [0.0, 0.0];
            self.v_fwd = 0.0;
        } else {
            self.vel = [(np[0] - self.pos[0]) / dt, (np[1] - self.pos[1]) / dt];
            self.pos = np;
            self.u = u_new;
            self.heading = h_new;
            self.v_fwd = if moved {
                let (sh, ch) = h_new.sin_cos();
                self.vel[0] * ch + self.vel[1] * sh
            } else {
                0.0
            };
        }
        self.twist += (d.look - self.twist) * (dt / 0.3).min(1.0);
        self.phase += self.body.phase_rate(self.v_fwd) * dt;
    }
}

/// Sum of the straight segments from `start` through the Walk targets, and the pauses (s),
/// at `speed`: a lower bound of how long the plan takes.
fn plan_time(start: [f64; 2], tasks: &[Task], speed: f64) -> f64 {
    let mut p = start;
    let mut t = 0.0;
    for task in tasks {
        match *task {
            Task::Walk { to, .. } => {
                t += (to[0] - p[0]).hypot(to[1] - p[1]) / speed;
                p = to;
            }
            Task::Pause { dur, .. } => t += dur,
            Task::Curb { .. } => t += 1.0,
            _ => {}
        }
    }
    t
}

fn pref_speed<R: Rng>(rng: &mut R) -> f64 {
    let v: f64 = Normal::new(1.3, 0.15).expect("normal").sample(rng);
    v.clamp(1.0, 1.6)
}

/// Like [`exit_tasks`], but half of the time into a door 3–15 m ahead (a crosser's
/// errand on the other side).
#[allow(clippy::too_many_arguments)]
fn exit_tasks_near<R: Rng>(
    rng: &mut R,
    street: &Street,
    side: usize,
    y: f64,
    x: f64,
    dir: f64,
    speed: f64,
    tasks: &mut Vec<Task>,
) {
    let room = street.half_length - 2.0 - dir * x;
    if room > 4.0 && rng.random_bool(0.5) {
        let xd = x + dir * rng.random_range(3.0..room.min(15.0));
        let yd = street.curb_offset(side, street.sidewalk_width(side) - 0.1);
        tasks.push(Task::Walk {
            to: [xd, y],
            speed,
            arrive: false,
            exit: false,
        });
        tasks.push(Task::Walk {
            to: [xd, yd],
            speed,
            arrive: true,
            exit: true,
        });
    } else {
        exit_tasks(rng, street, side, y, x, dir, speed, tasks);
    }
}

/// Where a pedestrian leaves, given where it walks along the sidewalk of `side` on line `y`
/// in direction `dir` from `x`: appends the tasks (to the border, or into a door ahead).
#[allow(clippy::too_many_arguments)]
fn exit_tasks<R: Rng>(
    rng: &mut R,
    street: &Street,
    side: usize,
    y: f64,
    x: f64,
    dir: f64,
    speed: f64,
    tasks: &mut Vec<Task>,
) {
    let hl = street.half_length;
    let room = hl - 2.0 - dir * x;
    if rng.random_bool(DOOR_PROB) && room > 4.0 {
        let xd = x + dir * rng.random_range(2.0..room);
        let yd = street.curb_offset(side, street.sidewalk_width(side) - 0.1);
        tasks.push(Task::Walk {
            to: [xd, y],
            speed,
            arrive: false,
            exit: false,
        });
        tasks.push(Task::Walk {
            to: [xd, yd],
            speed,
            arrive: true,
            exit: true,
        });
    } else {
        tasks.push(Task::Walk {
            to: [dir * (hl + 1.0), y],
            speed,
            arrive: false,
            exit: true,
        });
    }
}

/// Where a pedestrian enters on the sidewalk of `side` on line `y`: at the border walking in
/// direction `dir` (80 %), or out of a door. Returns (start position, heading, speed, dir)
/// and pushes the first task for a door start.
fn entry<R: Rng>(
    rng: &mut R,
    street: &Street,
    side: usize,
    y: f64,
    pref: f64,
    tasks: &mut Vec<Task>,
) -> ([f64; 2], f64, f64, f64) {
    let hl = street.half_length;
    let dir = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    if rng.random_bool(1.0 - DOOR_PROB) {
        let h = if dir > 0.0 { 0.0 } else { PI };
        ([-dir * hl, y], h, pref, dir)
    } else {
        let x0 = rng.random_range(-hl + 2.0..hl - 2.0);
        let yd = street.curb_offset(side, street.sidewalk_width(side) - 0.1);
        tasks.push(Task::Walk {
            to: [x0 + dir * 1.0, y],
            speed: pref,
            arrive: false,
            exit: false,
        });
        let h = (y - yd).atan2(dir * 1.0);
        ([x0, yd], h, 0.5, dir)
    }
}

/// Draws the pedestrians of a scene (`duration` s long) on `street`.
///
/// The count is Poisson(`pedestrians_per_scene`). Units are drawn until the count is
/// reached: idle groups of 2–4 (12 % of the pedestrians), crossers (`crosser_fraction`, of which
/// `jaywalk_prob` jaywalk mid-block) and sidewalk walkers (the rest). A walker's spawn time
/// is uniform over the times for which its (shortest) lifetime overlaps the window, so that
/// every drawn pedestrian appears in the scene, many are already there at t = 0 and tracks
/// start and end mid-scene; a crosser's is set so that it reaches the curb at a uniform time
/// from 3 s before the window to 1 s before its end; groups are standing at t = 0.
pub(crate) fn populate<R: Rng>(street: &Street, cfg: &SynthConfig, rng: &mut R) -> Vec<Ped> {
    let n = if cfg.pedestrians_per_scene > 0.0 {
        Poisson::new(cfg.pedestrians_per_scene)
            .expect("poisson")
            .sample(rng) as usize
    } else {
        0
    };
    // Unit probabilities giving GROUP_FRACTION of the pedestrians in groups (3 on average)
    // and `crosser_fraction` crossers.
    let p_group = GROUP_FRACTION / (3.0 - 2.0 * GROUP_FRACTION);
    let p_cross = cfg.crosser_fraction * (1.0 + 2.0 * p_group) / (1.0 - p_group);
    let mut peds = Vec::with_capacity(n + 3);
    while peds.len() < n {
        let r: f64 = rng.random();
        let side = if rng.random_bool(0.5) { LOW } else { HIGH };
        if r < p_group && n - peds.len() >= 2 {
            peds.extend(idle_group(rng, street, cfg, side, n - peds.len()));
            continue;
        }
        let crosser = r < p_group + (1.0 - p_group) * p_cross;
        peds.push(single_pedestrian(rng, street, cfg, side, crosser));
    }
    peds.sort_by(|a, b| a.spawn_time.total_cmp(&b.spawn_time));
    peds
}

/// An idle group of 2–4 (at most `room`) standing in a circle on the sidewalk of `side`,
/// already there at the warm-up start, leaving together in one direction after a while.
fn idle_group<R: Rng>(
    rng: &mut R,
    street: &Street,
    cfg: &SynthConfig,
    side: usize,
    room: usize,
) -> Vec<Ped> {
    let hl = street.half_length;
    let size = rng.random_range(2..=4usize).min(room);
    let cx = rng.random_range(-hl + 4.0..hl - 4.0);
    let cy = street.walk_y(side, 0.5);
    let radius = rng.random_range(0.45..0.8);
    let a0 = rng.random_range(0.0..TAU);
    let stand: f64 = rng.random_range(5.0..40.0);
    let spawn = -rng.random_range(0.0..(stand - 2.0).min(MAX_WARMUP));
    let dir = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let mut members = Vec::with_capacity(size);
    for k in 0..size {
        let a = a0 + TAU * k as f64 / size as f64 + rng.random_range(-0.3..0.3);
        let pos = [cx + radius * a.cos(), cy + radius * a.sin()];
        let face = wrap_angle(a + PI);
        let pref = pref_speed(rng);
        let y = street.walk_y(side, rng.random_range(0.2..0.8));
        let mut tasks = vec![Task::Pause {
            dur: stand + rng.random_range(0.0..1.5),
            until: f64::NAN,
            face: Some(face),
        }];
        tasks.push(Task::Walk {
            to: [pos[0] + dir * 1.5, y],
            speed: pref,
            arrive: false,
            exit: false,
        });
        exit_tasks(rng, street, side, y, pos[0], dir, pref, &mut tasks);
        let body = BodyParams::random(rng);
        members.push(Ped::new(
            rng,
            cfg.rolling_prob,
            PedKind::Group,
            body,
            pref,
            pos,
            face,
            0.0,
            tasks,
            spawn,
        ));
    }
    members
}

/// A single pedestrian's plan while it is being drawn: where it starts and what it does.
struct Plan {
    kind: PedKind,
    start: [f64; 2],
    heading: f64,
    /// Walking speed at the start (m/s).
    u: f64,
    tasks: Vec<Task>,
    /// For crossers: the time from spawning to reaching the curb.
    approach: Option<f64>,
}

/// A walker or (`crosser`) a crosser on the sidewalk of `side`: entry, plan, spawn time and
/// body, drawn in that order.
fn single_pedestrian<R: Rng>(
    rng: &mut R,
    street: &Street,
    cfg: &SynthConfig,
    side: usize,
    crosser: bool,
) -> Ped {
    let duration = cfg.duration_s;
    let pref = pref_speed(rng);
    let y = street.walk_y(side, rng.random_range(0.0..1.0));
    let mut tasks = Vec::new();
    let (start, heading, u, dir) = entry(rng, street, side, y, pref, &mut tasks);
    let mut plan = Plan {
        kind: PedKind::Walker,
        start,
        heading,
        u,
        tasks,
        approach: None,
    };
    if crosser {
        plan_crossing(rng, street, cfg.jaywalk_prob, side, y, pref, &mut plan);
    } else {
        plan_sidewalk_walk(rng, street, side, y, dir, pref, &mut plan);
    }
    let spawn = match plan.approach {
        // Crossers reach the curb at a uniform time from 3 s before the window to 1 s
        // before its end, so that most crossings happen inside the window.
        Some(a) => (rng.random_range(-3.0..(duration - 1.0).max(-2.0)) - a).max(-MAX_WARMUP),
        None => {
            let life = plan_time(plan.start, &plan.tasks, pref * 1.25);
            rng.random_range(-life.min(MAX_WARMUP)..(duration - 0.3).max(0.0))
        }
    };
    let body = BodyParams::random(rng);
    Ped::new(
        rng,
        cfg.rolling_prob,
        plan.kind,
        body,
        pref,
        plan.start,
        plan.heading,
        plan.u,
        plan.tasks,
        spawn,
    )
}

/// Street x where the plan so far ends: the last walk's target, else `start`.
fn plan_end_x(start: [f64; 2], tasks: &[Task]) -> f64 {
    tasks.last().map_or(start[0], |t| match t {
        Task::Walk { to, .. } => to[0],
        _ => start[0],
    })
}

/// A crosser's plan: walk to a crossing point (half of them come out of a door near it),
/// wait at the curb, cross, walk on from the far side; sets the kind and the approach time.
fn plan_crossing<R: Rng>(
    rng: &mut R,
    street: &Street,
    jaywalk_prob: f64,
    side: usize,
    y: f64,
    pref: f64,
    plan: &mut Plan,
) {
    let (kind, spot) = crossing_spot(rng, street, jaywalk_prob, side);
    plan.kind = kind;
    if rng.random_bool(0.5) {
        start_from_door_near(rng, street, side, y, pref, spot.x, plan);
    }
    let here = plan_end_x(plan.start, &plan.tasks);
    let tasks = &mut plan.tasks;
    let toward = if spot.x >= here { 1.0 } else { -1.0 };
    if (spot.x - here).abs() > 2.0 {
        tasks.push(Task::Walk {
            to: [spot.x - toward * 1.2, y],
            speed: pref,
            arrive: false,
            exit: false,
        });
    }
    let curb_y = street.curb_offset(side, rng.random_range(0.45..0.6));
    tasks.push(Task::Walk {
        to: [spot.x, curb_y],
        speed: pref,
        arrive: true,
        exit: false,
    });
    plan.approach = Some(plan_time(plan.start, tasks, pref));
    tasks.push(Task::curb(spot));
    let far = 1 - side;
    let yb = street.walk_y(far, rng.random_range(0.0..1.0));
    let dir2 = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    tasks.push(Task::Walk {
        to: [spot.x + dir2 * 0.8, yb],
        speed: pref,
        arrive: false,
        exit: false,
    });
    exit_tasks_near(rng, street, far, yb, spot.x + dir2 * 0.8, dir2, pref, tasks);
}

/// Where a crosser crosses: mid-block (a jaywalker: with `jaywalk_prob`, or always without
/// crosswalks; up to 30 tries for a point 6 m clear of them), else on a random crosswalk.
fn crossing_spot<R: Rng>(
    rng: &mut R,
    street: &Street,
    jaywalk_prob: f64,
    side: usize,
) -> (PedKind, Spot) {
    let hl = street.half_length;
    let jay = street.crosswalks.is_empty() || rng.random_bool(jaywalk_prob);
    if jay {
        for _ in 0..30 {
            let x = rng.random_range(-hl + 4.0..hl - 4.0);
            if street.crosswalk_at(x, 6.0).is_none() {
                return (PedKind::Jaywalker, Spot { x, side, cw: None });
            }
        }
    }
    let c = rng.random_range(0..street.crosswalks.len());
    let cw = &street.crosswalks[c];
    let x = cw.x + rng.random_range(-1.0..1.0) * (cw.width / 2.0 - 0.6);
    (
        PedKind::Crosser,
        Spot {
            x,
            side,
            cw: Some(c),
        },
    )
}

/// Replaces a crosser's entry by a door 3–15 m from the crossing point at street x
/// `spot_x`, walking out onto line `y` towards it.
fn start_from_door_near<R: Rng>(
    rng: &mut R,
    street: &Street,
    side: usize,
    y: f64,
    pref: f64,
    spot_x: f64,
    plan: &mut Plan,
) {
    let hl = street.half_length;
    let x0 = (spot_x + rng.random_range(-1.0f64..1.0).signum() * rng.random_range(3.0..15.0))
        .clamp(-hl + 2.0, hl - 2.0);
    let yd = street.curb_offset(side, street.sidewalk_width(side) - 0.1);
    let toward = if spot_x >= x0 { 1.0 } else { -1.0 };
    plan.tasks.clear();
    plan.tasks.push(Task::Walk {
        to: [x0 + toward, y],
        speed: pref,
        arrive: false,
        exit: false,
    });
    plan.start = [x0, yd];
    plan.heading = (y - yd).atan2(toward);
    plan.u = 0.5;
}

/// A walker's plan along the sidewalk of `side` on line `y` in direction `dir`: turn around
/// somewhere and walk back (10 %), or walk on, maybe pausing on the way (30 %), and leave.
fn plan_sidewalk_walk<R: Rng>(
    rng: &mut R,
    street: &Street,
    side: usize,
    y: f64,
    dir: f64,
    pref: f64,
    plan: &mut Plan,
) {
    let hl = street.half_length;
    plan.kind = PedKind::Walker;
    let x_here = plan_end_x(plan.start, &plan.tasks);
    let tasks = &mut plan.tasks;
    if rng.random_bool(0.1) {
        // Turns around somewhere and walks back.
        let xt = x_here + dir * rng.random_range(3.0..(hl - dir * x_here - 2.0).max(3.5));
        tasks.push(Task::Walk {
            to: [xt, y],
            speed: pref,
            arrive: false,
            exit: false,
        });
        tasks.push(Task::Walk {
            to: [-dir * (hl + 1.0), y],
            speed: pref,
            arrive: false,
            exit: true,
        });
    } else if rng.random_bool(0.3) {
        // A pause: a look at a shop window, the phone, or the street.
        let room = (hl - 2.0 - dir * x_here).max(1.0);
        let xp = x_here + dir * rng.random_range(0.5..room.max(0.6));
        let face = match rng.random_range(0..3) {
            0 => Some(Street::side_sign(side) * FRAC_PI_2),
            1 => Some(-Street::side_sign(side) * FRAC_PI_2),
            _ => None,
        };
        tasks.push(Task::Walk {
            to: [xp, y],
            speed: pref,
            arrive: true,
            exit: false,
        });
        tasks.push(Task::Pause {
            dur: rng.random_range(1.5..6.0),
            until: f64::NAN,
            face,
        });
        exit_tasks(rng, street, side, y, xp, dir, pref, tasks);
    } else {
        exit_tasks(rng, street, side, y, x_here, dir, pref, tasks);
    }
}
