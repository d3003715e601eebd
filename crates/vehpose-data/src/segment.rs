//! Scene segmentation (paper §2.2, SPEC §4): sliding windows, pedestrian groups found with a
//! KD-tree over mean root positions, the group-radius test R < 18 m (paper Eq. 1), and the
//! selection of the vehicles near a group (mean distance to the nearest group pedestrian ≤ th).
//!
//! The per-window work is done once for all group sizes; each group keeps the mean distance
//! of every vehicle, so counts for any threshold `th` (Figure 3) need no second pass.

use crate::error::{Error, Result};
use crate::samples::{Condition, SampleIndex, SampleWriter, WINDOWS_DIR, WindowData, WindowWriter};
use crate::scene::{Scene, SceneRoots, Split};
use crate::skeleton::Skeleton;
use kiddo::{KdTree, SquaredEuclidean};
use std::collections::{BTreeMap, BTreeSet};

// The protocol, the settings and the report of a segmentation live in their own modules so
// that the sample sets can read them without depending on the segmentation itself.
pub use crate::protocol::{Protocol, SegmentConfig, WindowResampling};
pub use crate::report::{
    CountRow, FIGURE3_THRESHOLDS, REPORT_FILE, SegmentationReport, read_report, table1_csv,
    table1_markdown,
};

/// A pedestrian group in one window with the distances of all vehicles to it.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// First frame of the window in the scene.
    pub start: usize,
    /// Pedestrian track indices, ascending (deduplicated as sets).
    pub pedestrians: Vec<usize>,
    /// R of paper Eq. 1 (0 for a single pedestrian), metres.
    pub radius: f64,
    /// Every vehicle present over the whole window, with its mean distance to the nearest
    /// group pedestrian, nearest first.
    pub vehicles: Vec<(usize, f64)>,
}

impl Group {
    /// Vehicles selected at threshold `th`, nearest first.
    pub fn selected(&self, th: f64) -> impl Iterator<Item = usize> + '_ {
        self.vehicles
            .iter()
            .take_while(move |v| v.1 <= th)
            .map(|v| v.0)
    }

    /// Number of vehicles selected at `th`.
    pub fn selected_count(&self, th: f64) -> usize {
        self.vehicles.iter().take_while(|v| v.1 <= th).count()
    }
}

/// All groups of sizes 1..=max_peds found in a scene, with R below the group radius.
///
/// The scene must already be at the protocol's frame rate (see `resample`). A pedestrian or
/// vehicle counts in a window only when present at every frame of it.
pub fn scene_groups(scene: &Scene, cfg: &SegmentConfig) -> Vec<Group> {
    root_groups(&scene.roots(), cfg)
}

/// `scene_groups` on the root trajectories alone (what `SceneSet::read_scene_roots` reads).
pub fn root_groups(scene: &SceneRoots, cfg: &SegmentConfig) -> Vec<Group> {
    let w = cfg.protocol.scene_window();
    let n = scene.num_frames();
    let mut out = Vec::new();
    if n < w {
        return out;
    }
    let mut roots: Vec<[f64; 3]> = Vec::new(); // [ped][t] flattened, present peds only
    let mut centers: Vec<[f64; 3]> = Vec::new();
    SCRATCH.with_borrow_mut(|scratch| {
        let mut start = 0;
        while start + w <= n {
            let window = start..start + w;
            // Pedestrians present throughout, with their root trajectories.
            roots.clear();
            let mut peds = Vec::new();
            for (p, (_, track)) in scene.pedestrians.iter().enumerate() {
                if track[window.clone()].iter().all(Option::is_some) {
                    peds.push(p);
                    roots.extend(track[window.clone()].iter().map(|x| x.unwrap()));
                }
            }
            centers.clear();
            let mut vehs = Vec::new();
            for (v, track) in scene.vehicles.iter().enumerate() {
                if track.boxes[window.clone()].iter().all(Option::is_some) {
                    vehs.push(v);
                    centers.extend(
                        track.boxes[window.clone()]
                            .iter()
                            .map(|b| b.unwrap().center),
                    );
                }
            }
            if !peds.is_empty() {
                window_groups(
                    start, w, &peds, &roots, &vehs, &centers, cfg, scratch, &mut out,
                );
            }
            start += cfg.stride;
        }
    });
    out
}

