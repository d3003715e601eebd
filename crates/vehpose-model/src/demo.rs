//! The demo's plan and report (`vehpose demo`): the synthetic street, the protocol, the
//! condition and the training configurations the demo uses, and the Markdown report that
//! puts `tbiformer` and `full` side by side with the baselines and the vehicle reliance.
//! The CLI runs the chain (synth → segment → train → evaluate → figures) and calls these.

use std::fmt::Write as _;

use vehpose_data::protocol::{Protocol, SegmentConfig};
use vehpose_data::samples::Condition;
use vehpose_data::synth::SynthConfig;

use crate::experiments::EvalFile;

/// How many test samples the demo's `viewer.html` holds: those where the two networks
/// differ most.
pub const VIEWER_SAMPLES: usize = 24;

/// The demo's settings: the synthetic street, the condition and the training
/// configuration (`quick`: what the tests run).
#[derive(Debug, Clone, Copy)]
pub struct DemoPlan {
    /// Number of synthetic scenes.
    pub scenes: usize,
    /// Scene duration (s).
    pub duration: f64,
    /// Share of pedestrians who cross, and vehicle arrivals per lane and second: a busy
    /// shopping street with crosswalks, where a pedestrian's next second often depends on
    /// the traffic (the generator's defaults are 0.45 and 0.2).
    pub crossers: f64,
    /// Vehicle arrivals per lane and second.
    pub traffic: f64,
    /// The condition both networks train on.
    pub condition: Condition,
    /// The training configuration (TOML, as `vehpose train --config` reads it).
    pub config: &'static str,
    /// Whether this is the quick plan (a tiny network, a few batches).
    pub quick: bool,
}

impl DemoPlan {
    /// The full demo: 64 scenes of 17 s, N_p = 1, K = 2, [`DEMO_CONFIG`].
    pub fn full() -> Self {
        DemoPlan {
            scenes: 64,
            duration: 17.0,
            crossers: 0.7,
            traffic: 0.3,
            condition: Condition { np: 1, k: 2 },
            config: DEMO_CONFIG,
            quick: false,
        }
    }

    /// The quick demo (the tests): 6 scenes of 9 s, N_p = 1, K = 1, a tiny network.
    pub fn quick() -> Self {
        DemoPlan {
            scenes: 6,
            duration: 9.0,
            condition: Condition { np: 1, k: 1 },
            config: QUICK_CONFIG,
            quick: true,
            ..Self::full()
        }
    }

    /// The synthetic scenes of the plan at 10 Hz.
    pub fn synth_config(&self, seed: u64) -> SynthConfig {
        SynthConfig {
            scenes: self.scenes,
            seed,
            fps: 10.0,
            duration_s: self.duration,
            crosser_fraction: self.crossers,
            vehicles_per_lane_per_s: self.traffic,
            ..SynthConfig::default()
        }
    }

    /// The native 10 Hz protocol with a window every 0.5 s.
    pub fn segment_config(&self) -> SegmentConfig {
        let mut segment = SegmentConfig::new(Protocol::native10hz());
        segment.stride = 5;
        segment
    }
}

/// The training configuration of the full demo: the small network, a learning rate for a
/// short schedule, and enough epochs for a few minutes per model on 2 cores. The `[model]`
/// switches are what makes the vehicle-conditioned network use its vehicles (issue 13;
/// `vehpose_model::inputs`): both networks see each sample turned to face its pedestrian's
/// direction when it moves and unturned when it stands (`facing-moving`: the plain facing
/// frame sent real standing pedestrians walking; issue 29), with standardised inputs; the vehicle encoder sees where each vehicle is
/// relative to the pedestrian (4 corner groups, the vertical edges), the decoder reads
/// the vehicle tokens, and each decoder query gets the vehicle context (where each vehicle
/// is, how it moves, when and how close it comes; `vehpose_model::inputs::vehicle_context`).
/// `tbiformer` has no vehicle branch, so the vehicle switches do not change it. Both train on the positions' MPJPE with a cosine learning rate: on the demo's
/// samples that took tbiformer's JPE at 1.0 s from 192.8 to 174.8 mm (seed 7), where the
/// constant rate left the validation JPE swinging by 10 % from one epoch to the next.
pub const DEMO_CONFIG: &str = r#"# vehpose demo: a small network trained for a few minutes on a CPU.
preset = "small"

[model]
frame = "facing-moving"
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
frame = "facing-moving"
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
pub const QUICK_CONFIG: &str = r#"# vehpose demo --quick: a tiny network, a few batches, to check the chain end to end.
preset = "tiny"

[model]
frame = "facing-moving"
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

/// The figure of the synthetic and the real pedestrians' motion (speed, acceleration,
/// turn rate, facing against travel) in the demo's folder.
pub const MOTION_FIGURE: &str = "motion_histograms.png";

