//! Figure 5 is a real picture: the right size, ground truth green, the baseline blue, ours
//! red, the vehicles black; the grid stacks one row per sample; bad input draws nothing.

use vehpose_viz::{
    BASELINE_COLOUR, ForecastScene, OURS_COLOUR, PoseTrack, TRUTH_COLOUR, figure5, figure5_grid,
};

/// A stick figure standing at (x, y): joints at heights along z.
fn pose(x: f64, y: f64) -> [[f64; 3]; 15] {
    let z = [
        0.95, 0.9, 0.5, 0.08, 0.9, 0.5, 0.08, 1.45, 1.75, 1.4, 1.15, 0.9, 1.4, 1.15, 0.9,
    ];
    let dy = [
        0.0, 0.1, 0.1, 0.1, -0.1, -0.1, -0.1, 0.0, 0.0, 0.2, 0.25, 0.27, -0.2, -0.25, -0.27,
    ];
    std::array::from_fn(|j| [x, y + dy[j], z[j]])
}

fn walk(x0: f64, v: f64, frames: usize, y: f64) -> PoseTrack {
    (0..frames)
        .map(|t| pose(x0 + v * t as f64 * 0.1, y))
        .collect()
}

fn car(x: f64, y: f64) -> [[f64; 3]; 8] {
    let b = vehpose_data::VehicleBox {
        center: [x, y, 0.8],
        length: 4.5,
        width: 1.9,
        height: 1.6,
        heading: 0.3,
    };
    b.corners()
}

fn scene() -> ForecastScene {
    ForecastScene {
        title: "sample 0".into(),
        observed: vec![walk(-2.8, 1.4, 20, 0.0)],
        truth: vec![walk(0.0, 1.4, 10, 0.0)],
        forecasts: vec![
            (
                "TBIFormer".into(),
                BASELINE_COLOUR,
                vec![walk(0.0, 1.2, 10, 0.3)],
            ),
            ("ours".into(), OURS_COLOUR, vec![walk(0.0, 1.35, 10, -0.3)]),
        ],
        vehicles: vec![(0..30).map(|t| car(4.0 - 0.3 * t as f64, 3.0)).collect()],
        fps: 10.0,
        horizons: vec![2, 6, 10],
        skeleton: Default::default(),
        risks: Vec::new(),
    }
}

fn count(img: &image::RgbImage, c: vehpose_viz::Rgb) -> usize {
    img.pixels().filter(|p| p.0 == c).count()
}

#[test]
fn figure5_draws_truth_both_models_and_the_vehicles() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("f5.png");
    figure5(&scene(), &path).unwrap();
    if let Ok(dir) = std::env::var("VEHPOSE_FIGURE_DIR") {
        std::fs::copy(&path, std::path::Path::new(&dir).join("figure5-test.png")).unwrap();
    }
    let img = image::open(&path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (1260, 840));
    for (name, c) in [
        ("green", TRUTH_COLOUR),
        ("blue", BASELINE_COLOUR),
        ("red", OURS_COLOUR),
    ] {
        assert!(count(&img, c) > 300, "{name}: {}", count(&img, c));
    }
    assert!(count(&img, [0, 0, 0]) > 500, "vehicles drawn in black");
}

#[test]
fn the_grid_has_a_row_per_sample_and_bad_input_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("grid.png");
    figure5_grid(&[scene(), scene(), scene()], &path).unwrap();
    let img = image::open(&path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (1140, 3 * 360 + 40));
    assert!(count(&img, OURS_COLOUR) > 300);
    let mut bad = scene();
    bad.horizons = vec![11];
    let p2 = tmp.path().join("bad.png");
    assert!(figure5(&bad, &p2).is_err());
    assert!(!p2.exists());
}