/// Distance buffers reused from window to window and scene to scene on each thread (they
/// are large enough that fresh ones would cost page faults every time).
#[derive(Default)]
struct Scratch {
    pair: Vec<f64>,
    to_veh: Vec<f64>,
    nearest: Vec<f64>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

#[allow(clippy::too_many_arguments)]
fn window_groups(
    start: usize,
    w: usize,
    peds: &[usize],
    roots: &[[f64; 3]],
    vehs: &[usize],
    centers: &[[f64; 3]],
    cfg: &SegmentConfig,
    scratch: &mut Scratch,
    out: &mut Vec<Group>,
) {
    let np_all = peds.len();
    let traj = |i: usize| &roots[i * w..(i + 1) * w];
    let means: Vec<[f64; 3]> = (0..np_all).map(|i| mean(traj(i))).collect();
    // Distances computed once per window and shared by every group of it:
    // pedestrian pairs [i][j][t] and vehicle to pedestrian [v][i][t]. Every entry that is
    // read is written here first (the diagonal of `pair` is never read).
    let Scratch {
        pair,
        to_veh,
        nearest,
    } = scratch;
    pair.resize(np_all * np_all * w, 0.0);
    to_veh.resize(vehs.len() * np_all * w, 0.0);
    nearest.resize(w, 0.0);
    for i in 0..np_all {
        for j in i + 1..np_all {
            for t in 0..w {
                let d = dist(traj(i)[t], traj(j)[t]);
                pair[(i * np_all + j) * w + t] = d;
                pair[(j * np_all + i) * w + t] = d;
            }
        }
    }
    for k in 0..vehs.len() {
        let c = &centers[k * w..(k + 1) * w];
        for i in 0..np_all {
            let row = &mut to_veh[(k * np_all + i) * w..(k * np_all + i + 1) * w];
            for ((d, &r), &ct) in row.iter_mut().zip(traj(i)).zip(c) {
                *d = dist(r, ct);
            }
        }
    }
    let mut tree: KdTree<f64, 3> = KdTree::with_capacity(np_all);
    for (i, m) in means.iter().enumerate() {
        tree.add(m, i as u64);
    }
    for np in 1..=cfg.max_peds.min(np_all) {
        let mut seen: BTreeSet<Vec<usize>> = BTreeSet::new();
        for (i, m) in means.iter().enumerate() {
            // The pedestrian itself and its np − 1 nearest neighbours; ties broken by index.
            let mut nn: Vec<(f64, usize)> = tree
                .nearest_n::<SquaredEuclidean>(m, np)
                .into_iter()
                .map(|x| (x.distance, x.item as usize))
                .collect();
            if !nn.iter().any(|&(_, j)| j == i) {
                nn.pop();
                nn.push((0.0, i));
            }
            let mut members: Vec<usize> = nn.into_iter().map(|x| x.1).collect();
            members.sort_unstable();
            if !seen.insert(members.clone()) {
                continue;
            }
            let radius = group_radius(&members, w, |i, j| &pair[(i * np_all + j) * w..][..w]);
            if radius >= cfg.group_radius {
                continue;
            }
            let mut vd: Vec<(usize, f64)> = vehs
                .iter()
                .enumerate()
                .map(|(k, &v)| {
                    // Per frame, the distance to the nearest member; then the mean.
                    let row = |i: usize| &to_veh[(k * np_all + i) * w..][..w];
                    nearest.copy_from_slice(row(members[0]));
                    for &p in &members[1..] {
                        for (n, &d) in nearest.iter_mut().zip(row(p)) {
                            *n = n.min(d);
                        }
                    }
                    (v, nearest.iter().sum::<f64>() / w as f64)
                })
                .collect();
            vd.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
            out.push(Group {
                start,
                pedestrians: members.iter().map(|&i| peds[i]).collect(),
                radius,
                vehicles: vd,
            });
        }
    }
}

/// R = min over t of the max pairwise root distance (paper Eq. 1); 0 for one pedestrian.
/// `pair(i, j)` gives the distances of members i and j over the window's frames.
fn group_radius<'a>(members: &[usize], w: usize, pair: impl Fn(usize, usize) -> &'a [f64]) -> f64 {
    if members.len() < 2 {
        return 0.0;
    }
    let mut widest = vec![0.0f64; w];
    for (a, &i) in members.iter().enumerate() {
        for &j in &members[a + 1..] {
            for (m, &d) in widest.iter_mut().zip(pair(i, j)) {
                *m = m.max(d);
            }
        }
    }
    widest.into_iter().fold(f64::INFINITY, f64::min)
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    crate::geometry::dist3(a, b)
}

fn mean(xs: &[[f64; 3]]) -> [f64; 3] {
    let mut m = [0.0; 3];
    for x in xs {
        for k in 0..3 {
            m[k] += x[k];
        }
    }
    m.map(|v| v / xs.len() as f64)
}

/// One normalised sample of condition (N_p, K): the group's poses and the K nearest
/// selected vehicles' corners over the window, translated so that the group's mean root at
/// the last observed frame is the origin (SPEC §4); vehicles move by the same offset.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub scene_id: String,
    /// First frame of the window in the (resampled) scene.
    pub start: usize,
    /// Pedestrian ids, in group order.
    pub pedestrians: Vec<String>,
    /// Vehicle ids, nearest first.
    pub vehicles: Vec<String>,
    /// `[N_p][T][15][3]` flattened, metres, normalised.
    pub poses: Vec<f32>,
    /// `[K][T][8][3]` flattened box corners (Waymo order), normalised.
    pub corners: Vec<f32>,
    /// The translation that was subtracted (world frame), to map predictions back.
    pub offset: [f64; 3],
}

