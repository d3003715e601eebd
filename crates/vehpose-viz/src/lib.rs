//! vehpose-viz: the project's figures as PNG files, drawn with `plotters` and an embedded
//! DejaVu font so they look the same on every machine.

use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;
use vehpose_data::scene::Split;
use vehpose_data::segment::{FIGURE3_THRESHOLDS, SegmentationReport};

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
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .draw()
            .map_err(|e| draw_err(path, e))?;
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
    let mut chart = ChartBuilder::on(&panels[0])
        .caption("loss (MPJPE of displacements)", (FONT, 17))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(x_range.clone(), lo..hi)
        .map_err(|e| draw_err(path, e))?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .x_labels((max_epoch as usize).clamp(2, 12))
        .x_label_formatter(&|x| format!("{}", x.round() as i64))
        .y_desc("loss (mm)")
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| draw_err(path, e))?;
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
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()
        .map_err(|e| draw_err(path, e))?;
    // Right: validation JPE.
    let (lo, hi) = axis_range(
        curves
            .iter()
            .flat_map(|c| c.validation_jpe.iter().map(|p| p.1)),
    );
    let mut chart = ChartBuilder::on(&panels[1])
        .caption("validation JPE (mean over horizons)", (FONT, 17))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(x_range, lo..hi)
        .map_err(|e| draw_err(path, e))?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .x_labels((max_epoch as usize).clamp(2, 12))
        .x_label_formatter(&|x| format!("{}", x.round() as i64))
        .y_desc("JPE (mm)")
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| draw_err(path, e))?;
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
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()
        .map_err(|e| draw_err(path, e))?;
    root.present().map_err(|e| draw_err(path, e))?;
    Ok(())
}
