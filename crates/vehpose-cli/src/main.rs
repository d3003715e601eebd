//! `vehpose`: the command-line tool, a thin layer over the vehpose libraries.

use anyhow::{Context, Result, bail};
use clap::{Args, CommandFactory, FromArgMatches, Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::time::Instant;
use vehpose_data::format::{OpenOptions, SceneSet, WriteOptions};
use vehpose_data::inspect::summarize;
use vehpose_data::protocol;
use vehpose_data::resample::{ResampleOptions, resample_set};
use vehpose_data::segment::{
    Protocol, SegmentConfig, SegmentSetOptions, read_report, segment_set, table1_csv,
    table1_markdown,
};
use vehpose_data::staging::write_file_atomic;
use vehpose_data::synth::{SynthConfig, generate_set};

mod demo;
mod export;
mod import;
mod options;
mod real_set;
mod stream;
mod training;
#[cfg(feature = "viewer")]
mod view;

// Scenes are read into many short-lived buffers of a few hundred KiB, and training makes
// tensors of up to a GiB every step; glibc's allocator maps and unmaps each of them, and the
// page faults cost more than the work (see `keep_freed_memory`).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Tells mimalloc to keep freed memory committed (its `purge_delay` option, number 15 of
/// `mi_option_t` in mimalloc 2 and 3, set to -1), so that the next buffer of the same size
/// reuses those pages instead of faulting in fresh zeroed ones.
fn keep_freed_memory() {
    const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;
    // SAFETY: setting an allocator option is allowed at any time.
    unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) };
}

/// Vehicle-conditioned 3D pedestrian pose forecasting.
#[derive(Parser, Debug)]
#[command(name = "vehpose", version, about, long_about = None)]
struct Cli {
    /// More log output (-v: debug, -vv: trace); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// Compute backend of train, eval, predict, stream, compare, grid, ablate, viz, view and demo
    /// (only those compiled in: `--features tch|wgpu|cuda`).
    #[arg(long, value_enum, global = true, default_value = "flex")]
    backend: options::BackendArg,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Generate synthetic pedestrian–vehicle interaction scenes in the native format.
    Synth(SynthArgs),
    /// Summarise a scene set: scenes, durations, frame rates, agents, gaps, extents.
    Inspect(InspectArgs),
    /// How the pedestrians of scene sets move: speed, acceleration, turn rate and the angle
    /// between facing and travel, as a table and side-by-side histograms.
    Motion(MotionArgs),
    /// Resample a scene set to another frame rate (SPEC §3).
    Resample(ResampleArgs),
    /// Cut scenes into the sample sets of every condition (N_p, K) and split (paper §2.2).
    Segment(SegmentArgs),
    /// Print and write the paper's Table 1 and draw its Figure 3 from a sample folder.
    Stats(StatsArgs),
    /// Print the architecture summary and parameter count of the network variants (paper §3).
    Model(ModelArgs),
    /// Train a network on one condition's samples (Adam, checkpoints, resume, metrics log).
    Train(training::TrainArgs),
    /// Evaluate a run (JPE / APE / FDE at the horizons) beside the two baselines.
    Eval(training::EvalArgs),
    /// The paper's Table 2: train and evaluate tbiformer and full for every N_p × K.
    Grid(training::GridArgs),
    /// The paper's Table 3: the ablation of the vehicle branch, TRPE and corner groups.
    Ablate(training::AblateArgs),
    /// Train configurations over several seeds and compare them with a baseline on the same
    /// test samples: mean ± sd per metric and subset, paired scene-bootstrap intervals,
    /// vehicle reliance.
    Compare(training::CompareArgs),
    /// Forecast observed windows (JSON, or the groups of a native scene set) with a trained run.
    Predict(training::PredictArgs),
    /// The paper's Figure 5: ground truth, the baseline and ours on test samples (PNG).
    Viz(training::VizArgs),
    /// The interactive 3D viewer of a run's forecasts (three.js in the browser): served on
    /// localhost, written as one HTML file (--out), or as a screenshot (--screenshot).
    #[cfg(feature = "viewer")]
    View(view::ViewArgs),
    /// The main job on built-in synthetic data: synth → segment → stats → train tbiformer and
    /// full → evaluate beside the baselines → report.md.
    Demo(DemoArgs),
    /// Import real data into the native scene format: Waymo v2, Waymo Open Motion,
    /// Argoverse 2, MRT arrays, BVH motion capture.
    Import(import::ImportArgs),
    /// Give every box-only pedestrian of a real driving log a motion-capture body that
    /// follows its track.
    Lift(import::LiftArgs),
    /// The real evaluation set in one step: import every driving log of a real data folder,
    /// lift its pedestrians with its motion capture, resample to 10 Hz, segment (native10hz,
    /// stride 5, every sample in the test split).
    RealSet(real_set::RealSetArgs),
    /// Write a sample set in another program's format (the TBIFormer reference's arrays).
    Export(export::ExportArgs),
    /// Replay a scene set through the streaming forecaster as if live: one JSON line per
    /// frame, latency per frame (p50 / p99 / max).
    Stream(stream::StreamArgs),
}

