//! `vehpose demo`: the whole chain on built-in synthetic scenes — synth → inspect → segment
//! → stats → train `tbiformer` and `full` → evaluate both beside the baselines → `report.md`
//! with the tables, the loss curves and the figures.

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use std::time::Instant;
use vehpose_data::format::SceneSet;
use vehpose_data::format::write_scenes;
use vehpose_data::format::{OpenOptions, WriteOptions};
use vehpose_data::import::bvh::BvhOptions;
use vehpose_data::lift::{LiftReport, MotionLibrary, rebody_training_scenes};
use vehpose_data::motion_stats::MotionStats;
use vehpose_data::real_set::{
    DEFAULT_REAL_DIR, RealSetOptions, SAMPLES_DIR, SCENES_DIR, build_real_set, other_motion,
};
use vehpose_data::scene::Split;
use vehpose_data::segment::SegmentSetOptions;
use vehpose_data::staging::write_file_atomic;
use vehpose_model::demo::{
    DEMO_PAPER_FORM_CONFIG, DemoOutcome, DemoPlan, MOTION_FIGURE, RealRows, VIEWER_SAMPLES,
    report_markdown,
};
use vehpose_model::experiments::{EvalFile, EvalOptions, eval_run};
use vehpose_model::run::{RunSpec, SessionOptions, SpecOverrides, create_run, train_run};
use vehpose_model::{Backend, Variant};

use crate::training::{Progress, history, loss_curve};
use crate::{DemoArgs, StatsArgs, options};

/// The file that marks a folder as a demo's output, so that a demo run again over it
/// replaces its own outputs without `--overwrite`.
const DEMO_MARKER: &str = ".vehpose-demo";

/// Refuses an output folder that holds anything but an earlier demo's outputs, unless
/// `overwrite` (then only the demo's own files and folders in it are replaced).
fn check_demo_folder(out: &Path, overwrite: bool) -> Result<()> {
    if !out.exists() {
        return Ok(());
    }
    if !out.is_dir() {
        bail!("{} exists and is not a folder", out.display());
    }
    let earlier_demo = out.join(DEMO_MARKER).is_file();
    let empty = std::fs::read_dir(out)
        .with_context(|| format!("reading {}", out.display()))?
        .next()
        .is_none();
    if !(earlier_demo || empty || overwrite) {
        bail!(
            "{} already holds files that an earlier demo did not write; choose another --out, \
             or pass --overwrite to replace the demo's outputs in it (scenes/, samples/, runs/, \
             the report and figures; other files stay)",
            out.display()
        );
    }
    Ok(())
}

