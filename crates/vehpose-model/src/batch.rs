//! Input batches: raw poses and boxes in, every input-only quantity computed once (outside
//! autodiff, on `f64`) and put on the device as plain tensors.
//!
//! Raw layout (row-major `f32`, metres, world frame of the normalised sample):
//! - pedestrians `[B, P, T_in, 15, 3]` (joints in `vehpose_data::skeleton` order),
//! - vehicles `[B, K, T_in, 8, 3]` (corners in Waymo order, `vehpose_data::geometry`),
//! - optional ground-truth future `[B, P, T_out, 15, 3]`.
//!
//! P and K are the same for every sample of a batch (the samples of one condition).
//!
//! What is computed here:
//! - displacements `y^t = x^{t+1} − x^t` and their DCT over **time** (kept `n_in` coefficients);
//! - the Temporal Body Partition: for each part of [`BodyPart::ALL`] its 3 joints' xyz are
//!   concatenated (9 channels; joint-major, then x, y, z) and cut into the `L` overlapping
//!   windows of `kernel` coefficients; a window's features are ordered (tap, channel). The
//!   model's per-part linear map of a window is exactly a `Conv1d(9, D, kernel)` per part;
//! - the vehicle tokens: per vehicle and corner group, the group's mean corner trajectory
//!   (pooling over its corners) in the form of [`VehicleInput`]: the paper's DCT of its
//!   displacements cut into the same `L` windows of `kernel` coefficients, or its position
//!   relative to the group's mean pedestrian root over each TRPE window (features (row, xyz));
//! - vehicle-center tokens (variant `vehicle-center`): the same for the box center (mean of the
//!   8 corners);
//! - with [`InputFrame::Facing`], all of it after turning the sample so that its pedestrians
//!   face +x (the rotation back is kept for the model's output), and with
//!   `ModelConfig::standardize` every channel divided by its training-set RMS
//!   ([`crate::inputs::InputScale`]);
//! - temporal + identity encodings per token (see [`crate::encoding`]);
//! - the TRPE bucket indices per (query token, key agent) (see [`crate::trpe`]);
//! - the decoder query input: the last `kernel` displacements of all 15 joints (time domain,
//!   features (tap, joint, xyz)) and the last observed pose.

use burn::prelude::*;
use burn::tensor::TensorData;
use rand::Rng;
use rayon::prelude::*;
use vehpose_data::geometry::NUM_CORNERS;
use vehpose_data::skeleton::{BodyPart, NUM_JOINTS};

use crate::config::ModelConfig;
use crate::dct::dct_matrix;
use crate::encoding::{IdentityRule, assign, identity, temporal};
use crate::inputs::{
    InputFrame, InputScaleFit, VEHICLE_CONTEXT_FEATURES, VehicleInput, facing_yaw,
    moving_facing_yaw, root_track, root_velocity, rotate_z, travel_yaw, vehicle_context,
};
use crate::trpe::{cross_buckets, pair_buckets, query_agent_buckets, window_starts};

const J3: usize = NUM_JOINTS * 3;
const C3: usize = NUM_CORNERS * 3;

/// A raw batch, borrowed.
#[derive(Debug, Clone, Copy)]
pub struct RawBatch<'a> {
    /// Samples B.
    pub batch: usize,
    /// Pedestrians per sample P (≥ 1).
    pub persons: usize,
    /// Vehicles per sample K (≥ 0).
    pub vehicles: usize,
    /// `[B, P, T_in, 15, 3]`.
    pub pedestrians: &'a [f32],
    /// `[B, K, T_in, 8, 3]` (empty when K = 0).
    pub boxes: &'a [f32],
    /// `[B, P, T_out, 15, 3]`, for training and evaluation.
    pub future: Option<&'a [f32]>,
    /// Per sample, an extra turn of a turned input frame (radians; training's
    /// `frame_jitter_deg`); empty for none.
    pub frame_jitter: &'a [f64],
}

/// TRPE gather indices and the key segmentation they broadcast over.
#[derive(Debug, Clone)]
pub struct RelIndex {
    /// `[B, H, Nq, G]`: bucket per (query token, key agent), repeated over heads.
    pub index: Tensor<4, Int>,
    /// Key segments `(agents, tokens per agent)`, in key order; Σ agents = G.
    pub segments: Vec<(usize, usize)>,
}