/// Builds the normalised sample of `group` with its `k` nearest vehicles selected at `th`.
/// Returns `None` when fewer than `k` vehicles are selected.
pub fn build_sample(
    scene: &Scene,
    group: &Group,
    k: usize,
    th: f64,
    protocol: &Protocol,
) -> Option<Sample> {
    let selected: Vec<usize> = group.selected(th).take(k).collect();
    if selected.len() < k {
        return None;
    }
    let (frames_of, at) =
        window_frames(scene, group.start, protocol, &group.pedestrians, &selected);
    let (scene, pedestrians, vehicles) = match &frames_of {
        Some(w) => (w, (0..group.pedestrians.len()).collect(), (0..k).collect()),
        None => (scene, group.pedestrians.clone(), selected),
    };
    let w = protocol.window();
    let frames = at..at + w;
    let last_obs = at + protocol.t_in - 1;
    let offset = scene.mean_root(&pedestrians, last_obs);
    let mut poses = Vec::with_capacity(pedestrians.len() * w * crate::skeleton::POSE_VALUES);
    for &p in &pedestrians {
        for f in frames.clone() {
            let pose = scene.pedestrians[p].poses[f].expect("present in window");
            for j in pose {
                for a in 0..3 {
                    poses.push((j[a] - offset[a]) as f32);
                }
            }
        }
    }
    let mut corners = Vec::with_capacity(k * w * 24);
    for &v in &vehicles {
        for f in frames.clone() {
            let b = scene.vehicles[v].boxes[f].expect("present in window");
            for c in b.corners() {
                for a in 0..3 {
                    corners.push((c[a] - offset[a]) as f32);
                }
            }
        }
    }
    Some(Sample {
        scene_id: scene.id.clone(),
        start: group.start,
        pedestrians: scene.pedestrian_ids(&pedestrians),
        vehicles: scene.vehicle_ids(&vehicles),
        poses,
        corners,
        offset,
    })
}

/// The frames a window starting at scene frame `start` is read from, for protocols that do
/// not read the scene's own: for [`WindowResampling::Cubic`] the window of `peds` and
/// `vehs` cubic-interpolated (tracks in that order, frames from 0), with the frame it starts
/// at; `None` and `start` for protocols on the scene's grid.
fn window_frames(
    scene: &Scene,
    start: usize,
    protocol: &Protocol,
    peds: &[usize],
    vehs: &[usize],
) -> (Option<Scene>, usize) {
    match protocol.resampling {
        WindowResampling::Scene => (None, start),
        WindowResampling::Cubic { source_frames, .. } => (
            Some(crate::resample::cubic_window(
                scene,
                start,
                source_frames,
                protocol.window(),
                peds,
                vehs,
            )),
            0,
        ),
    }
}

/// A sample as a reference into its window (see `samples`): pedestrians and vehicles by
/// position in the window's stored agents.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleRef {
    pub condition: crate::samples::Condition,
    pub pedestrians: Vec<u32>,
    pub vehicles: Vec<u32>,
    /// The normalising translation, as in `build_sample`.
    pub offset: [f64; 3],
}

/// The windows of `scene` that hold samples at threshold `th`, each with the agents its
/// samples use (stored once) and the samples of every condition (N_p, K ≤ `max_vehicles`)
/// as references into it. The same samples as `build_sample` on every group and K.
pub fn window_samples(
    scene: &Scene,
    groups: &[Group],
    th: f64,
    max_vehicles: usize,
    protocol: &Protocol,
) -> Vec<(crate::samples::WindowData, Vec<SampleRef>)> {
    let mut out = Vec::new();
    let last_obs = protocol.t_in - 1;
    for window in groups.chunk_by(|a, b| a.start == b.start) {
        let start = window[0].start;
        let mut peds: Vec<usize> = window
            .iter()
            .flat_map(|g| g.pedestrians.iter().copied())
            .collect();
        peds.sort_unstable();
        peds.dedup();
        let mut vehs: Vec<usize> = window
            .iter()
            .flat_map(|g| g.selected(th).take(max_vehicles))
            .collect();
        vehs.sort_unstable();
        vehs.dedup();
        let local =
            |all: &[usize], x: usize| all.binary_search(&x).expect("agent of the window") as u32;
        // Cubic protocols read an interpolated copy whose tracks are `peds` and `vehs`.
        let (frames_of, at) = window_frames(scene, start, protocol, &peds, &vehs);
        let (src, src_peds, src_vehs): (&Scene, Vec<usize>, Vec<usize>) = match &frames_of {
            Some(w) => (w, (0..peds.len()).collect(), (0..vehs.len()).collect()),
            None => (scene, peds.clone(), vehs.clone()),
        };
        let mut refs = Vec::new();
        for g in window {
            let members: Vec<usize> = g
                .pedestrians
                .iter()
                .map(|&p| src_peds[local(&peds, p) as usize])
                .collect();
            let offset = src.mean_root(&members, at + last_obs);
            let pedestrians: Vec<u32> = g.pedestrians.iter().map(|&p| local(&peds, p)).collect();
            let selected: Vec<u32> = g
                .selected(th)
                .take(max_vehicles)
                .map(|v| local(&vehs, v))
                .collect();
            for k in 0..=selected.len() {
                refs.push(SampleRef {
                    condition: Condition {
                        np: g.pedestrians.len(),
                        k,
                    },
                    pedestrians: pedestrians.clone(),
                    vehicles: selected[..k].to_vec(),
                    offset,
                });
            }
        }
        let mut data = WindowData::from_scene(src, at, protocol.window(), &src_peds, &src_vehs);
        if frames_of.is_none() {
            data.effects =
                WindowData::scene_effects(scene, &peds, start + last_obs, protocol.t_out);
        }
        data.start = start;
        out.push((data, refs));
    }
    out
}

