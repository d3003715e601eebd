//! vehpose-viz: the project's figures as PNG files, drawn with `plotters` and an embedded
//! DejaVu font so they look the same on every machine.

use plotters::prelude::*;
/// The colour type of the figures' layers (plotters').
pub use plotters::style::RGBColor;
use std::path::{Path, PathBuf};
use std::sync::Once;
use vehpose_data::motion_stats::MotionStats;
use vehpose_data::scene::Split;
use vehpose_data::segment::{FIGURE3_THRESHOLDS, SegmentationReport};

pub use vehpose_data::forecast::{
    BASELINE_COLOUR, ForecastScene, OURS_COLOUR, PoseTrack, Rgb, TRUTH_COLOUR,
};

/// Errors of the figure crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Drawing or encoding the picture failed.
    #[error("{path}: drawing failed: {message}")]
    Draw { path: PathBuf, message: String },
    /// The input has nothing to draw.
    #[error("nothing to draw: {0}")]
    Empty(String),
}

/// Result alias of the figure crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// The font family name the figures use.
const FONT: &str = "sans-serif";

fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded DejaVu font is valid; a failure here would be a build defect.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold());
    });
}

fn draw_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Colours of the threshold curves, from near (warm) to far (cool).
const CURVE_COLOURS: [RGBColor; 6] = [
    RGBColor(215, 48, 39),
    RGBColor(244, 109, 67),
    RGBColor(166, 166, 0),
    RGBColor(102, 189, 99),
    RGBColor(43, 131, 186),
    RGBColor(94, 60, 153),
];

/// The paper's Figure 3: training + validation samples against the number of vehicles K,
/// one curve per vehicle threshold th (5 … 30 m), one panel per N_p = 1, 2, 3.
pub fn figure3(report: &SegmentationReport, path: &Path) -> Result<()> {
    atomically(path, |tmp| draw_figure3(report, tmp))
}

/// Draws into a hidden temporary PNG beside `path`, then renames it into place, so a
/// failure never leaves half a picture.
fn atomically(path: &Path, draw: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let name = path
        .file_name()
        .map_or("figure".into(), |n| n.to_string_lossy().into_owned());
    let tmp = path.with_file_name(format!(".{name}.partial.png"));
    let r = draw(&tmp).and_then(|()| std::fs::rename(&tmp, path).map_err(|e| draw_err(path, e)));
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r
}

fn draw_figure3(report: &SegmentationReport, path: &Path) -> Result<()> {
    register_fonts();
    let max_k = report.config.max_vehicles;
    let panels: Vec<usize> = (1..=report.config.max_peds.min(3)).collect();
    if panels.is_empty() {
        return Err(Error::Empty(
            "the report has no pedestrian condition".into(),
        ));
    }
    let count = |np: usize, k: usize, th: f64| {
        report.count(np, k, Split::Train, th) + report.count(np, k, Split::Validation, th)
    };
    let root = BitMapBackend::new(path, (520 * panels.len() as u32, 470)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let (title, body) = root.split_vertically(44);
    title
        .titled(
            "Pedestrian–vehicle samples (train + validation) by vehicle count and distance threshold",
            (FONT, 20).into_font().style(FontStyle::Bold),
        )
        .map_err(|e| draw_err(path, e))?;
    for (area, &np) in body.split_evenly((1, panels.len())).iter().zip(&panels) {
        let ymax = FIGURE3_THRESHOLDS
            .iter()
            .flat_map(|&th| (0..=max_k).map(move |k| (k, th)))
            .map(|(k, th)| count(np, k, th))
            .max()
            .unwrap_or(0)
            .max(1);
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("{np} pedestrian{}", if np == 1 { "" } else { "s" }),
                (FONT, 18),
            )
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(-0.2f64..max_k as f64 + 0.2, 0f64..ymax as f64 * 1.08)
            .map_err(|e| draw_err(path, e))?;
        chart
            .configure_mesh()
            .x_desc("number of vehicles K")
            .y_desc("samples")
            .x_labels(max_k + 1)
            .x_label_formatter(&|x| format!("{}", x.round() as i64))
            .y_label_formatter(&|y| format!("{}", y.round() as i64))
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 15))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| draw_err(path, e))?;
        for (&th, &colour) in FIGURE3_THRESHOLDS.iter().zip(CURVE_COLOURS.iter()) {
            let pts: Vec<(f64, f64)> = (0..=max_k)
                .map(|k| (k as f64, count(np, k, th) as f64))
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))
                .map_err(|e| draw_err(path, e))?
                .label(format!("th = {th} m"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                .map_err(|e| draw_err(path, e))?;
        }
        series_legend(&mut chart, path)?;
    }
    root.present().map_err(|e| draw_err(path, e))?;
    Ok(())
}

