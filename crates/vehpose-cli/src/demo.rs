//! `vehpose demo`: the whole chain on built-in synthetic scenes — synth → inspect → segment
//! → stats → train `tbiformer` and `full` → evaluate both beside the baselines → `report.md`
//! with the tables, the loss curves and the figures.

use anyhow::{Context, Result, bail};
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;
use vehpose_data::format::{OpenOptions, WriteOptions};
use vehpose_data::protocol::{Protocol, SegmentConfig};
use vehpose_data::samples::Condition;
use vehpose_data::scene::Split;
use vehpose_data::segment::SegmentSetOptions;
use vehpose_data::staging::write_file_atomic;
use vehpose_data::synth::SynthConfig;
use vehpose_model::Variant;
use vehpose_model::run::{RunSpec, SessionOptions, SpecOverrides, create_run, train_run};

use crate::training::{Progress, history, loss_curve};
use crate::{DemoArgs, StatsArgs};
use vehpose_model::experiments::{EvalFile, EvalOptions, eval_run};

/// The demo's settings (quick: what the tests run).
struct Plan {
    scenes: usize,
    duration: f64,
    /// Share of pedestrians who cross, and vehicle arrivals per lane and second: a busy
    /// shopping street with crosswalks, where a pedestrian's next second often depends on
    /// the traffic (the generator's defaults are 0.45 and 0.2).
    crossers: f64,
    traffic: f64,
    condition: Condition,
    config: &'static str,
}

/// How many test samples the demo's `viewer.html` holds: those where the two networks
/// differ most.
const VIEWER_SAMPLES: usize = 24;

/// The training configuration of the full demo: the small network, a learning rate for a
/// short schedule, and enough epochs for a few minutes per model on 2 cores. The `[model]`
/// switches are what makes the vehicle-conditioned network use its vehicles (issue 13;
/// `vehpose_model::inputs`): both networks see each sample turned to face its pedestrian's
/// direction, with standardised inputs; the vehicle encoder sees where each vehicle is
/// relative to the pedestrian (4 corner groups, the vertical edges), the decoder reads
/// the vehicle tokens, and each decoder query gets the vehicle context (where each vehicle
/// is, how it moves, when and how close it comes; `vehpose_model::inputs::vehicle_context`).
/// `tbiformer` has no vehicle branch, so the vehicle switches do not change it. Both train on the positions' MPJPE with a cosine learning rate: on the demo's
/// samples that took tbiformer's JPE at 1.0 s from 192.8 to 174.8 mm (seed 7), where the
/// constant rate left the validation JPE swinging by 10 % from one epoch to the next.
pub const DEMO_CONFIG: &str = r#"# vehpose demo: a small network trained for a few minutes on a CPU.
preset = "small"

[model]
frame = "facing"
standardize = true
vehicle_input = "relative"
decoder_reads_vehicles = true
vehicle_context = true
grouping = "VerticalEdges"

[train]
learning_rate = 1e-3
lr_schedule = "cosine"
loss = "positions"
batch_size = 32
epochs = 8
rotate = true
max_validation = 512
"#;

/// The paper's form of the vehicle branch in the demo's setting (same frame,
/// standardisation and schedule): the corner-displacement DCT over 12 edge groups, the
/// decoder reading the fused tokens only. For comparisons (`vehpose compare`).
pub const DEMO_PAPER_FORM_CONFIG: &str = r#"# vehpose demo, the paper's vehicle branch: DCT of corner displacements, 12 edge groups.
preset = "small"

[model]
frame = "facing"
standardize = true
vehicle_input = "paper"
decoder_reads_vehicles = false
grouping = "Edges"

[train]
learning_rate = 1e-3
lr_schedule = "cosine"
loss = "positions"
batch_size = 32
epochs = 8
rotate = true
max_validation = 512
"#;

/// The quick demo's configuration (the tests): a tiny network and a few batches.
const QUICK_CONFIG: &str = r#"# vehpose demo --quick: a tiny network, a few batches, to check the chain end to end.
preset = "tiny"

[model]
frame = "facing"
standardize = true
vehicle_input = "relative"
decoder_reads_vehicles = true
vehicle_context = true
grouping = "VerticalEdges"

[train]
learning_rate = 1e-3
lr_schedule = "cosine"
loss = "positions"
batch_size = 16
epochs = 2
max_batches = 3
max_validation = 64
"#;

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

