//! `vehpose import <source>` (real data into the native scene format) and `vehpose lift`
//! (motion-capture bodies for the box-only pedestrians of real logs).

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::time::Instant;
use vehpose_data::format::write_scenes;
use vehpose_data::format::{SceneSet, WriteOptions};
use vehpose_data::import::bvh::{BvhOptions, CMU_UNIT_M};
use vehpose_data::import::mrt::MrtOptions;
use vehpose_data::import::skelmo::{self, BetasChoice, MotionFps, SkelmoOptions};
use vehpose_data::import::waymo_v2::SegmentFiles;
use vehpose_data::import::{Import, av2, bvh, files_in, mrt, waymo_v2, womd, write_import};
use vehpose_data::lift::{
    LiftReport, MotionLibrary, lift_set, rebody_scene, rebody_training_scenes,
};

/// Where an import or lift writes.
#[derive(Args, Debug)]
pub struct Output {
    /// Output folder (a scene set: manifest.json + Parquet tables).
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing scene set at --out.
    #[arg(long)]
    overwrite: bool,
}

#[derive(Args, Debug)]
pub struct ImportArgs {
    #[command(subcommand)]
    source: Source,
}

#[derive(Subcommand, Debug)]
enum Source {
    /// Waymo Open Dataset v2 perception: `lidar_box` + `vehicle_pose` Parquet → one scene per
    /// segment in the world frame.
    #[command(name = "waymo-v2")]
    WaymoV2 {
        /// Dataset folders holding `vehicle_pose/` and `lidar_box/` (files paired by name).
        roots: Vec<PathBuf>,
        /// A `lidar_box` file (with --vehicle-pose; repeat both for several segments).
        #[arg(long)]
        lidar_box: Vec<PathBuf>,
        /// The `vehicle_pose` file of the same segment(s).
        #[arg(long)]
        vehicle_pose: Vec<PathBuf>,
        /// Pedestrian skeletons in the native format (scene id = segment name, agent id =
        /// laser_object_id, 15 joints in the world frame), joined by track id.
        #[arg(long)]
        skeletons: Option<PathBuf>,
        #[command(flatten)]
        output: Output,
    },
    /// Waymo-3DSkelMo motion (SMPL per pedestrian, SPEC §2a) → 15 joints by SMPL forward
    /// kinematics, joined with the vehicles of the same segments' Waymo v2 Parquet; one
    /// scene per segment (`validation/` is the test split; `training/` gets none, for
    /// `vehpose segment --split` to divide into train and validation).
    Skelmo {
        /// The authors' `final_10fps/` (or `final_30fps/`) folder holding `training/` and
        /// `validation/` with `<context_name>/<object_id>.npz`; a folder that holds
        /// `<context_name>/` folders directly is accepted too (no split).
        #[arg(long)]
        motion: PathBuf,
        /// The SMPL model `.npz` that `smplx` loads (e.g. SMPL_NEUTRAL.npz; dense
        /// J_regressor).
        #[arg(long)]
        smpl_model: PathBuf,
        /// The Waymo v2 dataset folder holding `vehicle_pose/` and `lidar_box/` of the same
        /// segments.
        #[arg(long)]
        waymo_v2: PathBuf,
        /// Which files --motion holds: 10 (`final_10fps`, poses on the segments' 10 Hz
        /// frames) or 30 (`final_30fps`, poses at `30fps_timestamps`, between the vehicles'
        /// frames; `vehpose resample --fps 30` then fills the vehicles in).
        #[arg(long, value_enum, default_value_t = FpsArg::Ten)]
        fps: FpsArg,
        /// Body shape of the joints: zero (the mean shape, as the authors do) or the
        /// files' stored betas.
        #[arg(long, value_enum, default_value_t = BetasArg::Zero)]
        betas: BetasArg,
        #[command(flatten)]
        output: Output,
    },
    /// Waymo Open Motion `Scenario` TFRecords (files or folders of *.tfrecord*) → one scene
    /// per scenario.
    Womd {
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        #[command(flatten)]
        output: Output,
    },
    /// Argoverse 2 sensor log folders (annotations.feather + city_SE3_egovehicle.feather) →
    /// one scene per log in the city frame.
    Av2 {
        #[arg(required = true)]
        logs: Vec<PathBuf>,
        #[command(flatten)]
        output: Output,
    },
    /// MRT/TBIFormer arrays (.npy, [scenes, persons, frames, 45], y up) → scenes.
    Mrt {
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Frame rate of the arrays, Hz.
        #[arg(long)]
        fps: f64,
        /// Metres per unit of the arrays.
        #[arg(long, default_value_t = 1.0)]
        unit_scale: f64,
        #[command(flatten)]
        output: Output,
    },
    /// BVH motion capture (CMU skeleton) → one scene per file, or one multi-person scene.
    Bvh {
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Put all files into one scene of this id, one pedestrian per file (files of one
        /// capture session share the world frame).
        #[arg(long)]
        one_scene: Option<String>,
        /// Metres per BVH unit (CMU: 0.056444).
        #[arg(long, default_value_t = CMU_UNIT_M)]
        unit_scale: f64,
        /// The files are already z up (BVH is y up by convention).
        #[arg(long)]
        z_up: bool,
        #[command(flatten)]
        output: Output,
    },
}

/// `import skelmo --fps`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum FpsArg {
    #[value(name = "10")]
    Ten,
    #[value(name = "30")]
    Thirty,
}