/// The learning curves of one training run, in millimetres per epoch.
#[derive(Debug, Clone, PartialEq)]
pub struct LossCurve {
    /// Legend label (e.g. the variant).
    pub label: String,
    /// (epoch, mean training loss): MPJPE of the displacements.
    pub train_loss: Vec<(f64, f64)>,
    /// (epoch, validation loss), same measure.
    pub validation_loss: Vec<(f64, f64)>,
    /// (epoch, validation JPE over the horizons), the model-selection metric.
    pub validation_jpe: Vec<(f64, f64)>,
}

/// Colours of the runs in the loss-curve figure (TBIFormer blue, ours red, then others).
const RUN_COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// Loss curves: left, the training loss (solid) and validation loss (dashed) per epoch;
/// right, the validation JPE the best checkpoint is chosen on. One colour per run.
pub fn loss_curves(curves: &[LossCurve], title: &str, path: &Path) -> Result<()> {
    if curves.iter().all(|c| c.train_loss.is_empty()) {
        return Err(Error::Empty("no finished epoch to plot".into()));
    }
    atomically(path, |tmp| draw_loss_curves(curves, title, tmp))
}

/// The motion histograms of issue 29: speed, acceleration, turn rate and facing-versus-
/// travel angle of each labelled set of pedestrians (e.g. synthetic against real), as the
/// share of each set's values per bin, so that sets of any size compare.
pub fn motion_histograms(sets: &[(&str, &MotionStats)], path: &Path) -> Result<()> {
    if sets.iter().all(|(_, m)| m.speed.is_empty()) {
        return Err(Error::Empty(
            "no pedestrian frame with a velocity to plot".into(),
        ));
    }
    atomically(path, |tmp| draw_motion_histograms(sets, tmp))
}

/// One panel of [`motion_histograms`]: a caption, the x axis's description and range, bins,
/// and which values of a set it counts.
struct HistogramPanel {
    caption: &'static str,
    x_desc: &'static str,
    range: (f64, f64),
    bins: usize,
    values: fn(&MotionStats) -> &[f64],
}

const MOTION_PANELS: [HistogramPanel; 4] = [
    HistogramPanel {
        caption: "speed",
        x_desc: "horizontal root speed (m/s)",
        range: (0.0, 3.0),
        bins: 30,
        values: |m| &m.speed,
    },
    HistogramPanel {
        caption: "acceleration",
        x_desc: "|horizontal acceleration| (m/s²)",
        range: (0.0, 4.0),
        bins: 32,
        values: |m| &m.acceleration,
    },
    HistogramPanel {
        caption: "heading change (moving)",
        x_desc: "turn rate of the travel direction (°/s)",
        range: (0.0, 180.0),
        bins: 36,
        values: |m| &m.turn_rate,
    },
    HistogramPanel {
        caption: "facing vs travel (moving)",
        x_desc: "angle between body facing and travel (°)",
        range: (0.0, 180.0),
        bins: 36,
        values: |m| &m.facing_vs_travel,
    },
];

