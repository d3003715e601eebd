//! `vehpose view`: the interactive 3D viewer of a run's forecasts (issue 7), served on
//! localhost, written as one self-contained HTML file, or photographed by headless Chromium.

use anyhow::{Context, Result, bail};
use clap::Args;
use std::path::{Path, PathBuf};
use vehpose_data::forecast::ForecastScene;
use vehpose_data::format::SceneSet;
use vehpose_data::scene::Split;
use vehpose_model::run::RunSpec;
use vehpose_model::stream_view::{StreamPick, read_stream, stream_scenes};
use vehpose_viewer::{SetInfo, ViewerServer, ViewerSet, browser};

use vehpose_model::scene_forecast::{Pick, forecast_scenes};

use crate::options::{self, SplitArg};

#[derive(Args, Debug)]
pub struct ViewArgs {
    /// The run whose forecasts are shown as "ours" (red).
    #[arg(long)]
    pub run: PathBuf,
    /// A baseline run shown in blue (e.g. tbiformer).
    #[arg(long)]
    pub baseline: Option<PathBuf>,
    /// Split the samples come from.
    #[arg(long, value_enum, default_value = "test")]
    pub split: SplitArg,
    /// Sample indices (in the split) to show, comma-separated.
    #[arg(long, value_delimiter = ',', conflicts_with = "most_different")]
    pub sample: Vec<usize>,
    /// Instead of --sample: the N samples where the two runs' JPE at the last horizon differ
    /// most (needs --baseline).
    #[arg(long, requires = "baseline", value_parser = options::sample_count)]
    pub most_different: Option<usize>,
    /// Without --sample or --most-different: this many samples from the start of the split.
    #[arg(long, default_value_t = 100, value_parser = options::sample_count)]
    pub first: usize,
    /// Address to serve on (only this machine by default).
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Port to serve on (0 picks a free one).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// Write one self-contained HTML file (every sample inline, works offline) instead of
    /// serving.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Take a PNG screenshot of the viewer with headless Chromium (first sample, at
    /// --frame) instead of serving.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Window frame of the screenshot, 0-based over observed + forecast frames (default: the
    /// last forecast frame).
    #[arg(long)]
    pub frame: Option<usize>,
    /// Show the output of `vehpose stream --out FILE.jsonl` (made with this run) instead of
    /// the split's samples: one sample per forecast group and frame, the flagged vehicles in
    /// the risk colour and each closest approach marked. Needs --scenes.
    #[arg(long, requires = "scenes", conflicts_with_all = ["baseline", "most_different"])]
    pub stream: Option<PathBuf>,
    /// The scene set the stream replayed (each group's history and true future).
    #[arg(long, requires = "stream")]
    pub scenes: Option<PathBuf>,
    /// With --stream: the N samples whose forecast comes closest to a vehicle.
    #[arg(long, requires = "stream", conflicts_with = "sample", value_parser = options::sample_count)]
    pub riskiest: Option<usize>,
    /// Screenshot size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x800")]
    pub size: String,
}

/// The viewer's data for samples of a run (and a baseline) that `forecast_scenes` made.
pub fn viewer_set(
    run: &Path,
    baseline: Option<&Path>,
    split: &str,
    indices: &[usize],
    scenes: &[vehpose_data::forecast::ForecastScene],
) -> Result<ViewerSet> {
    let spec = RunSpec::load(run)?;
    let mut title = format!("{} — {}", spec.model.variant.name(), run.display());
    if let Some(b) = baseline {
        let base = RunSpec::load(b)?;
        title = format!(
            "{} vs {} — {}",
            spec.model.variant.name(),
            base.model.variant.name(),
            run.display()
        );
    }
    let info = SetInfo {
        title,
        split: split.to_string(),
        condition: spec.condition.to_string(),
    };
    Ok(ViewerSet::from_scenes(info, scenes, indices)?)
}

/// Writes the self-contained viewer page of these samples (the demo's `viewer.html`).
pub fn write_viewer(
    run: &Path,
    baseline: Option<&Path>,
    split: Split,
    indices: &[usize],
    scenes: &[vehpose_data::forecast::ForecastScene],
    out: &Path,
) -> Result<()> {
    let set = viewer_set(run, baseline, split.as_str(), indices, scenes)?;
    vehpose_viewer::write_html(&set, out)
        .with_context(|| format!("writing the viewer page {}", out.display()))
}