/// `import skelmo --betas`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum BetasArg {
    Zero,
    Stored,
}

#[derive(Args, Debug)]
pub struct LiftArgs {
    /// BVH motion capture of walking (and standing) people, CMU skeleton.
    #[arg(long, required = true, num_args = 1..)]
    motion: Vec<PathBuf>,
    /// Input scene set with box-only pedestrians (from `import waymo-v2`, `womd`, `av2`).
    #[arg(long)]
    scenes: PathBuf,
    /// Metres per BVH unit.
    #[arg(long, default_value_t = CMU_UNIT_M)]
    unit_scale: f64,
    /// Pedestrians that have a skeleton too (a synthetic set): `all` gives every one the
    /// library's body on its own track; `train` keeps the scenes and adds a re-bodied copy
    /// of each training scene (the splits `segment --split-seed --split` would give, written
    /// into the scenes), so a network trains on both bodies and is validated and tested on
    /// the original ones.
    #[arg(long, value_enum)]
    rebody: Option<Rebody>,
    /// With `--rebody train`: the seed of the split by scene (as `segment --split-seed`).
    #[arg(long, default_value_t = 0)]
    split_seed: u64,
    /// With `--rebody train`: the train and validation fractions (as `segment --split`).
    #[arg(long, value_delimiter = ',', num_args = 2, default_values_t = [0.7, 0.15])]
    split: Vec<f64>,
    #[command(flatten)]
    output: Output,
}

/// `lift --rebody`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rebody {
    /// Every pedestrian gets the library's body.
    All,
    /// Each training scene gets a re-bodied copy beside it.
    Train,
}

fn write_options(o: &Output) -> WriteOptions {
    WriteOptions {
        overwrite: o.overwrite,
        ..Default::default()
    }
}

/// Files given directly, and the files in folders given (by suffix).
fn expand(inputs: &[PathBuf], suffix: &str) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for i in inputs {
        out.extend(files_in(i, suffix)?);
    }
    Ok(out)
}