/// Defaults come from the library ([`SynthConfig::default`]), shown by `--help`.
#[derive(Args, Debug)]
struct SynthArgs {
    /// Number of scenes.
    #[arg(long, default_value_t = SynthConfig::default().scenes)]
    scenes: usize,
    /// Random seed: the same seed gives byte-identical output.
    #[arg(long, default_value_t = SynthConfig::default().seed)]
    seed: u64,
    /// Output frame rate in Hz.
    #[arg(long, default_value_t = SynthConfig::default().fps)]
    fps: f64,
    /// Scene duration in seconds.
    #[arg(long, default_value_t = SynthConfig::default().duration_s)]
    duration: f64,
    /// Mean number of pedestrians per scene.
    #[arg(long, default_value_t = SynthConfig::default().pedestrians_per_scene)]
    pedestrians: f64,
    /// Standard deviation of the joint measurement noise, metres.
    #[arg(long, default_value_t = SynthConfig::default().noise_m)]
    noise: f64,
    /// Short detection gaps per pedestrian and second of track, 0 to 1.
    #[arg(long, default_value_t = SynthConfig::default().dropout_prob)]
    dropout: f64,
    /// Fraction of pedestrians who cross the road (at most 0.88).
    #[arg(long, default_value_t = SynthConfig::default().crosser_fraction)]
    crossers: f64,
    /// Mean vehicle arrivals per lane and second (each scene scales it by 0.5–1.5).
    #[arg(long, default_value_t = SynthConfig::default().vehicles_per_lane_per_s)]
    traffic: f64,
    /// Probability that a driver yields to pedestrians waiting at the curb.
    #[arg(long, default_value_t = SynthConfig::default().courteous_prob)]
    courteous: f64,
    /// Fraction of crossers who walk on without stopping at the curb when the road looks
    /// clear; the others always stop to look.
    #[arg(long, default_value_t = SynthConfig::default().rolling_prob)]
    rolling: f64,
    /// The skeleton the bodies are written in (made in the SPEC §1 one; for `skelmo` the
    /// head top is dropped and spine3 put on the pelvis–neck line).
    #[arg(long, value_enum, default_value_t = options::SkeletonArg::Mrt)]
    skeleton: options::SkeletonArg,
    #[command(flatten)]
    output: OutputArgs,
}

#[derive(Args, Debug)]
struct OutputArgs {
    /// Output folder (a scene set: manifest.json + Parquet tables).
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing non-empty output folder.
    #[arg(long)]
    overwrite: bool,
    /// Scenes per Parquet shard.
    #[arg(long, default_value_t = WriteOptions::default().scenes_per_shard)]
    scenes_per_shard: usize,
}

impl OutputArgs {
    fn write_options(&self) -> WriteOptions {
        WriteOptions {
            scenes_per_shard: self.scenes_per_shard,
            overwrite: self.overwrite,
            ..WriteOptions::default()
        }
    }
}