/// A prepared batch (all tensors on one device, none requiring gradients).
#[derive(Debug, Clone)]
pub struct Batch {
    /// B.
    pub batch: usize,
    /// P.
    pub persons: usize,
    /// K as seen by the network (0 for `tbiformer`).
    pub vehicles: usize,
    /// `[B·P, 5, L, 9·kernel]` body-part windows of DCT coefficients.
    pub part_windows: Tensor<4>,
    /// `[B, P·5·L, D]` temporal + identity encodings of the pedestrian tokens.
    pub ped_encoding: Tensor<3>,
    /// `[B, K·L, F]` vehicle-center windows (variant `vehicle-center`, K > 0; `F` features
    /// of [`VehicleInput::features`]).
    pub center_windows: Option<Tensor<3>>,
    /// `[B, K·L, D]` their encodings.
    pub center_encoding: Option<Tensor<3>>,
    /// `[B, K·B_V·L, F]` vehicle group windows (vehicle branch, K > 0).
    pub vehicle_windows: Option<Tensor<3>>,
    /// `[B, K·B_V·L, D]` their encodings.
    pub vehicle_encoding: Option<Tensor<3>>,
    /// `[B, P, K, 15]` vehicle context per (pedestrian, vehicle) pair
    /// (`vehicle_context`, K > 0).
    pub vehicle_context: Option<Tensor<4>>,
    /// Self-attention TRPE (all variants).
    pub self_rel: RelIndex,
    /// PVI-CA TRPE (variant `full`, K > 0).
    pub cross_rel: Option<RelIndex>,
    /// `[B, P, 45·kernel]` last observed displacements (decoder queries).
    pub query_input: Tensor<3>,
    /// `[B, P, D]` identity encodings of the queries.
    pub query_encoding: Tensor<3>,
    /// `[B, P, 45]` last observed pose (sample frame).
    pub last_pose: Tensor<3>,
    /// `[B, 3, 3]` per sample: row vectors of the network's facing frame times this are in
    /// the sample frame (`InputFrame::Facing` and `Travel`; `None` in the sample frame).
    pub frame_rotation: Option<Tensor<3>>,
    /// `[B, P, 45]` each pedestrian's root velocity (m per frame, sample frame) repeated for
    /// every joint: the constant-velocity rollout the forecast starts from
    /// (`model.velocity_prior`; [`crate::inputs::root_velocity`]).
    pub velocity_prior: Option<Tensor<3>>,
    /// `[B, P, T_out, 45]` ground-truth future displacements.
    pub target_displacements: Option<Tensor<4>>,
    /// `[B, P, T_out, 45]` ground-truth future positions.
    pub target_positions: Option<Tensor<4>>,
}

/// Windows of `width` rows of a `[rows, ch]` sequence, the `l`-th starting at row
/// `starts[l]`, each written as `(row, ch)` values.
fn push_windows(seq: &[f64], ch: usize, width: usize, starts: &[usize], out: &mut Vec<f32>) {
    for &s in starts {
        out.extend(seq[s * ch..(s + width) * ch].iter().map(|&v| v as f32));
    }
}

/// DCT over time of the displacements of a `[T_in, ch]` trajectory → `[n_in, ch]`.
fn dct_displacements(x: &[f64], ch: usize, cfg: &ModelConfig) -> Vec<f64> {
    let t = cfg.t_disp();
    let disp: Vec<f64> = (0..t * ch).map(|i| x[i + ch] - x[i]).collect();
    let m = dct_matrix(t, cfg.n_in());
    let mut out = vec![0.0; cfg.n_in() * ch];
    let mut col = vec![0.0; cfg.n_in()];
    for c in 0..ch {
        m.apply_strided(&disp[c..], ch, &mut col);
        for (k, v) in col.iter().enumerate() {
            out[k * ch + c] = *v;
        }
    }
    out
}

fn add_code(dst: &mut [f32], a: &[f32], b: Option<&[f32]>) {
    for (i, d) in dst.iter_mut().enumerate() {
        *d = a[i] + b.map_or(0.0, |b| b[i]);
    }
}

/// The unscaled inputs of one sample in the network's frame ([`crate::inputs`]): what
/// [`Batch::prepare`] windows and [`InputScaleFit`] measures.
struct SampleInputs {
    /// Per pedestrian: displacement DCT coefficients `[n_in, 45]`.
    coef: Vec<Vec<f64>>,
    /// Per pedestrian: the last `kernel` displacements `[kernel, 45]` (decoder queries).
    query: Vec<Vec<f64>>,
    /// Per pedestrian: the root trajectory.
    roots: Vec<Vec<[f64; 3]>>,
    /// Per vehicle: the box center trajectory (mean of the 8 corners).
    centers: Vec<Vec<[f64; 3]>>,
    /// Per vehicle and corner group: feature rows `[rows, 3]` (`n_in` coefficients, or
    /// `T_in` frames of relative positions).
    groups: Vec<Vec<Vec<f64>>>,
    /// Per vehicle: the same rows for its center (variant `vehicle-center`).
    center_rows: Vec<Vec<f64>>,
    /// Per pedestrian and vehicle: the vehicle context (`vehicle_context`).
    context: Vec<Vec<[f64; VEHICLE_CONTEXT_FEATURES]>>,
}