/// Assigns every scene id to a split, by scene (never by window), with a seeded shuffle:
/// the first `fractions[0]` of the shuffled ids go to train, the next `fractions[1]` to
/// validation, the rest to test. The same ids and seed always give the same assignment,
/// whatever their input order.
pub fn assign_splits(
    ids: &[String],
    seed: u64,
    fractions: [f64; 2],
) -> std::collections::BTreeMap<String, crate::scene::Split> {
    use rand::SeedableRng;
    use rand::seq::SliceRandom;
    let mut sorted: Vec<&String> = ids.iter().collect();
    sorted.sort();
    sorted.dedup();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    sorted.shuffle(&mut rng);
    let n = sorted.len();
    let n_train = (fractions[0] * n as f64).round() as usize;
    let n_val = ((fractions[1] * n as f64).round() as usize).min(n - n_train.min(n));
    sorted
        .into_iter()
        .enumerate()
        .map(|(i, id)| {
            let s = if i < n_train {
                Split::Train
            } else if i < n_train + n_val {
                Split::Validation
            } else {
                Split::Test
            };
            (id.clone(), s)
        })
        .collect()
}

/// The output folder of a segmentation: its report, Table 1 and Figure 3 (written by the
/// CLI beside it), the window store and one folder of sample sets per condition (`np1_k2`).
pub const SAMPLE_SETS: crate::staging::OutputKind = crate::staging::OutputKind {
    name: "segmentation output",
    marker: REPORT_FILE,
    entries: &[
        REPORT_FILE,
        "table1.md",
        "table1.csv",
        "figure3.png",
        "np*_k*",
        crate::samples::WINDOWS_DIR,
    ],
};

/// Options of `segment_set` that are not part of the algorithm.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentSetOptions {
    pub split_seed: u64,
    /// Fractions of scenes in train and validation; the rest is test.
    pub split_fractions: [f64; 2],
    /// Replace an existing output folder.
    pub overwrite: bool,
    /// Buffered bytes per split before a window shard is written.
    pub shard_bytes: usize,
    /// Count the samples (segmentation.json) without writing them.
    pub counts_only: bool,
}

impl SegmentSetOptions {
    /// Checks the split fractions: each in [0, 1], together at most 1 (the rest is test).
    pub fn validate(&self) -> Result<()> {
        let [train, validation] = self.split_fractions;
        let ok = |f: f64| f.is_finite() && (0.0..=1.0).contains(&f);
        if !(ok(train) && ok(validation) && train + validation <= 1.0) {
            return Err(Error::Invalid(format!(
                "split fractions (train {train}, validation {validation}) must each be in \
                 [0, 1] and together at most 1; the rest of the scenes is the test split"
            )));
        }
        Ok(())
    }
}

impl Default for SegmentSetOptions {
    fn default() -> Self {
        Self {
            split_seed: 0,
            split_fractions: [0.7, 0.15],
            overwrite: false,
            shard_bytes: 32 << 20,
            counts_only: false,
        }
    }
}

/// Segments every scene of `set` into the sample sets of all conditions (N_p 1..=max_peds,
/// K 0..=max_vehicles) and splits, writing them under `out` (atomically: staged, then
/// renamed). Scenes are processed in parallel (at most two per thread waiting to be
/// written) and appended in scene order, so the output does not depend on the thread count.
pub fn segment_set(
    set: &crate::format::SceneSet,
    cfg: &SegmentConfig,
    out: &std::path::Path,
    opts: &SegmentSetOptions,
) -> Result<SegmentationReport> {
    cfg.validate()?;
    opts.validate()?;
    if set.is_empty() {
        return Err(Error::Invalid(format!(
            "{}: the scene set has no scenes",
            set.dir().display()
        )));
    }
    let staging = crate::staging::StagedDir::create(out, opts.overwrite, &SAMPLE_SETS)?;
    let ids: Vec<String> = set.scene_ids().map(str::to_owned).collect();
    let assigned = assign_splits(&ids, opts.split_seed, opts.split_fractions);
    let hash = &set.manifest().content_hash;
    let mut sinks = if opts.counts_only {
        SampleSinks::default()
    } else {
        SampleSinks::create(staging.path(), cfg, hash, set.skeleton(), opts.shard_bytes)?
    };
    // Synthetic scenes that know their vehicle effects far enough: the windows keep them.
    let t_out = cfg.protocol.t_out;
    if set
        .manifest()
        .scenes
        .iter()
        .any(|s| s.effect_horizon.is_some_and(|h| h >= t_out))
    {
        for w in sinks.windows.values_mut() {
            w.store_effects(t_out);
        }
    }
    let mut tally = Tally::new(cfg.vehicle_radius);
    let resample = crate::resample::ResampleOptions::new(cfg.protocol.scene_fps());
    let work = |i: usize| segment_scene(set, i, cfg, opts.counts_only, &assigned, &resample);
    let threads = rayon::current_num_threads();
    crate::parallel::ordered_map(set.len(), threads, 2 * threads, work, |r| {
        let scene = r?;
        tally.add(&scene, cfg.protocol.scene_window(), cfg.max_vehicles);
        sinks.push(scene.split, scene.samples)
    })?;
    sinks.finish()?;
    let notes = tally.notes(set.len(), &cfg.protocol);
    let counts = tally.rows(cfg);
    let report = SegmentationReport {
        format: "vehpose-segmentation".into(),
        version: 1,
        config: cfg.clone(),
        split_seed: opts.split_seed,
        split_fractions: opts.split_fractions,
        source_manifest_hash: hash.clone(),
        skeleton: set.skeleton(),
        scenes_per_split: tally.scenes_per_split,
        counts,
        notes,
    };
    let path = staging.path().join(REPORT_FILE);
    std::fs::write(
        &path,
        serde_json::to_vec_pretty(&report).expect("report serialises"),
    )
    .map_err(|e| Error::io(&path, e))?;
    staging.publish()?;
    Ok(report)
}