pub fn demo(a: &DemoArgs) -> Result<()> {
    check_demo_folder(&a.out, a.overwrite)?;
    let t_start = Instant::now();
    let plan = if a.quick {
        Plan {
            scenes: 6,
            duration: 9.0,
            crossers: 0.7,
            traffic: 0.3,
            condition: Condition { np: 1, k: 1 },
            config: QUICK_CONFIG,
        }
    } else {
        Plan {
            scenes: 64,
            duration: 17.0,
            crossers: 0.7,
            traffic: 0.3,
            condition: Condition { np: 1, k: 2 },
            config: DEMO_CONFIG,
        }
    };
    std::fs::create_dir_all(&a.out)?;
    write_file_atomic(
        &a.out.join(DEMO_MARKER),
        b"This folder holds the outputs of `vehpose demo`, which may replace them.\n",
    )?;
    let scenes_dir = a.out.join("scenes");
    println!(
        "== vehpose demo: synthetic scenes → {}",
        scenes_dir.display()
    );
    let synth = SynthConfig {
        scenes: plan.scenes,
        seed: a.seed,
        fps: 10.0,
        duration_s: plan.duration,
        crosser_fraction: plan.crossers,
        vehicles_per_lane_per_s: plan.traffic,
        ..SynthConfig::default()
    };
    let write = WriteOptions {
        scenes_per_shard: 16,
        overwrite: true,
    };
    crate::run_synth(&synth, &scenes_dir, write)?;
    println!("\n== inspect {}", scenes_dir.display());
    crate::inspect(&scenes_dir, false)?;
    let samples_dir = a.out.join("samples");
    println!(
        "\n== segment (native 10 Hz protocol: 2 s observed, 1 s forecast) → {}",
        samples_dir.display()
    );
    let mut segment = SegmentConfig::new(Protocol::native10hz());
    segment.stride = 5;
    let opts = SegmentSetOptions {
        overwrite: true,
        ..SegmentSetOptions::default()
    };
    crate::run_segment(
        &scenes_dir,
        &OpenOptions::default(),
        &segment,
        &opts,
        &samples_dir,
    )?;
    println!("== stats");
    crate::stats(&StatsArgs {
        samples: samples_dir.clone(),
        out: None,
    })?;

    let config_path = a.out.join("demo.toml");
    write_file_atomic(&config_path, plan.config.as_bytes())?;
    if !a.quick {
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
        println!(
            "\n== train {} on {} → {}",
            variant.name(),
            plan.condition,
            run.display()
        );
        let spec = RunSpec::resolve(
            &samples_dir,
            plan.condition,
            variant,
            Some(&config_path),
            &SpecOverrides {
                seed: Some(a.seed),
                ..SpecOverrides::default()
            },
        )?;
        create_run(&run, &spec, true)?;
        let t0 = Instant::now();
        train_run(
            &run,
            &vehpose_model::training_device(),
            &SessionOptions::default(),
            &mut Progress::new(&run, variant.name(), false),
        )?;
        train_seconds.push((variant.name(), t0.elapsed().as_secs_f64()));
        println!("\n== eval {} on the test split", variant.name());
        let file = eval_run(&run, &EvalOptions::default())?;
        println!("{}", file.markdown());
        curves.push(loss_curve(variant.name(), &history(&run)?));
        evals.push(file);
    }
    let figure = a.out.join("figure5.png");
    let tbi_run = a.out.join("runs").join("tbiformer");
    let full_run = a.out.join("runs").join("full");
    // The samples where the two networks differ most: Figure 5 shows the first, the grid
    // four, the viewer all of them.
    let (indices, scenes) = vehpose_model::scene_forecast::forecast_scenes(
        &full_run,
        Some(&tbi_run),
        Split::Test,
        &vehpose_model::scene_forecast::Pick::MostDifferent(VIEWER_SAMPLES),
    )?;
    vehpose_viz::figure5(&scenes[0], &figure)?;
    let grid = a.out.join("figure5_grid.png");
    vehpose_viz::figure5_grid(&scenes[..scenes.len().min(4)], &grid)?;
    #[cfg(feature = "viewer")]
    crate::view::write_viewer(
        &full_run,
        Some(&tbi_run),
        Split::Test,
        &indices,
        &scenes,
        &a.out.join("viewer.html"),
    )?;
    #[cfg(not(feature = "viewer"))]
    let _ = indices;
    let curves_path = a.out.join("loss_curves.png");
    vehpose_viz::loss_curves(&curves, "demo: tbiformer vs full", &curves_path)?;
    let report = report(
        a,
        &plan,
        &evals,
        &train_seconds,
        t_start.elapsed().as_secs_f64(),
    )?;
    let report_path = a.out.join("report.md");
    write_file_atomic(&report_path, report.as_bytes())?;
    println!(
        "\n== report: {} ({:.0} s in all)",
        report_path.display(),
        t_start.elapsed().as_secs_f64()
    );
    Ok(())
}

fn rel(path: &Path, base: &Path) -> String {
    path.strip_prefix(base)
        .unwrap_or(path)
        .display()
        .to_string()
}