impl SampleInputs {
    /// Sample `s` of `raw` for `cfg`, turned by `-yaw` about z (the facing frame; 0 for the
    /// sample frame). Vehicle features are computed for `k_n` vehicles, of the groups when
    /// `branch`, of the centers when `centers`.
    fn compute(
        cfg: &ModelConfig,
        raw: &RawBatch<'_>,
        s: usize,
        yaw: f64,
        k_n: usize,
        branch: bool,
        centers: bool,
    ) -> Self {
        let (p_n, t_in, kernel) = (raw.persons, cfg.t_in, cfg.kernel);
        let turned = |src: &[f32]| -> Vec<f64> {
            let mut v: Vec<f64> = src.iter().map(|&x| f64::from(x)).collect();
            if yaw != 0.0 {
                rotate_z(&mut v, -yaw);
            }
            v
        };
        let mut out = SampleInputs {
            coef: Vec::with_capacity(p_n),
            query: Vec::with_capacity(p_n),
            roots: Vec::with_capacity(p_n),
            centers: Vec::with_capacity(k_n),
            groups: Vec::with_capacity(k_n),
            center_rows: Vec::with_capacity(k_n),
            context: vec![Vec::new(); if cfg.vehicle_context { p_n } else { 0 }],
        };
        for p in 0..p_n {
            let base = (s * p_n + p) * t_in * J3;
            let x = turned(&raw.pedestrians[base..base + t_in * J3]);
            out.roots.push(root_track(&x, t_in));
            out.coef.push(dct_displacements(&x, J3, cfg));
            let t = cfg.t_disp();
            out.query.push(
                (t - kernel..t)
                    .flat_map(|tt| (0..J3).map(move |c| (tt, c)))
                    .map(|(tt, c)| x[(tt + 1) * J3 + c] - x[tt * J3 + c])
                    .collect(),
            );
        }
        // The group's mean root per frame: the reference of the relative vehicle features.
        let mean_root: Vec<[f64; 3]> = (0..t_in)
            .map(|t| {
                let mut m = [0.0; 3];
                for r in &out.roots {
                    for a in 0..3 {
                        m[a] += r[t][a] / p_n as f64;
                    }
                }
                m
            })
            .collect();
        // Rows of a `[T_in, 3]` trajectory of corner means in the configured form.
        let rows = |traj: &[f64]| -> Vec<f64> {
            match cfg.vehicle_input {
                VehicleInput::Paper => dct_displacements(traj, 3, cfg),
                VehicleInput::Relative => (0..t_in * 3)
                    .map(|i| traj[i] - mean_root[i / 3][i % 3])
                    .collect(),
                VehicleInput::Approach => approach_rows(traj, &mean_root, 3 * cfg.t_out),
            }
        };
        for k in 0..k_n {
            let base = (s * raw.vehicles + k) * t_in * C3;
            let v = turned(&raw.boxes[base..base + t_in * C3]);
            let mean_of = |corners: &[usize]| -> Vec<f64> {
                (0..t_in * 3)
                    .map(|i| {
                        let (t, a) = (i / 3, i % 3);
                        corners.iter().map(|&c| v[t * C3 + c * 3 + a]).sum::<f64>()
                            / corners.len() as f64
                    })
                    .collect()
            };
            let all: Vec<usize> = (0..NUM_CORNERS).collect();
            let center = mean_of(&all);
            if branch {
                out.groups.push(
                    cfg.grouping
                        .groups()
                        .iter()
                        .map(|g| rows(&mean_of(g)))
                        .collect(),
                );
            }
            if centers {
                out.center_rows.push(rows(&center));
            }
            if cfg.vehicle_context {
                let frames: Vec<[[f64; 3]; NUM_CORNERS]> = (0..t_in)
                    .map(|t| {
                        std::array::from_fn(|c| std::array::from_fn(|a| v[t * C3 + c * 3 + a]))
                    })
                    .collect();
                for (p, ctx) in out.context.iter_mut().enumerate() {
                    ctx.push(vehicle_context(&out.roots[p], &frames, cfg.t_out));
                }
            }
            out.centers
                .push(center.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect());
        }
        out
    }
}

/// The approach features ([`VehicleInput::Approach`]) of a `[T_in, 3]` trajectory against
/// the group's mean root `reference`: per frame the relative position (3), the relative
/// velocity per frame (3; the first frame takes the second's), and horizontally, at
/// constant velocities, the time of closest approach in frames (clamped to
/// `0..=horizon`), the distance then, and the closing speed (m per frame).
fn approach_rows(traj: &[f64], reference: &[[f64; 3]], horizon: usize) -> Vec<f64> {
    let t_in = reference.len();
    let rel = |t: usize| -> [f64; 3] { std::array::from_fn(|a| traj[t * 3 + a] - reference[t][a]) };
    let mut out = Vec::with_capacity(t_in * 9);
    for t in 0..t_in {
        let d = rel(t);
        let (a, b) = if t == 0 {
            (0, 1.min(t_in - 1))
        } else {
            (t - 1, t)
        };
        let (da, db) = (rel(a), rel(b));
        let w: [f64; 3] = std::array::from_fn(|k| db[k] - da[k]);
        let dw = d[0] * w[0] + d[1] * w[1];
        let ww = w[0] * w[0] + w[1] * w[1];
        let tca = if ww > 1e-12 {
            (-dw / ww).clamp(0.0, horizon as f64)
        } else {
            0.0
        };
        let dca = (d[0] + w[0] * tca).hypot(d[1] + w[1] * tca);
        let dist = d[0].hypot(d[1]);
        let closing = if dist > 1e-9 { -dw / dist } else { 0.0 };
        out.extend(d);
        out.extend(w);
        out.extend([tca, dca, closing]);
    }
    out
}

/// Whether `cfg`'s network sees the vehicles (and how): `(K seen, vehicle branch, centers)`.
fn vehicle_use(cfg: &ModelConfig, vehicles: usize) -> (usize, bool, bool) {
    let caps = cfg.variant.capabilities();
    let k_n = if caps.sees_vehicles { vehicles } else { 0 };
    (
        k_n,
        caps.vehicle_branch && k_n > 0,
        caps.vehicle_centers_as_parts && k_n > 0,
    )
}

/// The frame yaw of sample `s` of `raw` under `cfg` (0 in the sample frame).
fn sample_yaw(cfg: &ModelConfig, raw: &RawBatch<'_>, s: usize) -> f64 {
    let per = raw.persons * cfg.t_in * J3;
    let poses = &raw.pedestrians[s * per..(s + 1) * per];
    let jitter = raw.frame_jitter.get(s).copied().unwrap_or(0.0);
    match cfg.frame {
        InputFrame::Sample => 0.0,
        InputFrame::Facing => facing_yaw(poses, raw.persons, cfg.t_in, cfg.skeleton) + jitter,
        InputFrame::Travel => travel_yaw(poses, raw.persons, cfg.t_in) + jitter,
        InputFrame::FacingMoving => {
            moving_facing_yaw(poses, raw.persons, cfg.t_in, cfg.skeleton) + jitter
        }
    }
}

