//! The simulation loop on a fixed internal step and the assembly of the output scene at any
//! frame rate.
//!
//! The world runs from a short warm-up start ([`WARMUP`] before t = 0, with traffic already
//! placed along the lanes and pedestrians moved along their plans, so that queues, yields
//! and curb waits are under way at t = 0) to the end of the window, in
//! steps of [`DT`]. Each step: vehicles enter their lanes (Poisson arrivals, delayed while
//! the lane entry is occupied), pedestrians whose spawn time has come appear, vehicles move
//! (seeing the pedestrians' state at the start of the step), then pedestrians move (seeing
//! the vehicles' new positions). From t = 0 on, every living agent's state is recorded per
//! step; output frames are interpolated between the two steps around their time, so the
//! same seed gives the same motion at every output rate.

use super::body::BodySample;
use super::pedestrians::{Ped, StepCtx};
use super::street::Street;
use super::vehicles::{ENTRY_RUN_IN, PedView, Vehicle, VehicleSpec, entry_speed, step_vehicles};
use super::{InteractionStats, SynthConfig};
use crate::geometry::VehicleBox;
use crate::scene::{PedestrianTrack, Scene, VehicleTrack};
use crate::skeleton::{NUM_JOINTS, Pose};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// xoshiro256++ (Blackman and Vigna): a small, fast generator for the measurement noise and
/// dropouts, the bulk of the random numbers of a scene. Seeded by splitmix64.
pub(crate) struct Xoshiro([u64; 4]);

impl Xoshiro {
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut z = seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
        let mut next = || {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            x ^ (x >> 31)
        };
        Xoshiro([next(), next(), next(), next()])
    }
}

impl rand::RngCore for Xoshiro {
    #[inline]
    fn next_u64(&mut self) -> u64 {
        let s = &mut self.0;
        let r = (s[0].wrapping_add(s[3])).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        r
    }

    #[inline]
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    fn fill_bytes(&mut self, dst: &mut [u8]) {
        for chunk in dst.chunks_mut(8) {
            let v = self.next_u64().to_le_bytes();
            chunk.copy_from_slice(&v[..chunk.len()]);
        }
    }
}

/// Internal simulation step (s).
pub(crate) const DT: f64 = 0.04;
/// Warm-up before the window (s): traffic placed at its start settles into queues and
/// yields, pedestrians into their waits.
pub(crate) const WARMUP: f64 = 8.0;

/// A vehicle that will enter a lane.
#[derive(Clone, Debug)]
pub(crate) struct Arrival {
    pub time: f64,
    pub spec: VehicleSpec,
}

/// The state of one synthetic scene.
pub(crate) struct World {
    pub street: Street,
    pub duration: f64,
    /// First and last step index (t = k · DT); recording starts at k = 0.
    pub k_start: i64,
    pub k_end: i64,
    pub vehicles: Vec<Vehicle>,
    /// Pending arrivals per lane, in time order, and the next one to place.
    pub arrivals: Vec<Vec<Arrival>>,
    next_arrival: Vec<usize>,
    /// Vehicles that have left after being recorded.
    pub finished: Vec<Vehicle>,
    spawned_vehicles: usize,
    /// Pedestrians in spawn-time order.
    pub peds: Vec<Ped>,
    next_ped: usize,
    views: Vec<PedView>,
    snaps: Vec<[f64; 3]>,
    order: Vec<usize>,
}

impl World {
    /// A world with the given agents, simulated from `warmup` seconds before t = 0.
    pub fn new(
        street: Street,
        duration: f64,
        vehicles: Vec<Vehicle>,
        arrivals: Vec<Vec<Arrival>>,
        mut peds: Vec<Ped>,
        warmup: f64,
    ) -> Self {
        // Pedestrians due before the warm-up start are moved along their plans to where
        // they are at the start (only walking and pausing happen that early).
        let start = -warmup.max(0.0);
        peds.retain_mut(|p| {
            if p.spawn_time < start {
                let skip = start - p.spawn_time;
                p.spawn_time = start;
                p.fast_forward(skip, &street)
            } else {
                true
            }
        });
        peds.sort_by(|a, b| a.spawn_time.total_cmp(&b.spawn_time));
        let k_start = (start / DT).floor() as i64;
        let k_end = (duration / DT - 1e-9).ceil() as i64;
        let n_lanes = street.lanes.len();
        let mut arrivals = arrivals;
        arrivals.resize(n_lanes, Vec::new());
        World {
            street,
            duration,
            k_start,
            k_end,
            spawned_vehicles: vehicles.len(),
            vehicles,
            finished: Vec::new(),
            order: Vec::new(),
            arrivals,
            next_arrival: vec![0; n_lanes],
            views: Vec::with_capacity(peds.len()),
            snaps: Vec::with_capacity(peds.len()),
            peds,
            next_ped: 0,
        }
    }