/// What the demo measured, for its report.
#[derive(Debug, Clone, Copy)]
pub struct DemoOutcome<'a> {
    /// The scenes' seed.
    pub seed: u64,
    /// The test evaluations of `tbiformer` and `full`.
    pub tbiformer: &'a EvalFile,
    /// See `tbiformer`.
    pub full: &'a EvalFile,
    /// Training time per network (s).
    pub train_seconds: &'a [(&'a str, f64)],
    /// Time of the whole demo (s).
    pub total_seconds: f64,
    /// Whether `viewer.html` was written.
    pub viewer: bool,
    /// Table 1 of the samples (Markdown), empty when absent.
    pub table1: &'a str,
    /// What bodies the networks trained on (one phrase).
    pub training_bodies: &'a str,
    /// Both networks on the real set (`vehpose real-set`), or why there is none.
    pub real: RealRows<'a>,
}

/// The demo report's real-data rows: the demo's two networks on a real evaluation set
/// (real pedestrian and vehicle tracks with motion-capture bodies, never trained on).
#[derive(Debug, Clone, Copy)]
pub enum RealRows<'a> {
    /// No real set: why (no real data found, or the user asked for none).
    Absent(&'a str),
    /// The evaluations on the real set's test split, and what it was built from.
    Evaluated {
        /// The logs and motion capture the set was built from (one line).
        source: &'a str,
        tbiformer: &'a EvalFile,
        full: &'a EvalFile,
        /// Share of the moving frames whose body faces more than 90° away from its travel,
        /// in the synthetic scenes and in the real ones ([`MOTION_FIGURE`]).
        facing_away: [f64; 2],
    },
}

/// Both networks' errors beside the two baselines (those of `full`'s evaluation: the same
/// samples), as a Markdown table.
fn both_networks_table(title: &str, tbi: &EvalFile, full: &EvalFile) -> String {
    let rows = vec![
        ("tbiformer (pedestrians only)", &tbi.evaluation.model),
        ("full (ours)", &full.evaluation.model),
        ("zero velocity", &full.evaluation.zero_velocity),
        ("constant velocity", &full.evaluation.constant_velocity),
    ];
    crate::eval::evaluation_markdown(title, &rows)
}

/// The report's section on the real set: the same table as the synthetic test's, then
/// FDE against constant velocity (issue 29: on real tracks the pelvis is where a network
/// trained on synthetic scenes can fall behind the simplest baseline).
fn write_real_rows(s: &mut String, real: &RealRows) -> std::fmt::Result {
    writeln!(s, "## Real tracks (never trained on)\n")?;
    let (source, tbi, full, facing_away) = match real {
        RealRows::Absent(why) => return writeln!(s, "No real-data rows: {why}.\n"),
        RealRows::Evaluated {
            source,
            tbiformer,
            full,
            facing_away,
        } => (source, tbiformer, full, facing_away),
    };
    writeln!(
        s,
        "The demo's networks, trained on synthetic scenes only (never on these logs), on the real set \
         (`vehpose real-set`: {source}; {} samples of {}).\n",
        full.evaluation.samples, full.condition
    )?;
    writeln!(
        s,
        "{}",
        both_networks_table("Real-track errors (mm); bold is best", tbi, full)
    )?;
    let fde =
        |r: &vehpose_data::metrics::MetricReport| r.horizons.last().map_or(f64::NAN, |h| h.fde);
    let cv = fde(&full.evaluation.constant_velocity);
    let pct = |v: f64| 100.0 * (v / cv - 1.0);
    let (t, f) = (fde(&tbi.evaluation.model), fde(&full.evaluation.model));
    writeln!(
        s,
        "FDE (pelvis) at the last horizon against constant velocity's {cv:.1} mm: tbiformer \
         {t:.1} mm ({:+.1} %), full {f:.1} mm ({:+.1} %).\n",
        pct(t),
        pct(f)
    )?;
    writeln!(
        s,
        "How the pedestrians move in the synthetic scenes and in the real ones (moving \
         bodies facing more than 90° away from their travel: {:.1} % synthetic, {:.1} % \
         real):\n\n![motion histograms]({MOTION_FIGURE})\n",
        100.0 * facing_away[0],
        100.0 * facing_away[1]
    )
}

/// The demo's `report.md`: the test errors of both networks beside the baselines, the
/// per-subset JPE at 1.0 s with the vehicle reliance, the figures and Table 1.
pub fn report_markdown(plan: &DemoPlan, o: &DemoOutcome) -> String {
    let (tbi, full) = (o.tbiformer, o.full);
    let mut s = String::new();
    write_report(&mut s, plan, o, tbi, full).expect("writing to a String cannot fail");
    s
}