fn check_shapes(cfg: &ModelConfig, raw: &RawBatch<'_>) {
    assert!(raw.persons >= 1, "a sample needs at least one pedestrian");
    assert_eq!(
        raw.pedestrians.len(),
        raw.batch * raw.persons * cfg.t_in * J3,
        "pedestrians must be [B, P, T_in, 15, 3]"
    );
    assert_eq!(
        raw.boxes.len(),
        raw.batch * raw.vehicles * cfg.t_in * C3,
        "vehicles must be [B, K, T_in, 8, 3]"
    );
    if let Some(f) = raw.future {
        assert_eq!(
            f.len(),
            raw.batch * raw.persons * cfg.t_out * J3,
            "future must be [B, P, T_out, 15, 3]"
        );
    }
}

/// Accumulates the per-channel sums of squares of `raw`'s inputs under `cfg` (its
/// standardisation switched off) into `fit`.
pub fn accumulate_scale(cfg: &ModelConfig, raw: &RawBatch<'_>, fit: &mut InputScaleFit) {
    check_shapes(cfg, raw);
    let (k_n, branch, centers) = vehicle_use(cfg, raw.vehicles);
    for s in 0..raw.batch {
        let inputs =
            SampleInputs::compute(cfg, raw, s, sample_yaw(cfg, raw, s), k_n, branch, centers);
        for (coef, query) in inputs.coef.iter().zip(&inputs.query) {
            fit.add_pedestrian(coef);
            fit.add_query(query);
        }
        for rows in inputs.groups.iter().flatten().chain(&inputs.center_rows) {
            fit.add_vehicle(rows);
        }
    }
}

/// The sizes and constants of one batch's preparation, derived once from the configuration
/// and the raw batch's shape.
struct Layout<'c> {
    cfg: &'c ModelConfig,
    b_n: usize,
    p_n: usize,
    k_n: usize,
    /// The vehicle branch and the vehicle-center tokens are in use (see [`vehicle_use`]).
    branch: bool,
    centers: bool,
    with_context: bool,
    l_n: usize,
    d: usize,
    h: usize,
    g_n: usize,
    /// Pedestrian tokens per sample: `P · 5 · L`.
    n_tok: usize,
    /// Vehicle features per token.
    vf: usize,
    scale: Option<&'c crate::inputs::InputScale>,
    /// TRPE window starts (frames).
    starts: Vec<usize>,
    /// Vehicle feature windows: `kernel` coefficients from coefficient `l` (paper), or the
    /// `kernel + 1` frames of TRPE window `l` (relative).
    veh_starts: Vec<usize>,
    veh_width: usize,
    veh_ch: usize,
    coef_starts: Vec<usize>,
    /// Temporal position encodings, one per sub-sequence.
    tpe: Vec<Vec<f32>>,
}

impl<'c> Layout<'c> {
    fn new(cfg: &'c ModelConfig, raw: &RawBatch<'_>) -> Self {
        let (k_n, branch, centers) = vehicle_use(cfg, raw.vehicles);
        let (kernel, l_n, d) = (cfg.kernel, cfg.tokens_per_part(), cfg.d_model);
        let starts = window_starts(cfg.t_in, kernel, l_n);
        let veh_starts: Vec<usize> = match cfg.vehicle_input {
            VehicleInput::Paper => (0..l_n).collect(),
            VehicleInput::Relative | VehicleInput::Approach => starts.clone(),
        };
        Layout {
            cfg,
            b_n: raw.batch,
            p_n: raw.persons,
            k_n,
            branch,
            centers,
            with_context: cfg.vehicle_context && k_n > 0,
            l_n,
            d,
            h: cfg.heads,
            g_n: cfg.grouping.groups().len(),
            n_tok: raw.persons * 5 * l_n,
            vf: cfg.vehicle_input.features(kernel),
            scale: cfg.input_scale.as_ref().filter(|_| cfg.standardize),
            starts,
            veh_starts,
            veh_width: cfg.vehicle_input.window_rows(kernel),
            veh_ch: cfg.vehicle_input.channels(),
            coef_starts: (0..l_n).collect(),
            tpe: (0..l_n).map(|l| temporal(l, d)).collect(),
        }
    }

    /// The identity code of agent `id` (zeros without identity encoding).
    fn identity_code(&self, id: usize) -> Vec<f32> {
        if self.cfg.identity_encoding {
            identity(id, self.d)
        } else {
            vec![0.0f32; self.d]
        }
    }

    /// Vehicle feature rows, scaled in place by their channels' scales.
    fn scale_vehicle_rows(&self, rows: &mut [f64]) {
        if let Some(sc) = self.scale {
            for (r, row) in rows.chunks_exact_mut(self.veh_ch).enumerate() {
                for (c, v) in row.iter_mut().enumerate() {
                    let (k, a) = self.cfg.vehicle_input.scale_slot(r, c);
                    *v *= sc.vehicle_factor(k, a);
                }
            }
        }
    }

    /// Scales vehicle feature rows and appends their token windows to `out`.
    fn push_vehicle_rows(&self, rows: &mut [f64], out: &mut Vec<f32>) {
        self.scale_vehicle_rows(rows);
        push_windows(rows, self.veh_ch, self.veh_width, &self.veh_starts, out);
    }

    /// Self-attention queries per sample: pedestrian tokens (+ `K · L` center tokens).
    fn self_queries(&self) -> usize {
        self.n_tok + if self.centers { self.k_n * self.l_n } else { 0 }
    }

    /// Agents of the self-attention's TRPE: pedestrians (+ vehicle centers).
    fn self_agents(&self) -> usize {
        self.p_n + if self.centers { self.k_n } else { 0 }
    }
}