/// The samples of a stream's output (`--stream`), picked as asked, and their label.
fn stream_samples(a: &ViewArgs, stream: &Path) -> Result<(Vec<usize>, Vec<ForecastScene>, String)> {
    let scenes = a
        .scenes
        .as_deref()
        .expect("clap requires --scenes with --stream");
    let spec = RunSpec::load(&a.run)?;
    let lines = read_stream(stream)?;
    let set = SceneSet::open(scenes)?;
    let pick = match (a.riskiest, a.sample.is_empty()) {
        (Some(n), _) => StreamPick::Riskiest(n),
        (None, false) => StreamPick::Samples(a.sample.clone()),
        (None, true) => StreamPick::First(a.first),
    };
    let (indices, shown, left_out) = stream_scenes(&lines, &set, &spec, &pick, stream)?;
    if left_out > 0 {
        println!(
            "{left_out} forecast group(s) of the stream left out: the scene set does not hold \
             their whole window (history and future)"
        );
    }
    Ok((indices, shown, "stream".into()))
}

fn parse_size(s: &str) -> Result<(u32, u32)> {
    let parsed = s
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
        .filter(|&(w, h)| (64..=8192).contains(&w) && (64..=8192).contains(&h));
    parsed.with_context(|| format!("--size {s:?}: use WIDTHxHEIGHT, 64 to 8192 pixels each"))
}

/// `vehpose view`.
pub fn view(a: &ViewArgs, backend: vehpose_model::Backend) -> Result<()> {
    let split = Split::from(a.split);
    let size = parse_size(&a.size)?;
    let chromium = match &a.screenshot {
        Some(_) => Some(browser::find_chromium().context(
            "--screenshot needs Chromium: install Debian's `chromium` or set VEHPOSE_CHROMIUM",
        )?),
        None => None,
    };
    let pick = match (a.most_different, a.sample.is_empty()) {
        (Some(n), _) => Pick::MostDifferent(n),
        (None, false) => Pick::Samples(a.sample.clone()),
        (None, true) => Pick::First(a.first),
    };
    let (indices, scenes, label) = match &a.stream {
        Some(stream) => stream_samples(a, stream)?,
        None => {
            let device = backend.inference_device()?;
            let (indices, scenes) =
                forecast_scenes(&a.run, a.baseline.as_deref(), split, &pick, &device)?;
            (indices, scenes, split.to_string())
        }
    };
    let set = viewer_set(&a.run, a.baseline.as_deref(), &label, &indices, &scenes)?;
    let frames = set.meta.t_in + set.meta.t_out;
    if let Some(f) = a.frame
        && f >= frames
    {
        bail!(
            "--frame {f} is past the window: frames 0 to {} (observed 0 to {})",
            frames - 1,
            set.meta.t_in - 1
        );
    }
    if let Some(out) = &a.out {
        vehpose_viewer::write_html(&set, out)
            .with_context(|| format!("writing the viewer page {}", out.display()))?;
        println!(
            "wrote {} ({} samples; open it in a browser)",
            out.display(),
            indices.len()
        );
    }
    if let (Some(png), Some(chromium)) = (&a.screenshot, &chromium) {
        let server = ViewerServer::bind(&format!("{}:0", a.host))?;
        let url = format!(
            "{}?sample=0&frame={}&play=0",
            server.url(),
            a.frame.unwrap_or(frames - 1)
        );
        let stop = server.stopper();
        let shot = std::thread::scope(|scope| {
            let serving = scope.spawn(|| server.serve(&set));
            let shot = browser::screenshot(chromium, &url, png, size, 5000);
            stop.stop();
            let served = serving.join();
            shot.map_err(anyhow::Error::from).and_then(|c| {
                served.map_err(|_| anyhow::anyhow!("the viewer server panicked"))??;
                Ok(c)
            })
        });
        shot.with_context(|| format!("screenshot of the viewer into {}", png.display()))?;
        println!(
            "wrote {} (sample {}, {}x{})",
            png.display(),
            indices[0],
            size.0,
            size.1
        );
    }
    if a.out.is_some() || a.screenshot.is_some() {
        return Ok(());
    }
    let server = ViewerServer::bind(&format!("{}:{}", a.host, a.port))?;
    println!(
        "vehpose viewer: {} ({} {label} samples; Ctrl-C to stop)",
        server.url(),
        indices.len()
    );
    server.serve(&set)?;
    Ok(())
}
