//! Headless Chromium for the viewer: a screenshot of a page once it has drawn its scene
//! (`vehpose view --screenshot`, the README pictures and the browser tests), and a count of
//! the colours in a picture to check what was drawn.

use crate::{Error, Result};
use std::path::{Path, PathBuf};
use std::process::Command;
use vehpose_data::forecast;

/// Chromium's location: `$VEHPOSE_CHROMIUM`, else the first of `chromium`,
/// `chromium-browser`, `google-chrome` and `google-chrome-stable` on `PATH`.
pub fn find_chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("VEHPOSE_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    [
        "chromium",
        "chromium-browser",
        "google-chrome",
        "google-chrome-stable",
    ]
    .iter()
    .flat_map(|name| std::env::split_paths(&path).map(move |dir| dir.join(name)))
    .find(|p| p.is_file())
}

/// What a screenshot run saw.
#[derive(Debug, Clone)]
pub struct Capture {
    /// The page's DOM after the wait (its `<body>` says `data-ready="1"` once drawn).
    pub dom: String,
}

/// Loads `url` in headless Chromium with a `width`×`height` window, lets it run for
/// `wait_ms` of virtual time (the page's requests finish first), checks that the viewer
/// reported its scene drawn, and writes the screenshot to `out` (atomically). WebGL runs on
/// SwiftShader, so no GPU is needed.
pub fn screenshot(
    chromium: &Path,
    url: &str,
    out: &Path,
    (width, height): (u32, u32),
    wait_ms: u32,
) -> Result<Capture> {
    let profile = tempfile::tempdir().map_err(|e| Error::Io {
        path: std::env::temp_dir(),
        source: e,
    })?;
    let shot = profile.path().join("shot.png");
    let output = Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--dump-dom",
        ])
        .arg(format!(
            "--user-data-dir={}",
            profile.path().join("profile").display()
        ))
        .arg(format!("--window-size={width},{height}"))
        .arg(format!("--virtual-time-budget={wait_ms}"))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(url)
        .output()
        .map_err(|e| Error::Browser(format!("cannot start {}: {e}", chromium.display())))?;
    let dom = String::from_utf8_lossy(&output.stdout).into_owned();
    if !output.status.success() {
        return Err(Error::Browser(format!(
            "{} exited with {} on {url}: {}",
            chromium.display(),
            output.status,
            tail(&String::from_utf8_lossy(&output.stderr))
        )));
    }
    let body = dom
        .find("<body")
        .map(|i| &dom[i..dom[i..].find('>').map_or(dom.len(), |j| i + j + 1)])
        .unwrap_or("");
    if !body.contains("data-ready=\"1\"") {
        let status = dom
            .split("id=\"status\">")
            .nth(1)
            .and_then(|s| s.split('<').next())
            .unwrap_or("no status");
        return Err(Error::Browser(format!(
            "{url} did not draw its scene within {wait_ms} ms ({body}; status: {status})"
        )));
    }
    if !shot.is_file() {
        return Err(Error::Browser(format!(
            "{} wrote no screenshot of {url}: {}",
            chromium.display(),
            tail(&String::from_utf8_lossy(&output.stderr))
        )));
    }
    let bytes = std::fs::read(&shot).map_err(|e| Error::Io {
        path: shot.clone(),
        source: e,
    })?;
    vehpose_data::staging::write_file_atomic(out, &bytes)?;
    Ok(Capture { dom })
}

fn tail(s: &str) -> String {
    let lines: Vec<&str> = s.lines().filter(|l| !l.trim().is_empty()).collect();
    lines[lines.len().saturating_sub(5)..].join(" | ")
}

/// The colours the viewer draws its layers in, those of the paper's Figure 5: ground truth,
/// the baseline, ours, and the vehicles' edges. What a check of a screenshot looks for.
pub const LAYER_COLOURS: [(&str, [u8; 3]); 4] = [
    ("ground truth", forecast::TRUTH_COLOUR),
    ("baseline", forecast::BASELINE_COLOUR),
    ("ours", forecast::OURS_COLOUR),
    ("vehicle edges", [0, 0, 0]),
];

/// How many pixels of a picture are near each of some colours.
#[derive(Debug, Clone, PartialEq)]
pub struct PixelCensus {
    pub width: u32,
    pub height: u32,
    /// Pixels that differ from the most common colour (the background).
    pub foreground: usize,
    /// Per asked colour: pixels within the tolerance on every channel.
    pub near: Vec<usize>,
}

/// Counts the pixels of the PNG at `path` near each of `colours` (within `tolerance` on
/// each channel), and those that are not background.
pub fn census(path: &Path, colours: &[[u8; 3]], tolerance: u8) -> Result<PixelCensus> {
    let img = image::open(path)
        .map_err(|e| Error::Browser(format!("{}: not a readable picture: {e}", path.display())))?
        .to_rgb8();
    let mut counts = std::collections::HashMap::<[u8; 3], usize>::new();
    let mut near = vec![0; colours.len()];
    for p in img.pixels() {
        *counts.entry(p.0).or_default() += 1;
        for (n, c) in near.iter_mut().zip(colours) {
            if p.0.iter().zip(c).all(|(a, b)| a.abs_diff(*b) <= tolerance) {
                *n += 1;
            }
        }
    }
    let background = counts.values().copied().max().unwrap_or(0);
    Ok(PixelCensus {
        width: img.width(),
        height: img.height(),
        foreground: (img.width() * img.height()) as usize - background,
        near,
    })
}