fn write_report(
    s: &mut String,
    plan: &DemoPlan,
    o: &DemoOutcome,
    tbi: &EvalFile,
    full: &EvalFile,
) -> std::fmt::Result {
    writeln!(
        s,
        "# vehpose demo report\n\n{} synthetic scenes of {} s at 10 Hz (seed {}; a busy street: {:.0} % of \
         the pedestrians cross, {} vehicles per lane and second), segmented with the \
         native 10 Hz protocol (2 s observed, 1 s forecast, stride 0.5 s), split by scene 70 / 15 / 15 %. \
         Both networks were trained on {} with `demo.toml` and evaluated on the test split \
         ({} samples); the best epoch on validation was kept. Total time {:.0} s.\n",
        plan.scenes,
        plan.duration,
        o.seed,
        100.0 * plan.crossers,
        plan.traffic,
        plan.condition,
        full.evaluation.samples,
        o.total_seconds
    )?;
    writeln!(s, "Training bodies: {}.\n", o.training_bodies)?;
    for (name, secs) in o.train_seconds {
        writeln!(s, "- training {name}: {secs:.0} s")?;
    }
    writeln!(
        s,
        "\n{}",
        both_networks_table("Test errors (mm); bold is best", tbi, full)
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
    write_real_rows(s, &o.real)?;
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
                .find(|c| c.counterfactual == crate::reliance::Counterfactual::Swapped);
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
        let changes = rf
            .subsets
            .iter()
            .find(|x| x.subset == vehpose_data::subsets::Subset::SpeedChange)
            .map_or(0, |x| x.samples);
        if rf.subsets.iter().any(|x| x.effect.is_some()) {
            writeln!(
                s,
                "\n### Where the vehicles cause the motion\n\nThe generator replays every scene \
                 without its vehicles from each sample's last observed frame: a sample is \
                 *vehicle-caused* when a pedestrian's pelvis at 1.0 s would then be ≥ {:.2} m \
                 elsewhere, *vehicle-free* when every pelvis would be within {:.2} m \
                 (`vehpose_data::subsets`). Shares of the test samples and of the speed-change \
                 subset ({changes} samples):\n\n| subset | samples | share of all | share of \
                 speed-change |\n| --- | --- | --- | --- |",
                vehpose_data::subsets::VEHICLE_CAUSED_M,
                vehpose_data::subsets::VEHICLE_FREE_M
            )?;
            let all = full.evaluation.samples.max(1) as f64;
            for x in &rf.subsets {
                writeln!(
                    s,
                    "| {} | {} | {:.1} % | {:.1} % |",
                    x.subset.name(),
                    x.samples,
                    100.0 * x.samples as f64 / all,
                    100.0 * x.speed_change as f64 / changes.max(1) as f64
                )?;
            }
            writeln!(
                s,
                "\nCounterfactual accuracy — does full predict what its vehicles do? Its \
                 predicted effect (forecast with minus without the vehicles) against the true \
                 one, at 1.0 s; tbiformer predicts none:\n\n| subset | samples | full's \
                 effect error (mm) | tbiformer's (no effect, mm) | relative | correlation |\n\
                 | --- | --- | --- | --- | --- | --- |"
            )?;
            for x in &rf.subsets {
                if let Some(e) = &x.effect {
                    writeln!(
                        s,
                        "| {} | {} | {:.1} | {:.1} | {:+.1} % | {} |",
                        x.subset.name(),
                        e.samples,
                        e.error_last_mm,
                        e.zero_error_last_mm,
                        100.0 * (e.error_last_mm - e.zero_error_last_mm)
                            / e.zero_error_last_mm.max(1e-9),
                        e.correlation_last
                            .map_or("–".to_string(), |c| format!("{c:.2}"))
                    )?;
                }
            }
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
         ## Learning curves\n\n![loss curves](loss_curves.png)\n\n## Samples per condition (Table 1, Figure 3)\n\n![figure 3](samples/figure3.png)\n",
        if o.viewer {
            format!(
                "[viewer.html](viewer.html) plays the {VIEWER_SAMPLES} samples where they differ \
                 most in 3D in a browser (`vehpose view`; the file works offline)."
            )
        } else {
            "(This vehpose was built without the `viewer` feature: no viewer.html.)".to_string()
        },
    )?;
    writeln!(s, "{}", o.table1)?;
    writeln!(
        s,
        "## Files\n\n- runs: `runs/tbiformer`, `runs/full` (checkpoints, `metrics.jsonl`, `loss.png`, `eval-test.json`)\n- samples: `samples/` (Table 1, Figure 3)\n- scenes: `scenes/` (with `scenes-train/`, the training scenes with their motion-capture copies, when the demo found motion capture)\n- real set: `real/` (`real_set.json`, `scenes/`, `samples/`), when the demo found real data"
    )
}