/// The share of `values` in each of `bins` equal bins over `range`, the last one also
/// holding everything above it.
fn histogram_shares(values: &[f64], (lo, hi): (f64, f64), bins: usize) -> Vec<f64> {
    let mut counts = vec![0usize; bins];
    for &v in values.iter().filter(|v| v.is_finite()) {
        let k = (((v - lo) / (hi - lo)) * bins as f64).floor().max(0.0) as usize;
        counts[k.min(bins - 1)] += 1;
    }
    let n = values.len().max(1) as f64;
    counts.into_iter().map(|c| c as f64 / n).collect()
}

fn draw_motion_histograms(sets: &[(&str, &MotionStats)], path: &Path) -> Result<()> {
    register_fonts();
    let root = BitMapBackend::new(path, (1100, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let (head, body) = root.split_vertically(40);
    head.titled(
        "how the pedestrians move (share of frames per bin)",
        (FONT, 20).into_font().style(FontStyle::Bold),
    )
    .map_err(|e| draw_err(path, e))?;
    for (area, panel) in body.split_evenly((2, 2)).iter().zip(&MOTION_PANELS) {
        let (lo, hi) = panel.range;
        let width = (hi - lo) / panel.bins as f64;
        let shares: Vec<Vec<f64>> = sets
            .iter()
            .map(|(_, m)| histogram_shares((panel.values)(m), panel.range, panel.bins))
            .collect();
        let top = shares
            .iter()
            .flatten()
            .fold(0.0f64, |a, &b| a.max(b))
            .max(1e-3)
            * 1.1;
        let mut chart = ChartBuilder::on(area)
            .caption(panel.caption, (FONT, 17))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(56)
            .build_cartesian_2d(lo..hi, 0.0..top)
            .map_err(|e| draw_err(path, e))?;
        chart
            .configure_mesh()
            .x_desc(panel.x_desc)
            .y_desc("share")
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| draw_err(path, e))?;
        for (((label, m), sh), &colour) in sets.iter().zip(&shares).zip(RUN_COLOURS.iter().cycle())
        {
            // A step line: each bin's share across its width.
            let steps: Vec<(f64, f64)> = sh
                .iter()
                .enumerate()
                .flat_map(|(k, &v)| {
                    let x = lo + k as f64 * width;
                    [(x, v), (x + width, v)]
                })
                .collect();
            let n = (panel.values)(m).len();
            chart
                .draw_series(LineSeries::new(steps, colour.stroke_width(2)))
                .map_err(|e| draw_err(path, e))?
                .label(format!("{label} ({n} frames)"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
        }
        series_legend(&mut chart, path)?;
    }
    root.present().map_err(|e| draw_err(path, e))?;
    Ok(())
}

fn axis_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(hi.abs() * 0.02).max(1e-6);
    ((lo - pad).max(0.0), hi + pad)
}

type EpochChart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A panel with epochs on x (integer labels) and `y_desc` on y, its mesh drawn.
fn epoch_chart<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    caption: &str,
    y_desc: &str,
    (x_range, y_range): (std::ops::Range<f64>, std::ops::Range<f64>),
    max_epoch: f64,
    path: &Path,
) -> Result<EpochChart<'a, 'b>> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 17))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(x_range, y_range)
        .map_err(|e| draw_err(path, e))?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .x_labels((max_epoch as usize).clamp(2, 12))
        .x_label_formatter(&|x| format!("{}", x.round() as i64))
        .y_desc(y_desc)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| draw_err(path, e))?;
    Ok(chart)
}

/// The legend box of a panel's labelled series, upper right.
fn series_legend<'a, 'b: 'a>(chart: &mut EpochChart<'a, 'b>, path: &Path) -> Result<()> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()
        .map_err(|e| draw_err(path, e))?;
    Ok(())
}