    /// Runs the whole simulation; `rng` drives the in-simulation random decisions.
    pub fn run(&mut self, rng: &mut ChaCha8Rng) {
        let steps = (self.k_end + 1).max(0) as usize;
        for k in self.k_start..=self.k_end {
            let t = k as f64 * DT;
            self.spawn(t, steps);
            if k >= 0 {
                self.record(k as usize);
            }
            if k < self.k_end {
                self.step(t, rng);
            }
        }
    }

    fn spawn(&mut self, t: f64, steps: usize) {
        let entry_s = -(self.street.vehicle_half_length + ENTRY_RUN_IN);
        for lane in 0..self.arrivals.len() {
            while let Some(a) = self.arrivals[lane].get(self.next_arrival[lane]) {
                if a.time > t {
                    break;
                }
                let Some(v) = entry_speed(&self.vehicles, lane, entry_s, &a.spec) else {
                    break;
                };
                let mut veh = Vehicle::new(
                    self.spawned_vehicles,
                    a.spec.clone(),
                    &self.street,
                    lane,
                    entry_s,
                    v,
                );
                self.spawned_vehicles += 1;
                veh.rec.reserve(steps.min(600));
                self.vehicles.push(veh);
                self.next_arrival[lane] += 1;
            }
        }
        while let Some(p) = self.peds.get_mut(self.next_ped) {
            if p.spawn_time > t {
                break;
            }
            p.spawned = true;
            p.alive = true;
            self.next_ped += 1;
        }
    }

    fn record(&mut self, k: usize) {
        for p in self.peds.iter_mut().filter(|p| p.alive) {
            if p.rec.is_empty() {
                p.rec_first = k;
                p.rec.reserve((self.k_end as usize + 1).saturating_sub(k));
            }
            let s = p.sample();
            p.rec.push(s);
        }
        for v in self.vehicles.iter_mut().filter(|v| v.alive) {
            if v.rec.is_empty() {
                v.rec_first = k;
            }
            v.rec.push(v.s);
        }
    }

    fn step(&mut self, t: f64, rng: &mut ChaCha8Rng) {
        let in_window = t >= 0.0 && t <= self.duration;
        self.views.clear();
        self.snaps.clear();
        for p in &self.peds {
            if p.alive && p.near_road(&self.street) {
                self.views.push(p.view(&self.street));
            }
            self.snaps
                .push([p.pos[0], p.pos[1], if p.alive { 1.0 } else { 0.0 }]);
        }
        step_vehicles(
            &mut self.vehicles,
            &self.street,
            &self.views,
            DT,
            in_window,
            &mut self.order,
        );
        // Vehicles that left: keep the recorded ones for the output, drop the others.
        if self.vehicles.iter().any(|v| !v.alive) {
            let (gone, alive): (Vec<Vehicle>, Vec<Vehicle>) = std::mem::take(&mut self.vehicles)
                .into_iter()
                .partition(|v| !v.alive);
            self.vehicles = alive;
            self.finished
                .extend(gone.into_iter().filter(|v| !v.rec.is_empty()));
        }
        let ctx = StepCtx {
            street: &self.street,
            vehicles: &self.vehicles,
            others: &self.snaps,
            t,
            dt: DT,
            in_window,
        };
        for (i, p) in self.peds.iter_mut().enumerate() {
            p.step(&ctx, i, rng);
        }
    }

    /// The output scene at `fps` with measurement noise and dropouts, and its statistics.
    pub fn into_scene(
        self,
        cfg: &SynthConfig,
        id: String,
        noise_rng: &mut Xoshiro,
        drop_rng: &mut Xoshiro,
    ) -> (Scene, InteractionStats) {
        let n_frames = frame_count(cfg.duration_s, cfg.fps);
        let timestamps_us: Vec<i64> = (0..n_frames)
            .map(|f| (f as f64 * 1e6 / cfg.fps).round() as i64)
            .collect();
        let at = frame_steps(n_frames, cfg.fps);
        let mut stats = InteractionStats {
            scenes: 1,
            frames: n_frames,
            ..Default::default()
        };
        let pedestrians = self.pedestrian_tracks(cfg, &at, noise_rng, drop_rng, &mut stats);
        stats.pedestrians = pedestrians.len();
        let vehicles = self.vehicle_tracks(&at, &mut stats);
        stats.vehicles = vehicles.len();
        let scene = Scene {
            id,
            source: "synthetic".into(),
            split: None,
            timestamps_us,
            pedestrians,
            vehicles,
            box_tracks: vec![],
        };
        (scene, stats)
    }