pub fn import(a: &ImportArgs) -> Result<()> {
    let t0 = Instant::now();
    let (imported, output): (Import, &Output) = match &a.source {
        Source::WaymoV2 {
            roots,
            lidar_box,
            vehicle_pose,
            skeletons,
            output,
        } => {
            if lidar_box.len() > vehicle_pose.len() {
                bail!(
                    "{} --lidar-box file(s) but {} --vehicle-pose file(s): each lidar_box \
                     file needs the vehicle_pose file of its segment",
                    lidar_box.len(),
                    vehicle_pose.len()
                );
            }
            let mut segments = Vec::new();
            for r in roots {
                segments.extend(waymo_v2::find_segments(r)?);
            }
            for (k, vp) in vehicle_pose.iter().enumerate() {
                segments.push(SegmentFiles {
                    lidar_box: lidar_box.get(k).cloned(),
                    vehicle_pose: vp.clone(),
                });
            }
            if segments.is_empty() {
                bail!("no input: give dataset folders or --vehicle-pose (and --lidar-box) files");
            }
            (waymo_v2::import(&segments, skeletons.as_deref())?, output)
        }
        Source::Skelmo {
            motion,
            smpl_model,
            waymo_v2,
            fps,
            betas,
            output,
        } => {
            let opts = SkelmoOptions {
                fps: match fps {
                    FpsArg::Ten => MotionFps::Ten,
                    FpsArg::Thirty => MotionFps::Thirty,
                },
                betas: match betas {
                    BetasArg::Zero => BetasChoice::Zero,
                    BetasArg::Stored => BetasChoice::Stored,
                },
            };
            (
                skelmo::import_dirs(motion, smpl_model, waymo_v2, &opts)?,
                output,
            )
        }
        Source::Womd { inputs, output } => (womd::import(&expand(inputs, ".tfrecord")?)?, output),
        Source::Av2 { logs, output } => (av2::import(logs)?, output),
        Source::Mrt {
            inputs,
            fps,
            unit_scale,
            output,
        } => (
            mrt::import(
                &expand(inputs, ".npy")?,
                &MrtOptions {
                    fps: *fps,
                    unit_scale: *unit_scale,
                },
            )?,
            output,
        ),
        Source::Bvh {
            inputs,
            one_scene,
            unit_scale,
            z_up,
            output,
        } => (
            bvh::import(
                &expand(inputs, ".bvh")?,
                &BvhOptions {
                    unit_scale: *unit_scale,
                    y_up: !*z_up,
                },
                one_scene.as_deref(),
            )?,
            output,
        ),
    };
    print!("{}", imported.report);
    let manifest = write_import(&output.out, &imported, output.overwrite)
        .with_context(|| format!("writing {}", output.out.display()))?;
    println!(
        "wrote {} scene(s), {} frames, into {} in {:.2} s",
        manifest.scenes.len(),
        manifest.counts.frames,
        output.out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

pub fn lift(a: &LiftArgs) -> Result<()> {
    let t0 = Instant::now();
    let opts = BvhOptions {
        unit_scale: a.unit_scale,
        y_up: true,
    };
    let lib = MotionLibrary::build(&expand(&a.motion, ".bvh")?, &opts)?;
    let set = SceneSet::open(&a.scenes)?;
    let (manifest, report) = match a.rebody {
        None => lift_set(&set, &lib, &a.output.out, write_options(&a.output))?,
        Some(how) => {
            let mut report = LiftReport {
                cycles: lib.cycles.len(),
                standing_clips: lib.standing.len(),
                ..LiftReport::default()
            };
            let scenes = match how {
                Rebody::All => (0..set.len())
                    .map(|i| rebody_scene(&set.read_scene(i)?, set.skeleton(), &lib, &mut report))
                    .collect::<vehpose_data::Result<Vec<_>>>()?,
                Rebody::Train => rebody_training_scenes(
                    &set,
                    &lib,
                    a.split_seed,
                    [a.split[0], a.split[1]],
                    &mut report,
                )?,
            };
            let manifest = write_scenes(&a.output.out, &scenes, write_options(&a.output))?;
            (manifest, report)
        }
    };
    println!(
        "motion library: {} gait cycle(s) at {} m/s, {} standing clip(s), body height {:.2} m",
        report.cycles,
        lib.cycles
            .iter()
            .map(|c| format!("{:.2}", c.speed()))
            .collect::<Vec<_>>()
            .join("/"),
        report.standing_clips,
        lib.body_height_m
    );
    println!(
        "lifted {} pedestrian(s) in {} scene(s): {} walking and {} standing frames; wrote {} \
         in {:.2} s",
        report.pedestrians,
        manifest.scenes.len(),
        report.walking_frames,
        report.standing_frames,
        a.output.out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