/// The flat buffers a batch is built from, filled sample by sample.
struct BatchBuffers {
    part_windows: Vec<f32>,
    ped_enc: Vec<f32>,
    query_input: Vec<f32>,
    query_enc: Vec<f32>,
    last_pose: Vec<f32>,
    center_windows: Vec<f32>,
    center_enc: Vec<f32>,
    veh_windows: Vec<f32>,
    veh_enc: Vec<f32>,
    self_idx: Vec<i64>,
    cross_idx: Vec<i64>,
    context: Vec<f32>,
    tgt_disp: Vec<f32>,
    tgt_pos: Vec<f32>,
    rotation: Vec<f32>,
    velocity: Vec<f32>,
}

impl BatchBuffers {
    fn new(lay: &Layout) -> Self {
        let (b_n, p_n, k_n, d) = (lay.b_n, lay.p_n, lay.k_n, lay.d);
        let kernel = lay.cfg.kernel;
        let veh_tokens = b_n * k_n * lay.g_n * lay.l_n;
        BatchBuffers {
            part_windows: Vec::with_capacity(b_n * lay.n_tok * 9 * kernel),
            ped_enc: vec![0f32; b_n * lay.n_tok * d],
            query_input: Vec::with_capacity(b_n * p_n * J3 * kernel),
            query_enc: vec![0f32; b_n * p_n * d],
            last_pose: Vec::with_capacity(b_n * p_n * J3),
            center_windows: Vec::new(),
            center_enc: vec![
                0f32;
                if lay.centers {
                    b_n * k_n * lay.l_n * d
                } else {
                    0
                }
            ],
            veh_windows: Vec::with_capacity(if lay.branch { veh_tokens * lay.vf } else { 0 }),
            veh_enc: vec![0f32; if lay.branch { veh_tokens * d } else { 0 }],
            self_idx: Vec::with_capacity(b_n * lay.h * lay.self_queries() * lay.self_agents()),
            cross_idx: Vec::new(),
            context: Vec::with_capacity(if lay.with_context {
                b_n * p_n * k_n * VEHICLE_CONTEXT_FEATURES
            } else {
                0
            }),
            tgt_disp: Vec::new(),
            tgt_pos: Vec::new(),
            rotation: Vec::with_capacity(if lay.cfg.frame.turns() { b_n * 9 } else { 0 }),
            velocity: Vec::with_capacity(if lay.cfg.velocity_prior {
                b_n * p_n * J3
            } else {
                0
            }),
        }
    }

    /// Sample `s`'s pedestrians: their body-part windows of DCT coefficients (TBPM), token
    /// encodings, decoder queries, last poses and (with a future) targets.
    fn push_pedestrians(
        &mut self,
        lay: &Layout,
        raw: &RawBatch<'_>,
        s: usize,
        inputs: &mut SampleInputs,
        ped_ids: &[usize],
    ) {
        let cfg = lay.cfg;
        let (p_n, l_n, d, kernel) = (lay.p_n, lay.l_n, lay.d, cfg.kernel);
        let (t_in, t_out) = (cfg.t_in, cfg.t_out);
        for (p, &ped_id) in ped_ids.iter().enumerate().take(p_n) {
            let coef = &mut inputs.coef[p]; // [n_in, 45]
            let query = &mut inputs.query[p]; // [kernel, 45]
            if let Some(sc) = lay.scale {
                for (i, v) in coef.iter_mut().enumerate() {
                    *v *= sc.pedestrian_factor(i / J3, i % 3);
                }
                for (i, v) in query.iter_mut().enumerate() {
                    *v *= sc.query_factor(i % 3);
                }
            }
            for part in BodyPart::ALL {
                let js = cfg.skeleton.part_joints(part);
                let seq: Vec<f64> = (0..cfg.n_in())
                    .flat_map(|k| js.iter().flat_map(move |&j| (0..3).map(move |c| (k, j, c))))
                    .map(|(k, j, c)| coef[k * J3 + j * 3 + c])
                    .collect();
                push_windows(&seq, 9, kernel, &lay.coef_starts, &mut self.part_windows);
            }
            let code = lay.identity_code(ped_id);
            for part in 0..5 {
                for (l, tp) in lay.tpe.iter().enumerate() {
                    let tok = (s * p_n + p) * 5 * l_n + part * l_n + l;
                    add_code(&mut self.ped_enc[tok * d..(tok + 1) * d], tp, Some(&code));
                }
            }
            self.query_enc[(s * p_n + p) * d..(s * p_n + p + 1) * d].copy_from_slice(&code);
            self.query_input.extend(query.iter().map(|&v| v as f32));
            // The last pose and the targets stay in the sample frame.
            let base = (s * p_n + p) * t_in * J3;
            let last = &raw.pedestrians[base + (t_in - 1) * J3..base + t_in * J3];
            self.last_pose.extend_from_slice(last);
            if cfg.velocity_prior {
                let v = root_velocity(&raw.pedestrians[base..base + t_in * J3], t_in);
                for _ in 0..NUM_JOINTS {
                    self.velocity.extend(v.map(|x| x as f32));
                }
            }
            if let Some(f) = raw.future {
                let fb = (s * p_n + p) * t_out * J3;
                let fut = &f[fb..fb + t_out * J3];
                for tt in 0..t_out {
                    for c in 0..J3 {
                        let prev = if tt == 0 {
                            last[c] as f64
                        } else {
                            fut[(tt - 1) * J3 + c] as f64
                        };
                        self.tgt_disp.push((fut[tt * J3 + c] as f64 - prev) as f32);
                        self.tgt_pos.push(fut[tt * J3 + c]);
                    }
                }
            }
        }
    }