fn draw_loss_curves(curves: &[LossCurve], title: &str, path: &Path) -> Result<()> {
    register_fonts();
    let root = BitMapBackend::new(path, (1100, 460)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let (head, body) = root.split_vertically(40);
    head.titled(title, (FONT, 20).into_font().style(FontStyle::Bold))
        .map_err(|e| draw_err(path, e))?;
    let panels = body.split_evenly((1, 2));
    let max_epoch = curves
        .iter()
        .flat_map(|c| c.train_loss.iter().map(|p| p.0))
        .fold(1.0f64, f64::max);
    let x_range = 0.8..max_epoch + 0.2;
    // Left: losses.
    let (lo, hi) = axis_range(
        curves
            .iter()
            .flat_map(|c| c.train_loss.iter().chain(&c.validation_loss).map(|p| p.1)),
    );
    let mut chart = epoch_chart(
        &panels[0],
        "loss (MPJPE of displacements)",
        "loss (mm)",
        (x_range.clone(), lo..hi),
        max_epoch,
        path,
    )?;
    for (c, &colour) in curves.iter().zip(RUN_COLOURS.iter().cycle()) {
        chart
            .draw_series(LineSeries::new(
                c.train_loss.clone(),
                colour.stroke_width(2),
            ))
            .map_err(|e| draw_err(path, e))?
            .label(format!("{} train", c.label))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
        chart
            .draw_series(DashedLineSeries::new(
                c.validation_loss.clone(),
                6,
                4,
                colour.stroke_width(2),
            ))
            .map_err(|e| draw_err(path, e))?
            .label(format!("{} validation", c.label))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 8, y)], colour.stroke_width(2))
            });
    }
    series_legend(&mut chart, path)?;
    // Right: validation JPE.
    let (lo, hi) = axis_range(
        curves
            .iter()
            .flat_map(|c| c.validation_jpe.iter().map(|p| p.1)),
    );
    let mut chart = epoch_chart(
        &panels[1],
        "validation JPE (mean over horizons)",
        "JPE (mm)",
        (x_range, lo..hi),
        max_epoch,
        path,
    )?;
    for (c, &colour) in curves.iter().zip(RUN_COLOURS.iter().cycle()) {
        chart
            .draw_series(LineSeries::new(
                c.validation_jpe.clone(),
                colour.stroke_width(2),
            ))
            .map_err(|e| draw_err(path, e))?
            .label(c.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
        chart
            .draw_series(
                c.validation_jpe
                    .iter()
                    .map(|&p| Circle::new(p, 3, colour.filled())),
            )
            .map_err(|e| draw_err(path, e))?;
    }
    series_legend(&mut chart, path)?;
    root.present().map_err(|e| draw_err(path, e))?;
    Ok(())
}

/// The plotters colour of a forecast layer.
fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// What the figures draw of a [`ForecastScene`] beyond its data: the views' extents.
trait SceneExtent {
    /// A cube around the pedestrians for the perspective view: (x, y) ranges of one span S
    /// (at least 4 m) centred on their poses, so that the view keeps true proportions with
    /// heights drawn over 0..S.
    fn pedestrian_cube(&self) -> ((f64, f64), (f64, f64), f64);
    /// Horizontal extent (x, y) of everything drawn, with a margin, as a square.
    fn extent(&self) -> ((f64, f64), (f64, f64));
}

impl SceneExtent for ForecastScene {
    fn pedestrian_cube(&self) -> ((f64, f64), (f64, f64), f64) {
        let pts: Vec<&[f64; 3]> = self
            .observed
            .iter()
            .chain(&self.truth)
            .flatten()
            .flatten()
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .collect();
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in &pts {
            x0 = x0.min(p[0]);
            x1 = x1.max(p[0]);
            y0 = y0.min(p[1]);
            y1 = y1.max(p[1]);
        }
        if pts.is_empty() {
            return ((-2.0, 2.0), (-2.0, 2.0), 4.0);
        }
        let span = ((x1 - x0).max(y1 - y0) + 1.5).clamp(4.0, 16.0);
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        (
            (cx - span / 2.0, cx + span / 2.0),
            (cy - span / 2.0, cy + span / 2.0),
            span,
        )
    }