/// Runs the demo: the data (synth → inspect → segment → stats), both trainings with their
/// evaluations, the figures and the viewer, then `report.md`.
pub fn demo(a: &DemoArgs, backend: Backend) -> Result<()> {
    check_demo_folder(&a.out, a.overwrite)?;
    let t_start = Instant::now();
    let plan = if a.quick {
        DemoPlan::quick()
    } else {
        DemoPlan::full()
    };
    std::fs::create_dir_all(&a.out)?;
    write_file_atomic(
        &a.out.join(DEMO_MARKER),
        b"This folder holds the outputs of `vehpose demo`, which may replace them.\n",
    )?;
    let real_dir = real_folder(a);
    let (samples_dir, bodies) = demo_data(a, &plan, real_dir.as_ref().ok())?;
    let config_path = a.out.join("demo.toml");
    write_file_atomic(&config_path, plan.config.as_bytes())?;
    if !plan.quick {
        write_file_atomic(
            &a.out.join("demo-paper-form.toml"),
            DEMO_PAPER_FORM_CONFIG.as_bytes(),
        )?;
    }
    let mut evals: Vec<EvalFile> = Vec::new();
    let mut curves = Vec::new();
    let mut train_seconds = Vec::new();
    for variant in [Variant::Tbiformer, Variant::Full] {
        let run = a.out.join("runs").join(variant.name());
        let t0 = Instant::now();
        let file =
            train_and_evaluate(a, &plan, &samples_dir, &config_path, variant, &run, backend)?;
        train_seconds.push((variant.name(), t0.elapsed().as_secs_f64()));
        curves.push(loss_curve(variant.name(), &history(&run)?));
        evals.push(file);
    }
    let real = match &real_dir {
        Ok(dir) => demo_real(a, dir, &evals, backend)?,
        Err(why) => DemoReal::Absent(why.clone()),
    };
    demo_figures(&a.out, backend)?;
    let curves_path = a.out.join("loss_curves.png");
    vehpose_viz::loss_curves(&curves, "demo: tbiformer vs full", &curves_path)?;
    let [tbiformer, full] = &evals[..] else {
        bail!("the demo trains two models");
    };
    let table1 =
        std::fs::read_to_string(a.out.join("samples").join("table1.md")).unwrap_or_default();
    let report = report_markdown(
        &plan,
        &DemoOutcome {
            seed: a.seed,
            tbiformer,
            full,
            train_seconds: &train_seconds,
            total_seconds: t_start.elapsed().as_secs_f64(),
            viewer: cfg!(feature = "viewer"),
            table1: &table1,
            training_bodies: &bodies,
            real: match &real {
                DemoReal::Absent(why) => RealRows::Absent(why),
                DemoReal::Evaluated {
                    source,
                    tbiformer,
                    full,
                    facing_away,
                } => RealRows::Evaluated {
                    source,
                    tbiformer: tbiformer.as_ref(),
                    full: full.as_ref(),
                    facing_away: *facing_away,
                },
            },
        },
    );
    let report_path = a.out.join("report.md");
    write_file_atomic(&report_path, report.as_bytes())?;
    println!(
        "\n== report: {} ({:.0} s in all)",
        report_path.display(),
        t_start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The demo's data: synthetic scenes, inspected; with motion capture of other people than
/// the real set's bodies under the real data folder (`real_set::other_motion`), a
/// re-bodied copy of each training scene beside it (`scenes-train/`; issue 29: bodies like
/// the lifted real ones); segmented with the native 10 Hz protocol, and their statistics.
/// Returns the samples folder and what the training bodies were.
fn demo_data(
    a: &DemoArgs,
    plan: &DemoPlan,
    real_dir: Option<&PathBuf>,
) -> Result<(PathBuf, String)> {
    let scenes_dir = a.out.join("scenes");
    println!(
        "== vehpose demo: synthetic scenes → {}",
        scenes_dir.display()
    );
    let write = WriteOptions {
        overwrite: true,
        skeleton: a.skeleton.into(),
        ..WriteOptions::default()
    };
    crate::run_synth(&plan.synth_config(a.seed), &scenes_dir, write.clone())?;
    println!("\n== inspect {}", scenes_dir.display());
    crate::inspect(&scenes_dir, false)?;
    let motion = match real_dir {
        Some(dir) => other_motion(dir)?,
        None => Vec::new(),
    };
    let (segmented, bodies) = if motion.is_empty() || a.skeleton != options::SkeletonArg::Mrt {
        (scenes_dir.clone(), "the synthetic bodies only".to_string())
    } else {
        let train_dir = a.out.join("scenes-train");
        let names: Vec<String> = motion
            .iter()
            .map(|m| {
                m.file_name()
                    .unwrap_or_default()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        println!(
            "\n== training scenes with motion-capture bodies ({}) → {}",
            names.join(", "),
            train_dir.display()
        );
        let lib = MotionLibrary::build(&motion, &BvhOptions::default())?;
        let split = SegmentSetOptions::default();
        let mut report = LiftReport::default();
        let synthetic = SceneSet::open(&scenes_dir)?;
        let scenes = rebody_training_scenes(
            &synthetic,
            &lib,
            split.split_seed,
            split.split_fractions,
            &mut report,
        )?;
        write_scenes(&train_dir, &scenes, write)?;
        println!(
            "{} training scenes re-bodied: {} pedestrians, {} walking and {} standing frames",
            scenes.len() - synthetic.len(),
            report.pedestrians,
            report.walking_frames,
            report.standing_frames
        );
        (
            train_dir,
            format!(
                "the synthetic bodies and, in a copy of each training scene, motion-capture \
                 bodies on the same tracks ({}; `vehpose lift --rebody train`)",
                names.join(", ")
            ),
        )
    };
    let samples_dir = a.out.join("samples");
    println!(
        "\n== segment (native 10 Hz protocol: 2 s observed, 1 s forecast) → {}",
        samples_dir.display()
    );
    let opts = SegmentSetOptions {
        overwrite: true,
        ..SegmentSetOptions::default()
    };
    crate::run_segment(
        &segmented,
        &OpenOptions::default(),
        &plan.segment_config(),
        &opts,
        &samples_dir,
    )?;
    println!("== stats");
    crate::stats(&StatsArgs {
        samples: samples_dir.clone(),
        out: None,
    })?;
    Ok((samples_dir, bodies))
}

/// The demo's real-data step: what its report says of the real set.
enum DemoReal {
    Absent(String),
    Evaluated {
        source: String,
        tbiformer: Box<EvalFile>,
        full: Box<EvalFile>,
        facing_away: [f64; 2],
    },
}

/// The real data folder of the demo (`--real`, or the default folder when it exists), or
/// why there is none.
fn real_folder(a: &DemoArgs) -> std::result::Result<PathBuf, String> {
    match &a.real {
        _ if a.no_real => Err("`--no-real` was given".into()),
        _ if a.skeleton != options::SkeletonArg::Mrt => Err(
            "the real set's lifted bodies are in the SPEC §1 (MRT) skeleton and these \
             networks read Waymo-3DSkelMo's joints"
                .into(),
        ),
        Some(dir) => Ok(dir.clone()),
        None if Path::new(DEFAULT_REAL_DIR).is_dir() => Ok(DEFAULT_REAL_DIR.into()),
        None => Err(format!(
            "no real data at {DEFAULT_REAL_DIR} (give `--real DIR`)"
        )),
    }
}

/// Builds the real evaluation set into `out/real` from `dir`, scores both trained networks
/// on it (`eval-test-real.json` in their runs) and draws the synthetic and real
/// pedestrians' motion side by side.
fn demo_real(a: &DemoArgs, dir: &Path, evals: &[EvalFile], backend: Backend) -> Result<DemoReal> {
    let out = a.out.join("real");
    println!(
        "\n== real set from {} → {} (never trained on)",
        dir.display(),
        out.display()
    );
    let report = build_real_set(
        &RealSetOptions {
            overwrite: true,
            ..RealSetOptions::new(dir)
        },
        &out,
    )
    .with_context(|| format!("building the real set from {}", dir.display()))?;
    print!("{report}");
    let opts = EvalOptions {
        samples: Some(out.join(SAMPLES_DIR)),
        tag: "-real".into(),
        ..EvalOptions::default()
    };
    let mut files = Vec::new();
    for file in evals {
        println!("\n== eval {} on the real set", file.variant);
        let real = eval_run(&file.run, &opts, &backend.inference_device()?)?;
        println!("{}", real.markdown());
        files.push(real);
    }
    let synthetic = MotionStats::of_set(&SceneSet::open(&a.out.join("scenes"))?)?;
    let real_motion = MotionStats::of_set(&SceneSet::open(&out.join(SCENES_DIR))?)?;
    vehpose_viz::motion_histograms(
        &[("synthetic", &synthetic), ("real (lifted)", &real_motion)],
        &a.out.join(MOTION_FIGURE),
    )?;
    let [tbiformer, full]: [EvalFile; 2] = files
        .try_into()
        .map_err(|_| anyhow::anyhow!("the demo trains two models"))?;
    Ok(DemoReal::Evaluated {
        facing_away: [&synthetic, &real_motion].map(|m| m.share_facing_away(90.0)),
        source: format!(
            "{} ({} logs: {})",
            dir.display(),
            report.logs.len(),
            report.log_names().join(", ")
        ),
        tbiformer: Box::new(tbiformer),
        full: Box::new(full),
    })
}

/// Trains one of the demo's networks into `run` and evaluates it on the test split.
fn train_and_evaluate(
    a: &DemoArgs,
    plan: &DemoPlan,
    samples_dir: &Path,
    config_path: &Path,
    variant: Variant,
    run: &Path,
    backend: Backend,
) -> Result<EvalFile> {
    println!(
        "\n== train {} on {} → {}",
        variant.name(),
        plan.condition,
        run.display()
    );
    let spec = RunSpec::resolve(
        samples_dir,
        plan.condition,
        variant,
        Some(config_path),
        &SpecOverrides {
            seed: Some(a.seed),
            ..SpecOverrides::default()
        },
    )?;
    create_run(run, &spec, true)?;
    train_run(
        run,
        &backend.training_device()?,
        &SessionOptions::default(),
        &mut Progress::new(variant.name(), false),
    )?;
    println!("\n== eval {} on the test split", variant.name());
    let file = eval_run(run, &EvalOptions::default(), &backend.inference_device()?)?;
    println!("{}", file.markdown());
    Ok(file)
}

/// Figure 5 (the test sample where the two networks differ most), its grid of four, and
/// the viewer of the [`VIEWER_SAMPLES`] most different samples.
fn demo_figures(out: &Path, backend: Backend) -> Result<()> {
    let tbi_run = out.join("runs").join("tbiformer");
    let full_run = out.join("runs").join("full");
    let (indices, scenes) = vehpose_model::scene_forecast::forecast_scenes(
        &full_run,
        Some(&tbi_run),
        Split::Test,
        &vehpose_model::scene_forecast::Pick::MostDifferent(VIEWER_SAMPLES),
        &backend.inference_device()?,
    )?;
    vehpose_viz::figure5(&scenes[0], &out.join("figure5.png"))?;
    vehpose_viz::figure5_grid(
        &scenes[..scenes.len().min(4)],
        &out.join("figure5_grid.png"),
    )?;
    #[cfg(feature = "viewer")]
    crate::view::write_viewer(
        &full_run,
        Some(&tbi_run),
        Split::Test,
        &indices,
        &scenes,
        &out.join("viewer.html"),
    )?;
    #[cfg(not(feature = "viewer"))]
    let _ = indices;
    Ok(())
}