    /// Sample `s`'s vehicles: the vehicle encoder's group windows and token encodings, the
    /// vehicle-center tokens, and the vehicle context of each decoder query.
    fn push_vehicles(
        &mut self,
        lay: &Layout,
        s: usize,
        inputs: &mut SampleInputs,
        veh_ids: &[usize],
    ) {
        let (k_n, g_n, l_n, d) = (lay.k_n, lay.g_n, lay.l_n, lay.d);
        for (k, &veh_id) in veh_ids.iter().enumerate().take(k_n) {
            if lay.branch {
                for rows in inputs.groups[k].iter_mut() {
                    lay.push_vehicle_rows(rows, &mut self.veh_windows);
                }
                let code = lay.identity_code(veh_id);
                for g in 0..g_n {
                    for (l, tp) in lay.tpe.iter().enumerate() {
                        let tok = ((s * k_n + k) * g_n + g) * l_n + l;
                        add_code(&mut self.veh_enc[tok * d..(tok + 1) * d], tp, Some(&code));
                    }
                }
            }
            if lay.centers {
                lay.push_vehicle_rows(&mut inputs.center_rows[k], &mut self.center_windows);
                let code = lay.identity_code(veh_id);
                for (l, tp) in lay.tpe.iter().enumerate() {
                    let tok = (s * k_n + k) * l_n + l;
                    add_code(
                        &mut self.center_enc[tok * d..(tok + 1) * d],
                        tp,
                        Some(&code),
                    );
                }
            }
        }
        if lay.with_context {
            for ctx in &inputs.context {
                self.context.extend(ctx.iter().flatten().map(|&v| v as f32));
            }
        }
    }

    /// A sample's TRPE bucket rows (from [`sample_trpe`]), once per head.
    fn push_trpe(&mut self, lay: &Layout, rows: &SampleTrpe) {
        for _ in 0..lay.h {
            self.self_idx
                .extend(rows.self_rows.iter().map(|&v| v as i64));
        }
        if let Some(cross) = &rows.cross_rows {
            for _ in 0..lay.h {
                self.cross_idx.extend(cross.iter().map(|&v| v as i64));
            }
        }
    }

    /// The filled buffers as the batch's tensors on `device`.
    fn into_batch(self, lay: &Layout, with_future: bool, device: &Device) -> Batch {
        let cfg = lay.cfg;
        let (b_n, p_n, k_n, g_n, l_n, d) = (lay.b_n, lay.p_n, lay.k_n, lay.g_n, lay.l_n, lay.d);
        let (h, n_tok, vf, kernel, t_out) = (lay.h, lay.n_tok, lay.vf, cfg.kernel, cfg.t_out);
        let f = |v: Vec<f32>, shape: Vec<usize>| {
            Tensor::<3>::from_data(TensorData::new(v, shape), device)
        };
        let mut segments = vec![(p_n, 5 * l_n)];
        if lay.centers {
            segments.push((k_n, l_n));
        }
        let self_rel = RelIndex {
            index: Tensor::<4, Int>::from_data(
                TensorData::new(
                    self.self_idx,
                    [b_n, h, lay.self_queries(), lay.self_agents()],
                ),
                device,
            ),
            segments,
        };
        let cross_rel = (!self.cross_idx.is_empty()).then(|| RelIndex {
            index: Tensor::<4, Int>::from_data(
                TensorData::new(self.cross_idx, [b_n, h, n_tok, k_n]),
                device,
            ),
            segments: vec![(k_n, g_n * l_n)],
        });
        let t4 =
            |v: Vec<f32>| Tensor::<4>::from_data(TensorData::new(v, [b_n, p_n, t_out, J3]), device);
        let (centers, branch) = (lay.centers, lay.branch);
        let (center_windows, center_enc) = (self.center_windows, self.center_enc);
        let (veh_windows, veh_enc, context) = (self.veh_windows, self.veh_enc, self.context);
        let (tgt_disp, tgt_pos) = (self.tgt_disp, self.tgt_pos);
        Batch {
            batch: b_n,
            persons: p_n,
            vehicles: k_n,
            part_windows: Tensor::<4>::from_data(
                TensorData::new(self.part_windows, [b_n * p_n, 5, l_n, 9 * kernel]),
                device,
            ),
            ped_encoding: f(self.ped_enc, vec![b_n, n_tok, d]),
            center_windows: centers.then(|| f(center_windows, vec![b_n, k_n * l_n, vf])),
            center_encoding: centers.then(|| f(center_enc, vec![b_n, k_n * l_n, d])),
            vehicle_windows: branch.then(|| f(veh_windows, vec![b_n, k_n * g_n * l_n, vf])),
            vehicle_encoding: branch.then(|| f(veh_enc, vec![b_n, k_n * g_n * l_n, d])),
            vehicle_context: lay.with_context.then(|| {
                Tensor::<4>::from_data(
                    TensorData::new(context, [b_n, p_n, k_n, VEHICLE_CONTEXT_FEATURES]),
                    device,
                )
            }),
            self_rel,
            cross_rel,
            query_input: f(self.query_input, vec![b_n, p_n, J3 * kernel]),
            query_encoding: f(self.query_enc, vec![b_n, p_n, d]),
            last_pose: f(self.last_pose, vec![b_n, p_n, J3]),
            frame_rotation: cfg.frame.turns().then(|| f(self.rotation, vec![b_n, 3, 3])),
            velocity_prior: cfg
                .velocity_prior
                .then(|| f(self.velocity, vec![b_n, p_n, J3])),
            target_displacements: with_future.then(|| t4(tgt_disp)),
            target_positions: with_future.then(|| t4(tgt_pos)),
        }
    }
}