    fn extent(&self) -> ((f64, f64), (f64, f64)) {
        let mut pts: Vec<[f64; 3]> = Vec::new();
        for t in self.observed.iter().chain(&self.truth) {
            pts.extend(t.iter().flatten());
        }
        for (_, _, f) in &self.forecasts {
            pts.extend(f.iter().flatten().flatten());
        }
        let t_last = self.t_in() + self.horizons.iter().copied().max().unwrap_or(0);
        for k in 0..self.vehicles.len() {
            for f in [0, self.t_in().saturating_sub(1), t_last.saturating_sub(1)] {
                pts.extend(self.vehicle_at(k, f).iter());
            }
        }
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in pts.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
            x0 = x0.min(p[0]);
            x1 = x1.max(p[0]);
            y0 = y0.min(p[1]);
            y1 = y1.max(p[1]);
        }
        if x0 > x1 {
            return ((-1.0, 1.0), (-1.0, 1.0));
        }
        let half = ((x1 - x0).max(y1 - y0) / 2.0 + 0.5).max(1.5);
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        ((cx - half, cx + half), (cy - half, cy + half))
    }
}

/// The paper's Figure 5 for one sample: a perspective view (top row) and a top view
/// (bottom row) at each horizon — ground truth green, the baseline blue, ours red, the
/// observed history faded, vehicles as black boxes, skeleton bones drawn, a legend and
/// axes in metres.
pub fn figure5(scene: &ForecastScene, path: &Path) -> Result<()> {
    check_scene(scene)?;
    atomically(path, |tmp| {
        let cols = scene.horizons.len() as u32;
        let root = BitMapBackend::new(tmp, (420 * cols, 40 + 2 * 380 + 40)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
        let (head, rest) = root.split_vertically(40);
        let (body, foot) = rest.split_vertically(2 * 380);
        register_fonts();
        head.titled(&scene.title, (FONT, 19).into_font().style(FontStyle::Bold))
            .map_err(|e| draw_err(path, e))?;
        let rows = body.split_evenly((2, cols as usize));
        for (i, &h) in scene.horizons.iter().enumerate() {
            draw_perspective(scene, h, &rows[i], path)?;
            draw_top(scene, h, &rows[cols as usize + i], path)?;
        }
        draw_legend(scene, &foot, path)?;
        root.present().map_err(|e| draw_err(path, e))
    })
}

/// Several samples, one row each: the perspective view at each horizon.
pub fn figure5_grid(scenes: &[ForecastScene], path: &Path) -> Result<()> {
    let Some(first) = scenes.first() else {
        return Err(Error::Empty("no sample to draw".into()));
    };
    for s in scenes {
        check_scene(s)?;
    }
    atomically(path, |tmp| {
        let cols = first.horizons.len();
        let root = BitMapBackend::new(tmp, (380 * cols as u32, 360 * scenes.len() as u32 + 40))
            .into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
        register_fonts();
        let (body, foot) = root.split_vertically(360 * scenes.len() as u32);
        let rows = body.split_evenly((scenes.len(), 1));
        for (s, row) in scenes.iter().zip(&rows) {
            let (head, panels) = row.split_vertically(24);
            head.titled(&s.title, (FONT, 15))
                .map_err(|e| draw_err(path, e))?;
            for (i, panel) in panels.split_evenly((1, cols)).iter().enumerate() {
                draw_perspective(s, s.horizons[i], panel, path)?;
            }
        }
        draw_legend(first, &foot, path)?;
        root.present().map_err(|e| draw_err(path, e))
    })
}

fn check_scene(s: &ForecastScene) -> Result<()> {
    let p = s.observed.len();
    if p == 0 || s.truth.len() != p || s.forecasts.iter().any(|f| f.2.len() != p) {
        return Err(Error::Empty(
            "a forecast scene needs the same pedestrians observed, true and forecast".into(),
        ));
    }
    let t_out = s.truth[0].len();
    if s.horizons.is_empty() || s.horizons.iter().any(|&h| h == 0 || h > t_out) {
        return Err(Error::Empty(format!(
            "horizons {:?} are not within the {t_out} forecast frames",
            s.horizons
        )));
    }
    if s.vehicles.iter().any(|v| v.is_empty()) {
        return Err(Error::Empty("a vehicle has no frame".into()));
    }
    Ok(())
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Perspective view at horizon `h`: world (x, y, z-up) drawn as plotters' (x, z, y).
fn draw_perspective(s: &ForecastScene, h: usize, area: &Area<'_>, path: &Path) -> Result<()> {
    let ((x0, x1), (y0, y1), z1) = s.pedestrian_cube();
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{:.1} s", h as f64 / s.fps), (FONT, 16))
        .margin(6)
        .build_cartesian_3d(x0..x1, 0.0..z1, y0..y1)
        .map_err(|e| draw_err(path, e))?;
    chart.with_projection(|mut p| {
        p.pitch = 0.45;
        p.yaw = 0.65;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .light_grid_style(RGBColor(225, 225, 225))
        .label_style((FONT, 11))
        .max_light_lines(2)
        .draw()
        .map_err(|e| draw_err(path, e))?;
    let to3 = |p: &[f64; 3]| (p[0], p[2], p[1]);
    let t_in = s.t_in();
    // Vehicles at the horizon frame: the 12 edges in black, clipped to the view's cube.
    for k in 0..s.vehicles.len() {
        let c = s.vehicle_at(k, t_in - 1 + h);
        for (a, b) in vehpose_data::BOX_EDGES {
            if let Some((p, q)) = clip_xy(c[a], c[b], (x0, x1), (y0, y1)) {
                chart
                    .draw_series(LineSeries::new([to3(&p), to3(&q)], BLACK.stroke_width(2)))
                    .map_err(|e| draw_err(path, e))?;
            }
        }
    }
    let bones = |pose: &[[f64; 3]; 15], style: ShapeStyle| -> Vec<PathElement<(f64, f64, f64)>> {
        s.skeleton
            .bones()
            .iter()
            .map(|&(a, b)| PathElement::new(vec![to3(&pose[a]), to3(&pose[b])], style))
            .collect()
    };
    // History, faded: every fifth observed frame.
    for track in &s.observed {
        for f in (0..t_in).rev().step_by(5) {
            chart
                .draw_series(bones(
                    &track[f],
                    RGBColor(150, 150, 150).mix(0.35).stroke_width(1),
                ))
                .map_err(|e| draw_err(path, e))?;
        }
    }
    for track in &s.truth {
        chart
            .draw_series(bones(&track[h - 1], rgb(TRUTH_COLOUR).stroke_width(2)))
            .map_err(|e| draw_err(path, e))?;
    }
    for (_, colour, tracks) in &s.forecasts {
        for track in tracks {
            chart
                .draw_series(bones(&track[h - 1], rgb(*colour).stroke_width(2)))
                .map_err(|e| draw_err(path, e))?;
        }
    }
    Ok(())
}

/// The part of segment `p`–`q` whose (x, y) lies in the rectangle (Liang–Barsky), if any.
fn clip_xy(
    p: [f64; 3],
    q: [f64; 3],
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Option<([f64; 3], [f64; 3])> {
    let d = [q[0] - p[0], q[1] - p[1]];
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (den, num) in [
        (-d[0], p[0] - x0),
        (d[0], x1 - p[0]),
        (-d[1], p[1] - y0),
        (d[1], y1 - p[1]),
    ] {
        if den == 0.0 {
            if num < 0.0 {
                return None;
            }
        } else {
            let t = num / den;
            if den < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| std::array::from_fn(|a| p[a] + t * (q[a] - p[a]));
    Some((at(t0), at(t1)))
}

/// Top view at horizon `h`: vehicle footprints, root trajectories up to `h`, skeletons at `h`.
fn draw_top(s: &ForecastScene, h: usize, area: &Area<'_>, path: &Path) -> Result<()> {
    let ((x0, x1), (y0, y1)) = s.extent();
    let mut chart = ChartBuilder::on(area)
        .caption(format!("top view, {:.1} s", h as f64 / s.fps), (FONT, 15))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| draw_err(path, e))?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style((FONT, 11))
        .axis_desc_style((FONT, 12))
        .light_line_style(RGBColor(238, 238, 238))
        .draw()
        .map_err(|e| draw_err(path, e))?;
    let t_in = s.t_in();
    let xy = |p: &[f64; 3]| (p[0], p[1]);
    for k in 0..s.vehicles.len() {
        let c = s.vehicle_at(k, t_in - 1 + h);
        let footprint: Vec<(f64, f64)> = c[..4].iter().map(xy).collect();
        chart
            .draw_series(std::iter::once(Polygon::new(
                footprint.clone(),
                BLACK.mix(0.25).filled(),
            )))
            .map_err(|e| draw_err(path, e))?;
        let mut outline = footprint;
        outline.push(outline[0]);
        chart
            .draw_series(LineSeries::new(outline, BLACK.stroke_width(2)))
            .map_err(|e| draw_err(path, e))?;
    }
    let root = vehpose_data::skeleton::ROOT;
    for obs in &s.observed {
        chart
            .draw_series(LineSeries::new(
                obs.iter().map(|p| xy(&p[root])),
                RGBColor(150, 150, 150).stroke_width(2),
            ))
            .map_err(|e| draw_err(path, e))?;
    }
    // The truth, then each forecast: the root's path up to `h` and the skeleton at `h`.
    let futures = std::iter::once((&TRUTH_COLOUR, &s.truth)).chain(
        s.forecasts
            .iter()
            .map(|(_, colour, tracks)| (colour, tracks)),
    );
    for (colour, tracks) in futures {
        let colour = rgb(*colour);
        for (obs, track) in s.observed.iter().zip(tracks) {
            let mut fut = vec![xy(&obs[t_in - 1][root])];
            fut.extend(track[..h].iter().map(|p| xy(&p[root])));
            chart
                .draw_series(LineSeries::new(fut, colour.stroke_width(2)))
                .map_err(|e| draw_err(path, e))?;
            chart
                .draw_series(s.skeleton.bones().iter().map(|&(a, b)| {
                    PathElement::new(
                        vec![xy(&track[h - 1][a]), xy(&track[h - 1][b])],
                        colour.stroke_width(2),
                    )
                }))
                .map_err(|e| draw_err(path, e))?;
        }
    }
    Ok(())
}

fn draw_legend(s: &ForecastScene, area: &Area<'_>, path: &Path) -> Result<()> {
    let mut items: Vec<(String, RGBColor)> = vec![
        ("ground truth".into(), rgb(TRUTH_COLOUR)),
        ("observed history".into(), RGBColor(150, 150, 150)),
        ("vehicles".into(), BLACK),
    ];
    items.extend(s.forecasts.iter().map(|(l, c, _)| (l.clone(), rgb(*c))));
    let mut x = 20;
    for (label, colour) in items {
        area.draw(&PathElement::new(
            vec![(x, 20), (x + 30, 20)],
            colour.stroke_width(4),
        ))
        .map_err(|e| draw_err(path, e))?;
        area.draw(&Text::new(label.clone(), (x + 38, 12), (FONT, 15)))
            .map_err(|e| draw_err(path, e))?;
        x += 60 + 9 * label.chars().count() as i32;
    }
    Ok(())
}