    /// The output tracks of the recorded pedestrians, in spawn order: posed at each frame
    /// step `at`, with noise, then detection gaps; pedestrians left with no pose are dropped.
    /// Adds their rows and events to `stats`.
    fn pedestrian_tracks(
        &self,
        cfg: &SynthConfig,
        at: &[(usize, f64)],
        noise_rng: &mut Xoshiro,
        drop_rng: &mut Xoshiro,
        stats: &mut InteractionStats,
    ) -> Vec<PedestrianTrack> {
        let p_drop = cfg.dropout_prob / cfg.fps;
        let mut pedestrians = Vec::new();
        for p in &self.peds {
            if p.rec.is_empty() {
                continue;
            }
            let (mut poses, mut present) = noisy_poses(p, &self.street, cfg, at, noise_rng);
            if present == 0 {
                continue;
            }
            if p_drop > 0.0 {
                drop_gaps(&mut poses, p_drop, cfg.fps, drop_rng);
                present = poses.iter().filter(|p| p.is_some()).count();
                if present == 0 {
                    continue;
                }
            }
            stats.pedestrian_rows += present;
            stats.add_pedestrian(p.kind, &p.events);
            pedestrians.push(PedestrianTrack {
                id: format!("ped-{:03}", pedestrians.len()),
                poses,
            });
        }
        pedestrians
    }

    /// The output tracks of the recorded vehicles (finished or not), in arrival order: boxes
    /// at each frame step `at` while on the modelled street; vehicles never on it are
    /// dropped. Adds their rows, yields and courteous drivers to `stats`.
    fn vehicle_tracks(
        &self,
        at: &[(usize, f64)],
        stats: &mut InteractionStats,
    ) -> Vec<VehicleTrack> {
        let mut vehicles = Vec::new();
        let mut all: Vec<&Vehicle> = self.finished.iter().chain(self.vehicles.iter()).collect();
        all.sort_by_key(|v| v.order);
        for v in all {
            if v.rec.is_empty() {
                continue;
            }
            let (boxes, present) = vehicle_boxes(v, &self.street, at);
            if present == 0 {
                continue;
            }
            stats.vehicle_rows += present;
            if v.yielded_in_window {
                stats.yielding_vehicles += 1;
            }
            if v.spec.courteous {
                stats.courteous_vehicles += 1;
            }
            vehicles.push(VehicleTrack {
                id: format!("veh-{:03}", vehicles.len()),
                category: Some(v.spec.kind.name().to_string()),
                boxes,
            });
        }
        vehicles
    }
}

/// The (internal step, weight towards the next step) of each of `n_frames` output frames at
/// `fps`; weights within 1e-9 of a step snap to it, so frames on a step are exact.
fn frame_steps(n_frames: usize, fps: f64) -> Vec<(usize, f64)> {
    (0..n_frames)
        .map(|f| {
            let kf = f as f64 / fps / DT;
            let mut k = kf.floor();
            let mut w = kf - k;
            if w > 1.0 - 1e-9 {
                k += 1.0;
                w = 0.0;
            } else if w < 1e-9 {
                w = 0.0;
            }
            (k as usize, w)
        })
        .collect()
}

/// The body sample between steps `k` and `k + 1` at weight `w` of a recording starting at
/// step `first`; `None` outside the recording.
fn sample_at(rec: &[BodySample], first: usize, k: usize, w: f64) -> Option<BodySample> {
    let i = k.checked_sub(first)?;
    let a = rec.get(i)?;
    if w == 0.0 {
        return Some(*a);
    }
    let b = rec.get(i + 1)?;
    Some(a.lerp(b, w))
}

/// Pedestrian `p`'s world pose at each frame step `at` (`None` outside its recording), with
/// Gaussian joint noise of `cfg.noise_m`, and the number of frames with a pose.
fn noisy_poses(
    p: &Ped,
    street: &Street,
    cfg: &SynthConfig,
    at: &[(usize, f64)],
    noise_rng: &mut Xoshiro,
) -> (Vec<Option<Pose>>, usize) {
    let mut poses: Vec<Option<Pose>> = Vec::with_capacity(at.len());
    let mut present = 0usize;
    for (f, &(k, w)) in at.iter().enumerate() {
        let Some(st) = sample_at(&p.rec, p.rec_first, k, w) else {
            poses.push(None);
            continue;
        };
        let mut pose = [[0.0; 3]; NUM_JOINTS];
        let t = f as f64 / cfg.fps;
        p.body.pose(
            &st,
            t,
            street.cos_yaw,
            street.sin_yaw,
            street.offset,
            &mut pose,
        );
        if cfg.noise_m > 0.0 {
            for j in pose.iter_mut() {
                for c in j.iter_mut() {
                    let n: f64 = StandardNormal.sample(noise_rng);
                    *c += cfg.noise_m * n;
                }
            }
        }
        poses.push(Some(pose));
        present += 1;
    }
    (poses, present)
}