#[derive(Args, Debug)]
struct InspectArgs {
    /// A scene set folder.
    path: PathBuf,
    /// Print the summary as JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
struct MotionArgs {
    /// A scene set to describe, `LABEL=DIR` or `DIR` (repeat to compare, e.g.
    /// `--scenes synthetic=out/demo/scenes --scenes real=out/demo/real/scenes`).
    #[arg(long = "scenes", required = true)]
    scenes: Vec<String>,
    /// The histograms of speed, acceleration, turn rate and facing against travel (PNG).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Args, Debug)]
struct ResampleArgs {
    /// Input scene set.
    #[arg(long)]
    scenes: PathBuf,
    /// Target frame rate in Hz.
    #[arg(long)]
    fps: f64,
    /// Longest gap between present samples to interpolate across, seconds.
    #[arg(long, default_value_t = vehpose_data::resample::MAX_GAP_S)]
    max_gap: f64,
    #[command(flatten)]
    output: OutputArgs,
}

#[derive(Args, Debug)]
struct ModelArgs {
    /// The network (default: every variant, one after the other).
    #[arg(long, value_enum)]
    variant: Option<options::VariantArg>,
    /// Protocol lengths.
    #[arg(long, value_enum, default_value = "paper")]
    protocol: options::ProtocolArg,
    /// Vehicle corner groups B_V: 1, 2, 4, 6, 8 or 12 (vehicle branch only).
    #[arg(long, default_value_t = 12)]
    groups: usize,
    /// A model configuration (JSON, as saved beside a checkpoint) instead of the above.
    #[arg(long, conflicts_with_all = ["variant", "protocol", "groups"])]
    config: Option<PathBuf>,
}

#[derive(Args, Debug)]
struct DemoArgs {
    /// Working folder for the demo's outputs.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// A small, fast run (as used by the tests).
    #[arg(long)]
    quick: bool,
    /// Seed of the synthetic scenes and of the training runs.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Write into a folder that holds other files (the demo's own outputs in it are
    /// replaced, nothing else). An earlier demo's folder needs no flag.
    #[arg(long)]
    overwrite: bool,
    /// The skeleton of the synthetic scenes (`skelmo`: Waymo-3DSkelMo's joints, to try the
    /// chain the paper's data takes).
    #[arg(long, value_enum, default_value_t = options::SkeletonArg::Mrt)]
    skeleton: options::SkeletonArg,
    /// Real data to build the real evaluation set from (`vehpose real-set`): both networks
    /// are also scored there, never trained on it. Default: ../shared/data/real when it
    /// exists.
    #[arg(long, conflicts_with = "no_real")]
    real: Option<PathBuf>,
    /// No real-data rows, even where real data is found.
    #[arg(long)]
    no_real: bool,
}

/// `vehpose motion`.
fn motion(a: &MotionArgs) -> Result<()> {
    use vehpose_data::motion_stats::{MOVING_SPEED, MotionStats};
    let mut sets = Vec::new();
    for s in &a.scenes {
        let (label, dir) = match s.split_once('=') {
            Some((l, d)) if !l.is_empty() => (l.to_string(), PathBuf::from(d)),
            _ => (s.clone(), PathBuf::from(s)),
        };
        let set = SceneSet::open(&dir)?;
        sets.push((label, MotionStats::of_set(&set)?));
    }
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    println!(
        "| scenes | frames | moving (≥ {MOVING_SPEED} m/s) | median speed (m/s) | median |acc| \
         (m/s²) | median turn (°/s) | facing > 45° from travel | > 90° |\n| --- | --- | --- | \
         --- | --- | --- | --- | --- |"
    );
    for (label, m) in &sets {
        println!(
            "| {label} | {} | {:.1} % | {:.2} | {:.2} | {:.1} | {:.1} % | {:.1} % |",
            m.speed.len(),
            100.0 * m.share_moving(),
            median(&m.speed),
            median(&m.acceleration),
            median(&m.turn_rate),
            100.0 * m.share_facing_away(45.0),
            100.0 * m.share_facing_away(90.0)
        );
    }
    if let Some(out) = &a.out {
        let refs: Vec<(&str, &MotionStats)> = sets.iter().map(|(l, m)| (l.as_str(), m)).collect();
        vehpose_viz::motion_histograms(&refs, out)?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

fn main() {
    keep_freed_memory();
    let cli = parse_command_line();
    // The viewer's server writes to sockets: a closed connection must not end it.
    #[cfg(feature = "viewer")]
    let serves = matches!(cli.command, Command::View(_));
    #[cfg(not(feature = "viewer"))]
    let serves = false;
    if !serves {
        die_quietly_on_closed_stdout();
    }
    init_logging(cli.verbose);
    if let Err(e) = run(cli) {
        eprintln!("error: {}", error_chain(&e));
        std::process::exit(1);
    }
}

/// The command line, with negative numbers taken as values (`--duration -1` reaches the
/// library's range check and its message, instead of clap's "unexpected argument '-1'").
fn parse_command_line() -> Cli {
    fn negative_numbers_are_values(cmd: clap::Command) -> clap::Command {
        cmd.mut_args(|a| {
            let takes = a.get_action().takes_values();
            a.allow_negative_numbers(takes)
        })
        .mut_subcommands(negative_numbers_are_values)
    }
    let matches = negative_numbers_are_values(Cli::command()).get_matches();
    Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit())
}

/// The error and its causes, outermost first, joined by ": ", leaving out a cause whose
/// text the message already holds (the library's errors print their I/O cause themselves).
fn error_chain(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}

/// Restores the default action of SIGPIPE (Rust ignores it), so that a command whose
/// output is cut short by the reader (`vehpose inspect … | head -1`) ends as `cat` would,
/// instead of panicking on the failed print. Not for `view`, whose server writes to sockets.
fn die_quietly_on_closed_stdout() {
    #[cfg(unix)]
    // SAFETY: called at the start of `main`, before any thread is started; setting a
    // signal's disposition to its default has no other effect on the process.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn init_logging(verbose: u8) {
    let level = match verbose {
        0 => "info",
        1 => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .init();
}

fn run(cli: Cli) -> Result<()> {
    let backend = vehpose_model::Backend::from(cli.backend);
    match cli.command {
        Command::Synth(a) => synth(&a),
        Command::Import(a) => import::import(&a),
        Command::Lift(a) => import::lift(&a),
        Command::RealSet(a) => real_set::real_set(&a),
        Command::Export(a) => export::export(&a),
        Command::Stream(a) => stream::stream(&a, backend),
        Command::Inspect(a) => inspect(&a.path, a.json),
        Command::Motion(a) => motion(&a),
        Command::Resample(a) => resample(&a),
        Command::Segment(a) => segment(&a),
        Command::Stats(a) => stats(&a),
        Command::Model(a) => model(&a),
        Command::Train(a) => training::train(&a, backend),
        Command::Eval(a) => training::eval(&a, backend),
        Command::Grid(a) => training::grid(&a, backend),
        Command::Ablate(a) => training::ablate(&a, backend),
        Command::Compare(a) => training::compare(&a, backend),
        Command::Predict(a) => training::predict(&a, backend),
        Command::Viz(a) => training::viz(&a, backend),
        #[cfg(feature = "viewer")]
        Command::View(a) => view::view(&a, backend),
        Command::Demo(a) => demo::demo(&a, backend),
    }
}

fn synth(a: &SynthArgs) -> Result<()> {
    let cfg = SynthConfig {
        scenes: a.scenes,
        seed: a.seed,
        fps: a.fps,
        duration_s: a.duration,
        pedestrians_per_scene: a.pedestrians,
        noise_m: a.noise,
        dropout_prob: a.dropout,
        crosser_fraction: a.crossers,
        vehicles_per_lane_per_s: a.traffic,
        courteous_prob: a.courteous,
        rolling_prob: a.rolling,
        ..SynthConfig::default()
    };
    cfg.validate()
        .map_err(|e| anyhow::anyhow!(synth_flag_names(&e.to_string())))?;
    let opts = WriteOptions {
        skeleton: a.skeleton.into(),
        ..a.output.write_options()
    };
    run_synth(&cfg, &a.output.out, opts)
}

/// The library's range messages name [`SynthConfig`]'s fields; the user typed flags.
fn synth_flag_names(message: &str) -> String {
    const FLAGS: [(&str, &str); 10] = [
        ("duration_s", "--duration"),
        ("pedestrians_per_scene", "--pedestrians"),
        ("noise_m", "--noise"),
        ("dropout_prob", "--dropout"),
        ("crosser_fraction", "--crossers"),
        ("vehicles_per_lane_per_s", "--traffic"),
        ("courteous_prob", "--courteous"),
        ("rolling_prob", "--rolling"),
        ("scenes", "--scenes"),
        ("fps", "--fps"),
    ];
    let mut out = message.to_string();
    for (field, flag) in FLAGS {
        out = out.replace(&format!(": {field} "), &format!(": {flag} "));
    }
    out
}

/// Generates the synthetic scene set `cfg` into `out` and prints its interaction statistics.
fn run_synth(cfg: &SynthConfig, out: &Path, opts: WriteOptions) -> Result<()> {
    let t0 = Instant::now();
    let stats = generate_set(cfg, out, opts)
        .with_context(|| format!("generating synthetic scenes into {}", out.display()))?;
    println!(
        "wrote {} synthetic scenes ({} s each at {} fps, seed {}) to {} in {:.1} s",
        cfg.scenes,
        cfg.duration_s,
        cfg.fps,
        cfg.seed,
        out.display(),
        t0.elapsed().as_secs_f64()
    );
    println!("{stats}");
    Ok(())
}

fn inspect(path: &Path, json: bool) -> Result<()> {
    let set = SceneSet::open(path)?;
    let summary = summarize(&set)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("{summary}");
    }
    Ok(())
}

fn resample(a: &ResampleArgs) -> Result<()> {
    let set = SceneSet::open(&a.scenes)?;
    let opts = ResampleOptions {
        fps: a.fps,
        max_gap_s: a.max_gap,
    };
    let t0 = Instant::now();
    let manifest = resample_set(&set, &opts, &a.output.out, a.output.write_options())?;
    println!(
        "resampled {} scenes to {} Hz into {} in {:.1} s",
        manifest.scenes.len(),
        a.fps,
        a.output.out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

#[derive(Args, Debug)]
struct SegmentArgs {
    /// Input scene set.
    #[arg(long)]
    scenes: PathBuf,
    /// Output folder for the sample sets.
    #[arg(long)]
    out: PathBuf,
    /// Protocol: frame rate and window lengths.
    #[arg(long, value_enum, default_value = "paper")]
    protocol: options::ProtocolArg,
    /// Frames between window starts (default: the window length, non-overlapping).
    #[arg(long)]
    stride: Option<usize>,
    /// Keep a pedestrian group when R (paper Eq. 1) is below this, metres.
    #[arg(long, default_value_t = protocol::GROUP_RADIUS_M)]
    group_radius: f64,
    /// Vehicle selection threshold th, metres.
    #[arg(long, default_value_t = protocol::VEHICLE_RADIUS_M)]
    vehicle_radius: f64,
    /// Largest group size N_p.
    #[arg(long, default_value_t = protocol::MAX_PEDS)]
    max_peds: usize,
    /// Largest vehicle count K.
    #[arg(long, default_value_t = protocol::MAX_VEHICLES)]
    max_vehicles: usize,
    /// Seed of the split by scene.
    #[arg(long, default_value_t = SegmentSetOptions::default().split_seed)]
    split_seed: u64,
    /// Fractions of scenes in train and validation (the rest is test).
    #[arg(long, value_delimiter = ',', default_values_t = SegmentSetOptions::default().split_fractions)]
    split: Vec<f64>,
    /// Replace an existing output folder.
    #[arg(long)]
    overwrite: bool,
    /// Only count the samples (segmentation.json for `stats`); write no sample set.
    #[arg(long)]
    counts_only: bool,
    /// Skip the check of the scene set's content hash (one more read of every file; on by
    /// default, because a flipped byte in a shard otherwise gives other samples silently).
    #[arg(long)]
    no_verify: bool,
    /// The check is the default now; kept so that older command lines still run.
    #[arg(long, hide = true, conflicts_with = "no_verify")]
    verify: bool,
}

#[derive(Args, Debug)]
struct StatsArgs {
    /// A sample folder written by `vehpose segment`.
    #[arg(long)]
    samples: PathBuf,
    /// Where to write table1.md, table1.csv and figure3.png (default: the sample folder).
    #[arg(long)]
    out: Option<PathBuf>,
}

fn segment(a: &SegmentArgs) -> Result<()> {
    let protocol = Protocol::from(a.protocol);
    if a.split.len() != 2 {
        bail!(
            "--split takes two fractions (train, validation), got {:?}",
            a.split
        );
    }
    let mut cfg = SegmentConfig::new(protocol);
    if let Some(s) = a.stride {
        cfg.stride = s;
    }
    cfg.group_radius = a.group_radius;
    cfg.vehicle_radius = a.vehicle_radius;
    cfg.max_peds = a.max_peds;
    cfg.max_vehicles = a.max_vehicles;
    let opts = SegmentSetOptions {
        split_seed: a.split_seed,
        split_fractions: [a.split[0], a.split[1]],
        overwrite: a.overwrite,
        counts_only: a.counts_only,
        ..SegmentSetOptions::default()
    };
    let open = OpenOptions {
        verify_hash: !a.no_verify,
    };
    run_segment(&a.scenes, &open, &cfg, &opts, &a.out)
}

/// Segments the scene set `scenes` (paper §2.2) into the sample sets at `out` and prints
/// Table 1.
fn run_segment(
    scenes: &Path,
    open: &OpenOptions,
    cfg: &SegmentConfig,
    opts: &SegmentSetOptions,
    out: &Path,
) -> Result<()> {
    let set = SceneSet::open_with(scenes, open)?;
    let t0 = Instant::now();
    let report = segment_set(&set, cfg, out, opts)?;
    println!(
        "segmented {} scenes into {} in {:.2} s",
        set.len(),
        out.display(),
        t0.elapsed().as_secs_f64()
    );
    for note in &report.notes {
        println!("note: {note}");
    }
    println!("\n{}", table1_markdown(&report));
    Ok(())
}

fn stats(a: &StatsArgs) -> Result<()> {
    let report = read_report(&a.samples)?;
    let out = a.out.clone().unwrap_or_else(|| a.samples.clone());
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let md = table1_markdown(&report);
    println!("{md}");
    write_file_atomic(&out.join("table1.md"), md.as_bytes())?;
    write_file_atomic(&out.join("table1.csv"), table1_csv(&report).as_bytes())?;
    let fig = out.join("figure3.png");
    vehpose_viz::figure3(&report, &fig)?;
    println!(
        "wrote {}, {} and {}",
        out.join("table1.md").display(),
        out.join("table1.csv").display(),
        fig.display()
    );
    Ok(())
}

fn model(a: &ModelArgs) -> Result<()> {
    use vehpose_model::{ModelConfig, Variant};
    let configs: Vec<ModelConfig> = if let Some(path) = &a.config {
        let cfg = ModelConfig::load(path).with_context(|| format!("reading {}", path.display()))?;
        vec![cfg]
    } else {
        let variants: Vec<Variant> = match a.variant {
            None => Variant::ALL.to_vec(),
            Some(v) => vec![v.into()],
        };
        let Some(grouping) = vehpose_data::CornerGrouping::from_count(a.groups) else {
            bail!("--groups must be 1, 2, 4, 6, 8 or 12, got {}", a.groups);
        };
        variants
            .into_iter()
            .map(|v| {
                let base = match a.protocol {
                    options::ProtocolArg::Paper => ModelConfig::paper(v),
                    options::ProtocolArg::Native10Hz => ModelConfig::native(v),
                    options::ProtocolArg::Skelmo => ModelConfig {
                        skeleton: vehpose_data::Skeleton::Skelmo,
                        ..ModelConfig::paper(v)
                    },
                };
                ModelConfig { grouping, ..base }
            })
            .collect()
    };
    for (i, cfg) in configs.iter().enumerate() {
        if let Err(e) = cfg.validate() {
            bail!("invalid model configuration: {e}");
        }
        if i > 0 {
            println!();
        }
        print!("{}", vehpose_model::summary::summary_for(cfg));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::error_chain;

    /// An I/O error that prints its cause is not printed twice; context above it is kept.
    #[test]
    fn error_chain_prints_each_cause_once() {
        let io = std::io::Error::new(std::io::ErrorKind::AlreadyExists, "not replaced");
        let e = anyhow::Error::new(vehpose_data::Error::io("/x/run", io)).context("training");
        assert_eq!(error_chain(&e), "training: /x/run: not replaced");
    }
}