/// One scene's part of a segmentation: its split, size, groups and (unless only counting)
/// its windows with the samples of each.
struct SceneSegments {
    split: Split,
    frames: usize,
    pedestrians: usize,
    groups: Vec<Group>,
    samples: Vec<(WindowData, Vec<SampleRef>)>,
}

/// The split of scene `id`: its own when it has one, else the assigned one (train when
/// unassigned).
fn scene_split(assigned: &BTreeMap<String, Split>, id: &str, split: Option<Split>) -> Split {
    split.unwrap_or_else(|| assigned.get(id).copied().unwrap_or(Split::Train))
}

/// Reads scene `i` of `set` (resampled to the protocol's rate where needed) and finds its
/// groups and, unless `counts_only`, its samples. Counting a scene on the protocol's grid
/// reads only the root trajectories and the boxes.
fn segment_scene(
    set: &crate::format::SceneSet,
    i: usize,
    cfg: &SegmentConfig,
    counts_only: bool,
    assigned: &BTreeMap<String, Split>,
    resample: &crate::resample::ResampleOptions,
) -> Result<SceneSegments> {
    let p = &cfg.protocol;
    if counts_only {
        let roots = set.read_scene_roots(i)?;
        if !needs_resampling(&roots.timestamps_us, p.scene_fps()) {
            return Ok(SceneSegments {
                split: scene_split(assigned, &roots.id, roots.split),
                frames: roots.num_frames(),
                pedestrians: roots.pedestrians.len(),
                groups: root_groups(&roots, cfg),
                samples: Vec::new(),
            });
        }
    }
    let scene = set.read_scene(i)?;
    let split = scene_split(assigned, &scene.id, scene.split);
    let scene = if needs_resampling(&scene.timestamps_us, p.scene_fps()) {
        crate::resample::resample_scene(&scene, resample)?
    } else {
        scene
    };
    let groups = scene_groups(&scene, cfg);
    let samples = if counts_only {
        Vec::new()
    } else {
        window_samples(&scene, &groups, cfg.vehicle_radius, cfg.max_vehicles, p)
    };
    Ok(SceneSegments {
        split,
        frames: scene.num_frames(),
        pedestrians: scene.pedestrians.len(),
        groups,
        samples,
    })
}

/// The writers of a segmentation's output: one window store per split and one sample set
/// per condition and split (none when only counting).
#[derive(Default)]
struct SampleSinks {
    windows: BTreeMap<Split, WindowWriter>,
    writers: BTreeMap<(Condition, Split), SampleWriter>,
}

impl SampleSinks {
    /// Creates every writer under `dir` (the staged output), each sample set pointing at
    /// its split's window store and recording the settings and the source's `hash`.
    fn create(
        dir: &std::path::Path,
        cfg: &SegmentConfig,
        hash: &str,
        skeleton: Skeleton,
        shard_bytes: usize,
    ) -> Result<Self> {
        let p = &cfg.protocol;
        let frames = p.window();
        let mut sinks = SampleSinks::default();
        for split in [Split::Train, Split::Validation, Split::Test] {
            let rel = format!("{WINDOWS_DIR}/{}", split.as_str());
            sinks.windows.insert(
                split,
                WindowWriter::new(
                    dir.join(&rel),
                    split,
                    frames,
                    hash.to_owned(),
                    skeleton,
                    shard_bytes,
                )?,
            );
            for np in 1..=cfg.max_peds {
                for k in 0..=cfg.max_vehicles {
                    let c = Condition { np, k };
                    let index = SampleIndex {
                        format: "vehpose-samples".into(),
                        version: 2,
                        condition: c,
                        split,
                        count: 0,
                        frames,
                        protocol: p.clone(),
                        group_radius: cfg.group_radius,
                        vehicle_radius: cfg.vehicle_radius,
                        stride: cfg.stride,
                        source_manifest_hash: hash.to_owned(),
                        skeleton,
                        windows: rel.clone(),
                        file: "samples.safetensors".into(),
                        sha256: None,
                    };
                    let set_dir = dir.join(c.dir_name()).join(split.as_str());
                    sinks
                        .writers
                        .insert((c, split), SampleWriter::new(set_dir, index)?);
                }
            }
        }
        Ok(sinks)
    }