fn report(
    a: &DemoArgs,
    plan: &Plan,
    evals: &[EvalFile],
    train_seconds: &[(&str, f64)],
    total: f64,
) -> Result<String> {
    let [tbi, full] = evals else {
        bail!("the demo trains two models");
    };
    let mut s = String::new();
    writeln!(
        s,
        "# vehpose demo report\n\n{} synthetic scenes of {} s at 10 Hz (seed {}; a busy street: {:.0} % of \
         the pedestrians cross, {} vehicles per lane and second), segmented with the \
         native 10 Hz protocol (2 s observed, 1 s forecast, stride 0.5 s), split by scene 70 / 15 / 15 %. \
         Both networks were trained on {} with `demo.toml` and evaluated on the test split \
         ({} samples); the best epoch on validation was kept. Total time {:.0} s.\n",
        plan.scenes,
        plan.duration,
        a.seed,
        100.0 * plan.crossers,
        plan.traffic,
        plan.condition,
        full.evaluation.samples,
        total
    )?;
    for (name, secs) in train_seconds {
        writeln!(s, "- training {name}: {secs:.0} s")?;
    }
    let rows = vec![
        ("tbiformer (pedestrians only)", &tbi.evaluation.model),
        ("full (ours)", &full.evaluation.model),
        ("zero velocity", &full.evaluation.zero_velocity),
        ("constant velocity", &full.evaluation.constant_velocity),
    ];
    writeln!(
        s,
        "\n{}",
        vehpose_model::eval::evaluation_markdown("Test errors (mm); bold is best", &rows)
    )?;
    let last =
        |r: &vehpose_data::metrics::MetricReport| r.horizons.last().map_or(f64::NAN, |h| h.jpe);
    let (t, f, cv) = (
        last(&tbi.evaluation.model),
        last(&full.evaluation.model),
        last(&full.evaluation.constant_velocity),
    );
    writeln!(
        s,
        "JPE at 1.0 s: full {f:.1} mm, tbiformer {t:.1} mm ({:+.1} %), constant velocity {cv:.1} mm.\n",
        100.0 * (f - t) / t
    )?;
    if let (Some(rt), Some(rf)) = (&tbi.reliance, &full.reliance) {
        writeln!(
            s,
            "## Where vehicles matter\n\nJPE at 1.0 s (mm) per subset of the test samples, and how far \
             full's forecasts move when every sample gets another sample's vehicles (kept where \
             they were relative to its pedestrians), when its vehicles are removed, or moved \
             42 m away (`vehpose eval` reports this for every run). One training seed: \
             `vehpose compare` repeats it over seeds with paired intervals.\n"
        )?;
        writeln!(
            s,
            "| subset | samples | tbiformer | full | full vs tbiformer | full, vehicles swapped | moved (mm) |\n| --- | --- | --- | --- | --- | --- | --- |"
        )?;
        for (st, sf) in rt.subsets.iter().zip(&rf.subsets) {
            let (jt, jf) = (last(&st.model), last(&sf.model));
            let swap = sf
                .counterfactuals
                .iter()
                .find(|c| c.counterfactual == vehpose_model::reliance::Counterfactual::Swapped);
            writeln!(
                s,
                "| {} | {} | {jt:.1} | {jf:.1} | {:+.1} % | {} | {} |",
                sf.subset.name(),
                sf.samples,
                100.0 * (jf - jt) / jt,
                swap.map_or("–".into(), |c| format!("{:.1}", last(&c.metrics))),
                swap.map_or("–".into(), |c| format!("{:.1}", c.change_mm)),
            )?;
        }
        writeln!(
            s,
            "\n{}\n{}",
            rf.markdown("Vehicle reliance of full"),
            rt.markdown("Vehicle reliance of tbiformer (no vehicle branch: exactly 0)")
        )?;
    }
    writeln!(
        s,
        "## Forecasts (Figure 5)\n\nThe test sample where full and tbiformer differ most at 1.0 s \
         (ground truth green, tbiformer blue, full red, vehicles black; `vehpose viz`), then the \
         four such samples:\n\n![figure 5](figure5.png)\n\n![figure 5 grid](figure5_grid.png)\n\n\
         {}\n\n\
         ## Learning curves\n\n![loss curves](loss_curves.png)\n\n## Samples per condition (Table 1, Figure 3)\n\n![figure 3]({})\n",
        if cfg!(feature = "viewer") {
            format!(
                "[viewer.html](viewer.html) plays the {VIEWER_SAMPLES} samples where they differ \
                 most in 3D in a browser (`vehpose view`; the file works offline)."
            )
        } else {
            "(This vehpose was built without the `viewer` feature: no viewer.html.)".to_string()
        },
        rel(&a.out.join("samples").join("figure3.png"), &a.out)
    )?;
    let table1 =
        std::fs::read_to_string(a.out.join("samples").join("table1.md")).unwrap_or_default();
    writeln!(s, "{table1}")?;
    writeln!(
        s,
        "## Files\n\n- runs: `runs/tbiformer`, `runs/full` (checkpoints, `metrics.jsonl`, `loss.png`, `eval-test.json`)\n- samples: `samples/` (Table 1, Figure 3)\n- scenes: `scenes/`"
    )?;
    Ok(s)
}