/// One sample's TRPE bucket rows per (query token, key agent): the self-attention's and,
/// with PVI-CA's TRPE, the cross-attention's.
struct SampleTrpe {
    self_rows: Vec<u8>,
    cross_rows: Option<Vec<u8>>,
}

/// Sample `inputs`' TRPE bucket indices (paper Eq. 3–5, 7): the self-attention's between
/// pedestrians (+ vehicle centers), and PVI-CA's between pedestrians and vehicles. A pure
/// function of the sample, so the batch's samples are computed in parallel.
fn sample_trpe(lay: &Layout, inputs: &SampleInputs) -> SampleTrpe {
    let cfg = lay.cfg;
    let (p_n, k_n, l_n) = (lay.p_n, lay.k_n, lay.l_n);
    let mut agents = inputs.roots.clone();
    let mut qparts = vec![5usize; p_n];
    if lay.centers {
        agents.extend(inputs.centers.iter().cloned());
        qparts.extend(std::iter::repeat_n(1, k_n));
    }
    let pb = pair_buckets(&agents, &lay.starts, cfg.kernel, &cfg.trpe);
    let self_rows = query_agent_buckets(&pb, &qparts, agents.len(), l_n);
    let cross_rows = (cfg.variant.capabilities().pvi_ca_trpe && k_n > 0).then(|| {
        let cb = cross_buckets(
            &inputs.roots,
            &inputs.centers,
            &lay.starts,
            cfg.kernel,
            &cfg.trpe,
        );
        query_agent_buckets(&cb, &vec![5; p_n], k_n, l_n)
    });
    SampleTrpe {
        self_rows,
        cross_rows,
    }
}