/// Short detection gaps: each frame with a pose starts, with probability `p_drop`, a gap of
/// 0.08–0.25 s (at least one frame) at `fps`.
fn drop_gaps(poses: &mut [Option<Pose>], p_drop: f64, fps: f64, drop_rng: &mut Xoshiro) {
    let n_frames = poses.len();
    let mut f = 0;
    while f < n_frames {
        if poses[f].is_some() && drop_rng.random::<f64>() < p_drop {
            let len = ((drop_rng.random_range(0.08..0.25) * fps).round() as usize).max(1);
            for slot in poses.iter_mut().skip(f).take(len) {
                *slot = None;
            }
            f += len;
        } else {
            f += 1;
        }
    }
}

/// Vehicle `v`'s world box at each frame step `at` while its centre is on the modelled
/// street (`None` elsewhere), and the number of frames with a box.
fn vehicle_boxes(
    v: &Vehicle,
    street: &Street,
    at: &[(usize, f64)],
) -> (Vec<Option<VehicleBox>>, usize) {
    let origin = street.offset;
    let mut boxes: Vec<Option<VehicleBox>> = Vec::with_capacity(at.len());
    let mut present = 0usize;
    let heading = crate::geometry::wrap_angle(
        street.yaw
            + if v.dir > 0.0 {
                0.0
            } else {
                std::f64::consts::PI
            },
    );
    for &(k, w) in at {
        let s = k.checked_sub(v.rec_first).and_then(|i| {
            let a = *v.rec.get(i)?;
            if w == 0.0 {
                Some(a)
            } else {
                v.rec.get(i + 1).map(|b| a + (b - a) * w)
            }
        });
        match s {
            Some(s) if s.abs() <= street.vehicle_half_length => {
                let c = street.to_world(v.dir * s, v.y);
                boxes.push(Some(VehicleBox {
                    center: [c[0], c[1], origin[2] + v.spec.height / 2.0],
                    length: v.spec.length,
                    width: v.spec.width,
                    height: v.spec.height,
                    heading,
                }));
                present += 1;
            }
            _ => boxes.push(None),
        }
    }
    (boxes, present)
}

/// Number of output frames of a `duration` s scene at `fps`: frames at 0, 1/fps, … ≤ duration.
pub(crate) fn frame_count(duration: f64, fps: f64) -> usize {
    (duration * fps + 1e-9).floor() as usize + 1
}

/// Poisson vehicle arrivals per lane over [`start`, `end`) at `rate` (veh/s), each with a
/// random vehicle.
pub(crate) fn draw_arrivals<R: Rng>(
    rng: &mut R,
    lanes: usize,
    rates: &[f64],
    start: f64,
    end: f64,
    courteous_prob: f64,
) -> Vec<Vec<Arrival>> {
    (0..lanes)
        .map(|l| {
            let mut out = Vec::new();
            let rate = rates[l];
            if rate <= 0.0 {
                return out;
            }
            let mut t = start;
            loop {
                t += headway(rng, rate);
                if t >= end {
                    break;
                }
                out.push(Arrival {
                    time: t,
                    spec: VehicleSpec::random(rng, courteous_prob),
                });
            }
            out
        })
        .collect()
}

/// A time gap between arrivals at `rate` (veh/s): shifted exponential, ≥ 0.8 s.
fn headway<R: Rng>(rng: &mut R, rate: f64) -> f64 {
    let u: f64 = rng.random();
    0.8 - (1.0 - u).ln() / rate
}

/// The traffic already on the road at the warm-up start: per lane, vehicles from the lane
/// end back to the entry, spaced as the arrival process at `rate` would space them at their
/// desired speeds (each at least its headway behind the next).
pub(crate) fn initial_traffic<R: Rng>(
    rng: &mut R,
    street: &Street,
    rates: &[f64],
    courteous_prob: f64,
) -> Vec<Vehicle> {
    let entry = -(street.vehicle_half_length + ENTRY_RUN_IN);
    let end = street.vehicle_half_length + 10.0;
    let mut out = Vec::new();
    for (lane, &rate) in rates.iter().enumerate() {
        if rate <= 0.0 {
            continue;
        }
        // Front of the next vehicle ahead (none yet: the lane end plus a random offset).
        let mut ahead = end + headway(rng, rate) * 10.0;
        let mut ahead_v = f64::INFINITY;
        loop {
            let spec = VehicleSpec::random(rng, courteous_prob);
            let v = spec.v0.min(ahead_v);
            let gap = (headway(rng, rate) * v).max(2.0 + v * spec.headway);
            let front = ahead - gap;
            let s = front - spec.length / 2.0;
            if s < entry {
                break;
            }
            ahead = s - spec.length / 2.0;
            ahead_v = v;
            out.push(Vehicle::new(out.len(), spec, street, lane, s, v));
        }
    }
    out
}