    /// Appends one scene's windows to its split's store and each window's samples to the
    /// sample sets of their conditions.
    fn push(&mut self, split: Split, samples: Vec<(WindowData, Vec<SampleRef>)>) -> Result<()> {
        for (window, refs) in samples {
            let id = self
                .windows
                .get_mut(&split)
                .expect("store per split")
                .push(window)?;
            for r in refs {
                self.writers
                    .get_mut(&(r.condition, split))
                    .expect("writer per condition")
                    .push(id, &r.pedestrians, &r.vehicles, r.offset)?;
            }
        }
        Ok(())
    }

    /// Writes out the window stores, then the sample sets.
    fn finish(self) -> Result<()> {
        for (_, w) in self.windows {
            w.finish()?;
        }
        for (_, w) in self.writers {
            w.finish()?;
        }
        Ok(())
    }
}

/// The running totals of a segmentation for its report: sample counts per (N_p, K, split,
/// threshold bits) at every Figure 3 threshold and the configured one, scenes per split, and
/// the scenes too short for a window or without pedestrians.
struct Tally {
    thresholds: Vec<f64>,
    counts: BTreeMap<(usize, usize, Split, u64), usize>,
    scenes_per_split: BTreeMap<String, usize>,
    too_short: usize,
    no_peds: usize,
    longest: usize,
}

impl Tally {
    /// Empty totals at the Figure 3 thresholds and `vehicle_radius`.
    fn new(vehicle_radius: f64) -> Self {
        let mut thresholds: Vec<f64> = FIGURE3_THRESHOLDS.to_vec();
        if !thresholds.contains(&vehicle_radius) {
            thresholds.push(vehicle_radius);
        }
        Tally {
            thresholds,
            counts: BTreeMap::new(),
            scenes_per_split: BTreeMap::new(),
            too_short: 0,
            no_peds: 0,
            longest: 0,
        }
    }

    /// Adds one scene (windows of `window` frames): each group counts once for every K up to
    /// its selected vehicles (at most `max_vehicles`) at each threshold.
    fn add(&mut self, s: &SceneSegments, window: usize, max_vehicles: usize) {
        *self
            .scenes_per_split
            .entry(s.split.as_str().to_owned())
            .or_default() += 1;
        self.longest = self.longest.max(s.frames);
        if s.frames < window {
            self.too_short += 1;
        }
        if s.pedestrians == 0 {
            self.no_peds += 1;
        }
        for g in &s.groups {
            for &th in &self.thresholds {
                let sel = g.selected_count(th);
                for k in 0..=max_vehicles.min(sel) {
                    *self
                        .counts
                        .entry((g.pedestrians.len(), k, s.split, th.to_bits()))
                        .or_default() += 1;
                }
            }
        }
    }

    /// Notes for the user about the `n_scenes` scenes: none long enough for protocol `p`,
    /// some too short, some without pedestrians.
    fn notes(&self, n_scenes: usize, p: &Protocol) -> Vec<String> {
        let (frames, fps) = (p.scene_window(), p.scene_fps());
        let mut notes = Vec::new();
        if self.too_short == n_scenes {
            notes.push(format!(
                "no scene is long enough for the protocol: it needs {frames} frames at {} Hz ({:.1} s), the longest scene has {}",
                fps,
                (frames - 1) as f64 / fps,
                self.longest
            ));
        } else if self.too_short > 0 {
            notes.push(format!(
                "{} scenes are shorter than one window and gave no sample",
                self.too_short
            ));
        }
        if self.no_peds > 0 {
            notes.push(format!("{} scenes have no pedestrian", self.no_peds));
        }
        notes
    }

    /// The report's count rows: every condition, split and threshold, zeros included.
    fn rows(&self, cfg: &SegmentConfig) -> Vec<CountRow> {
        let mut rows = Vec::new();
        for np in 1..=cfg.max_peds {
            for k in 0..=cfg.max_vehicles {
                for split in [Split::Train, Split::Validation, Split::Test] {
                    for &th in &self.thresholds {
                        rows.push(CountRow {
                            np,
                            k,
                            split,
                            threshold: th,
                            count: self
                                .counts
                                .get(&(np, k, split, th.to_bits()))
                                .copied()
                                .unwrap_or(0),
                        });
                    }
                }
            }
        }
        rows
    }
}