impl Batch {
    /// Prepares a raw batch for `cfg`'s network on `device`: per sample, the identities
    /// (`rule`), the input frame, the pedestrians' and vehicles' inputs and the TRPE buckets.
    pub fn prepare<R: Rng>(
        cfg: &ModelConfig,
        raw: &RawBatch<'_>,
        rule: &mut IdentityRule<'_, R>,
        device: &Device,
    ) -> Batch {
        check_shapes(cfg, raw);
        let lay = Layout::new(cfg, raw);
        let mut buf = BatchBuffers::new(&lay);
        // The identities first, in sample order (the only random draws); then each sample's
        // inputs and TRPE buckets, pure functions of the sample, on rayon's threads; then the
        // buffers in sample order. The batch is the same for any number of threads.
        let ids: Vec<_> = (0..lay.b_n)
            .map(|_| assign(rule, lay.p_n, lay.k_n))
            .collect();
        let prepared: Vec<(f64, SampleInputs, SampleTrpe)> = (0..lay.b_n)
            .into_par_iter()
            .map(|s| {
                let yaw = sample_yaw(cfg, raw, s);
                let inputs =
                    SampleInputs::compute(cfg, raw, s, yaw, lay.k_n, lay.branch, lay.centers);
                let trpe = sample_trpe(&lay, &inputs);
                (yaw, inputs, trpe)
            })
            .collect();
        for (s, ((ped_ids, veh_ids), (yaw, mut inputs, trpe))) in
            ids.into_iter().zip(prepared).enumerate()
        {
            if cfg.frame.turns() {
                // Row vectors of the facing frame back to the sample frame: x · R(yaw)ᵀ.
                let (sn, cs) = yaw.sin_cos();
                buf.rotation
                    .extend([cs, sn, 0.0, -sn, cs, 0.0, 0.0, 0.0, 1.0].map(|v| v as f32));
            }
            buf.push_pedestrians(&lay, raw, s, &mut inputs, &ped_ids);
            buf.push_vehicles(&lay, s, &mut inputs, &veh_ids);
            buf.push_trpe(&lay, &trpe);
        }
        buf.into_batch(&lay, raw.future.is_some(), device)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Variant;
    use rand_chacha::ChaCha8Rng;

    /// The parts take their joints from the run's skeleton (for 3DSkelMo the right limbs
    /// come first in storage order, so left arm = joints 12..14).
    #[test]
    fn body_partition_on_a_known_input() {
        for skeleton in vehpose_data::Skeleton::ALL {
            body_partition_of(skeleton);
        }
    }

    fn body_partition_of(skeleton: vehpose_data::Skeleton) {
        // One pedestrian whose only motion is a jump at displacement step t0 = 3 of joint j by
        // (j·3 + c + 1) mm in coordinate c: DCT coefficient k of (j, c) = C[k, t0]·value.
        let cfg = ModelConfig {
            skeleton,
            ..ModelConfig::tiny(Variant::Tbiformer)
        };
        let (t_in, kernel, l_n) = (cfg.t_in, cfg.kernel, cfg.tokens_per_part());
        let t0 = 3;
        let val = |j: usize, c: usize| (j * 3 + c + 1) as f64 * 1e-3;
        let mut x = vec![0f32; t_in * J3];
        for t in 0..t_in {
            for j in 0..NUM_JOINTS {
                for c in 0..3 {
                    x[t * J3 + j * 3 + c] = if t > t0 { val(j, c) as f32 } else { 0.0 };
                }
            }
        }
        let raw = RawBatch {
            batch: 1,
            persons: 1,
            vehicles: 0,
            pedestrians: &x,
            boxes: &[],
            future: None,
            frame_jitter: &[],
        };
        let b =
            Batch::prepare::<ChaCha8Rng>(&cfg, &raw, &mut IdentityRule::Ordered, &Device::flex());
        assert_eq!(b.part_windows.dims(), [1, 5, l_n, 9 * kernel]);
        let w: Vec<f32> = b.part_windows.to_data().try_to_vec::<f32>().unwrap();
        let m = dct_matrix(cfg.t_disp(), cfg.n_in());
        for (a, part) in BodyPart::ALL.iter().enumerate() {
            for l in 0..l_n {
                for tap in 0..kernel {
                    for (mi, &j) in skeleton.part_joints(*part).iter().enumerate() {
                        for c in 0..3 {
                            let got = w[((a * l_n + l) * kernel + tap) * 9 + mi * 3 + c] as f64;
                            let want = m.at(l + tap, t0) * val(j, c);
                            assert!(
                                (got - want).abs() < 1e-6,
                                "{skeleton} part {a} l {l} tap {tap} joint {j} c {c}: {got} vs {want}"
                            );
                        }
                    }
                }
            }
        }
        // Decoder input: the last `kernel` displacements in time order; the jump (at t0) is
        // outside them here, so all zero; the last pose is the final frame.
        let q: Vec<f32> = b.query_input.to_data().try_to_vec::<f32>().unwrap();
        assert!(q.iter().all(|v| *v == 0.0));
        let lp: Vec<f32> = b.last_pose.to_data().try_to_vec::<f32>().unwrap();
        assert_eq!(lp, x[(t_in - 1) * J3..].to_vec());
    }

    #[test]
    fn vehicle_groups_pool_their_corners() {
        let cfg = ModelConfig {
            grouping: vehpose_data::geometry::CornerGrouping::Edges,
            ..ModelConfig::tiny(Variant::Full)
        };
        let (t_in, kernel, l_n) = (cfg.t_in, cfg.kernel, cfg.tokens_per_part());
        // Corner i moves by (i+1)·1 cm per frame along x: displacement constant → only DCT
        // coefficient 0 (= √T · velocity) is non-zero.
        let mut v = vec![0f32; t_in * C3];
        for t in 0..t_in {
            for i in 0..NUM_CORNERS {
                v[t * C3 + i * 3] = (t * (i + 1)) as f32 * 0.01;
            }
        }
        let ped = vec![0f32; t_in * J3];
        let raw = RawBatch {
            batch: 1,
            persons: 1,
            vehicles: 1,
            pedestrians: &ped,
            boxes: &v,
            future: None,
            frame_jitter: &[],
        };
        let b =
            Batch::prepare::<ChaCha8Rng>(&cfg, &raw, &mut IdentityRule::Ordered, &Device::flex());
        let w: Vec<f32> = b
            .vehicle_windows
            .unwrap()
            .to_data()
            .try_to_vec::<f32>()
            .unwrap();
        let g_n = cfg.grouping.count();
        assert_eq!(w.len(), g_n * l_n * kernel * 3);
        let sq = (cfg.t_disp() as f64).sqrt();
        for (g, grp) in cfg.grouping.groups().iter().enumerate() {
            let mean_vel =
                grp.iter().map(|&i| (i + 1) as f64 * 0.01).sum::<f64>() / grp.len() as f64;
            // Window 0, tap 0, x channel.
            let got = w[(g * l_n) * kernel * 3] as f64;
            assert!((got - sq * mean_vel).abs() < 1e-5, "group {g}");
            // Window 1, tap 0 is coefficient 1: zero.
            assert!(w[(g * l_n + 1) * kernel * 3].abs() < 1e-5);
        }
        assert!(b.cross_rel.is_some());
        assert_eq!(b.cross_rel.unwrap().segments, vec![(1, g_n * l_n)]);
    }

    #[test]
    fn approach_features_of_an_oncoming_and_a_standing_vehicle() {
        let reference = vec![[0.0; 3]; 4];
        // Straight at the pedestrian along x, from 10 m at 1 m per frame: closest approach
        // (0 m) in 10 − t frames, closing at 1 m per frame.
        let oncoming: Vec<f64> = (0..4).flat_map(|t| [10.0 - t as f64, 0.0, 0.5]).collect();
        let f = approach_rows(&oncoming, &reference, 30);
        assert_eq!(f.len(), 4 * 9);
        for t in 0..4 {
            let row = &f[t * 9..][..9];
            assert_eq!(&row[..3], &[10.0 - t as f64, 0.0, 0.5]);
            assert_eq!(&row[3..6], &[-1.0, 0.0, 0.0], "frame {t}");
            assert!(
                (row[6] - (10.0 - t as f64)).abs() < 1e-12,
                "tca at {t}: {}",
                row[6]
            );
            assert!(row[7].abs() < 1e-12 && (row[8] - 1.0).abs() < 1e-12);
        }
        // Beyond the horizon the time is clamped and the distance taken there.
        let g = approach_rows(&oncoming, &reference, 5);
        assert_eq!((g[6], g[7]), (5.0, 5.0));
        // A standing vehicle 3 m aside: no approach, the distance now, no closing.
        let standing: Vec<f64> = (0..4).flat_map(|_| [0.0, 3.0, 0.0]).collect();
        let h = approach_rows(&standing, &reference, 30);
        assert_eq!(&h[27..36], &[0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0, 0.0]);
        // Moving away: closest approach now, closing speed negative.
        let away: Vec<f64> = (0..4).flat_map(|t| [2.0 + t as f64, 0.0, 0.0]).collect();
        let a = approach_rows(&away, &reference, 30);
        assert_eq!((a[9 + 6], a[9 + 7], a[9 + 8]), (0.0, 3.0, -1.0));
    }
}