/// Whether a scene's time base differs from a regular grid at `fps` (then it is resampled).
pub fn needs_resampling(timestamps_us: &[i64], fps: f64) -> bool {
    let step = 1e6 / fps;
    timestamps_us
        .windows(2)
        .any(|w| ((w[1] - w[0]) as f64 - step).abs() > 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::VehicleBox;
    use crate::scene::{PedestrianTrack, VehicleTrack};
    use crate::skeleton::Pose;

    fn proto() -> Protocol {
        Protocol {
            name: "tiny".into(),
            fps: 10.0,
            t_in: 3,
            t_out: 2,
            horizons: vec![1, 2],
            resampling: Default::default(),
        }
    }

    fn pose(x: f64, y: f64) -> Pose {
        let mut p = [[0.0; 3]; 15];
        for (j, q) in p.iter_mut().enumerate() {
            *q = [x, y, 0.9 + 0.05 * j as f64];
        }
        p
    }

    fn ped(id: &str, f: impl Fn(usize) -> Option<(f64, f64)>, n: usize) -> PedestrianTrack {
        PedestrianTrack {
            id: id.into(),
            poses: (0..n).map(|t| f(t).map(|(x, y)| pose(x, y))).collect(),
        }
    }

    fn veh(id: &str, x: f64, y: f64, n: usize) -> VehicleTrack {
        VehicleTrack {
            id: id.into(),
            category: None,
            boxes: vec![
                Some(VehicleBox {
                    center: [x, y, 0.9],
                    length: 4.0,
                    width: 2.0,
                    height: 1.8,
                    heading: 0.3,
                });
                n
            ],
        }
    }

    fn scene(peds: Vec<PedestrianTrack>, vehs: Vec<VehicleTrack>, n: usize) -> Scene {
        Scene {
            id: "hand".into(),
            source: "test".into(),
            split: None,
            timestamps_us: (0..n as i64).map(|t| t * 100_000).collect(),
            pedestrians: peds,
            vehicles: vehs,
            box_tracks: vec![],
            interactions: Default::default(),
        }
    }

    fn cfg() -> SegmentConfig {
        SegmentConfig {
            max_peds: 3,
            ..SegmentConfig::new(proto())
        }
    }

    #[test]
    fn radius_of_three_pedestrians_by_hand() {
        // a at the origin, b walks from 20 m to 4 m away along x, c fixed at (0, 3).
        // max pairwise distance at t: max(|b|, |b - c|, 3); min over t at t = 4 (b at 4):
        // |b - c| = 5.
        let n = 5;
        let s = scene(
            vec![
                ped("a", |_| Some((0.0, 0.0)), n),
                ped("b", |t| Some((20.0 - 4.0 * t as f64, 0.0)), n),
                ped("c", |_| Some((0.0, 3.0)), n),
            ],
            vec![],
            n,
        );
        let groups = scene_groups(&s, &cfg());
        let g3: Vec<&Group> = groups.iter().filter(|g| g.pedestrians.len() == 3).collect();
        assert_eq!(g3.len(), 1, "deduplicated to one 3-group");
        assert!((g3[0].radius - 5.0).abs() < 1e-12, "{}", g3[0].radius);
        // With an 18 m radius the a–b pair (R = 4) and a–c (R = 3) pass; b–c (R = 5) too.
        let g2: Vec<Vec<usize>> = groups
            .iter()
            .filter(|g| g.pedestrians.len() == 2)
            .map(|g| g.pedestrians.clone())
            .collect();
        for g in &g2 {
            assert!(g.windows(2).all(|w| w[0] < w[1]));
        }
        let tight = SegmentConfig {
            group_radius: 4.5,
            ..cfg()
        };
        let groups = scene_groups(&s, &tight);
        assert!(
            groups.iter().all(|g| g.pedestrians.len() < 3),
            "R = 5 ≥ 4.5 drops the triple"
        );
        assert_eq!(
            groups.iter().filter(|g| g.pedestrians.len() == 1).count(),
            3
        );
    }

    #[test]
    fn groups_are_deduplicated() {
        // Two far-apart pairs: each member's nearest neighbour is its partner, so 2 pairs,
        // not 4.
        let n = 5;
        let s = scene(
            vec![
                ped("a", |_| Some((0.0, 0.0)), n),
                ped("b", |_| Some((1.0, 0.0)), n),
                ped("c", |_| Some((100.0, 0.0)), n),
                ped("d", |_| Some((101.5, 0.0)), n),
            ],
            vec![],
            n,
        );
        let groups = scene_groups(&s, &cfg());
        let pairs: Vec<Vec<usize>> = groups
            .iter()
            .filter(|g| g.pedestrians.len() == 2)
            .map(|g| g.pedestrians.clone())
            .collect();
        assert_eq!(pairs, vec![vec![0, 1], vec![2, 3]]);
        // Triples span the two pairs: R ≥ 99 m fails the 18 m test.
        assert!(groups.iter().all(|g| g.pedestrians.len() != 3));
    }

    #[test]
    fn a_pedestrian_leaving_mid_window_is_not_used() {
        let n = 5;
        let s = scene(
            vec![
                ped("stays", |_| Some((0.0, 0.0)), n),
                ped("leaves", |t| (t < 3).then_some((1.0, 0.0)), n),
            ],
            vec![veh("v", 3.0, 0.0, n)],
            n,
        );
        let groups = scene_groups(&s, &cfg());
        assert_eq!(groups.len(), 1);
        assert_eq!(groups[0].pedestrians, vec![0]);
    }

    #[test]
    fn vehicle_just_inside_and_just_outside_the_threshold() {
        let n = 5;
        let th = 15.0;
        let s = scene(
            vec![
                ped("p", |_| Some((0.0, 0.0)), n),
                ped("q", |_| Some((0.0, 1.0)), n),
            ],
            vec![
                // Mean distance to the nearest pedestrian (root at z = 0.9, center z = 0.9).
                veh("inside", 14.999, 0.0, n),
                veh("outside", -15.001, 0.0, n),
                veh("near", 0.0, 6.0, n),
            ],
            n,
        );
        let groups = scene_groups(&s, &cfg());
        let g = groups.iter().find(|g| g.pedestrians == vec![0, 1]).unwrap();
        let sel: Vec<usize> = g.selected(th).collect();
        assert_eq!(
            sel,
            vec![2, 0],
            "nearest first: 'near' (5 m from q), then 'inside'"
        );
        assert_eq!(g.selected_count(th), 2);
        // K nearest: K = 1 takes only 'near', K = 3 is not possible.
        let p = proto();
        let s1 = build_sample(&s, g, 1, th, &p).unwrap();
        assert_eq!(s1.vehicles, vec!["near".to_string()]);
        assert!(build_sample(&s, g, 3, th, &p).is_none());
        let s2 = build_sample(&s, g, 2, th, &p).unwrap();
        assert_eq!(s2.vehicles, vec!["near".to_string(), "inside".to_string()]);
    }

    #[test]
    fn normalisation_centres_the_group_and_moves_vehicles_alike() {
        let n = 5;
        let s = scene(
            vec![
                ped("p", |t| Some((100.0 + t as f64, 50.0)), n),
                ped("q", |t| Some((102.0 + t as f64, 54.0)), n),
            ],
            vec![veh("v", 110.0, 50.0, n)],
            n,
        );
        let p = proto();
        let groups = scene_groups(&s, &cfg());
        let g = groups.iter().find(|g| g.pedestrians.len() == 2).unwrap();
        let smp = build_sample(&s, g, 1, 15.0, &p).unwrap();
        // Last observed frame is t = 2: roots at (102, 50) and (104, 54) → mean (103, 52, 0.9).
        assert_eq!(smp.offset, [103.0, 52.0, 0.9]);
        let root = |person: usize, t: usize| {
            let i = (person * p.window() + t) * 45;
            [smp.poses[i], smp.poses[i + 1], smp.poses[i + 2]]
        };
        let m = [
            (root(0, 2)[0] + root(1, 2)[0]) / 2.0,
            (root(0, 2)[1] + root(1, 2)[1]) / 2.0,
            (root(0, 2)[2] + root(1, 2)[2]) / 2.0,
        ];
        assert!(m.iter().all(|v| v.abs() < 1e-6), "{m:?}");
        let world = VehicleBox {
            center: [110.0, 50.0, 0.9],
            length: 4.0,
            width: 2.0,
            height: 1.8,
            heading: 0.3,
        }
        .corners();
        for (c, wc) in world.iter().enumerate() {
            for (a, (&wa, &oa)) in wc.iter().zip(smp.offset.iter()).enumerate() {
                let got = smp.corners[c * 3 + a] as f64;
                assert!((got - (wa - oa)).abs() < 1e-5);
            }
        }
        assert_eq!(smp.poses.len(), 2 * 5 * 45);
        assert_eq!(smp.corners.len(), 5 * 24);
    }

    #[test]
    fn splits_are_by_scene_disjoint_and_seeded() {
        let ids: Vec<String> = (0..100).map(|i| format!("scene-{i:03}")).collect();
        let a = assign_splits(&ids, 1, [0.7, 0.15]);
        let mut rev = ids.clone();
        rev.reverse();
        assert_eq!(
            a,
            assign_splits(&rev, 1, [0.7, 0.15]),
            "order does not matter"
        );
        assert_ne!(a, assign_splits(&ids, 2, [0.7, 0.15]));
        assert_eq!(a.len(), 100, "each scene in exactly one split");
        let count = |s| a.values().filter(|&&x| x == s).count();
        use crate::scene::Split;
        assert_eq!(
            (
                count(Split::Train),
                count(Split::Validation),
                count(Split::Test)
            ),
            (70, 15, 15)
        );
    }

    #[test]
    fn too_short_scenes_and_bad_configs() {
        let s = scene(vec![ped("p", |_| Some((0.0, 0.0)), 3)], vec![], 3);
        assert!(scene_groups(&s, &cfg()).is_empty());
        assert!(SegmentConfig { stride: 0, ..cfg() }.validate().is_err());
        let mut c = cfg();
        c.protocol.horizons = vec![9];
        assert!(c.validate().is_err());
        assert!(SegmentConfig::new(Protocol::paper()).validate().is_ok());
        assert_eq!(Protocol::by_name("native10hz").unwrap().window(), 30);
    }
}
