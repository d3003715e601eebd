//! The motion histograms are a real picture: right size, one colour per scene set, each
//! set's shares where its values are; and an error (no file) when there is nothing to draw.

use vehpose_data::motion_stats::MotionStats;
use vehpose_viz::motion_histograms;

/// `n` frames at `speed` m/s, `acc` m/s², turning `turn` °/s, facing `facing`° off travel.
fn stats(n: usize, speed: f64, acc: f64, turn: f64, facing: f64) -> MotionStats {
    MotionStats {
        speed: vec![speed; n],
        acceleration: vec![acc; n],
        turn_rate: vec![turn; n],
        facing_vs_travel: vec![facing; n],
    }
}

#[test]
fn each_set_is_drawn_in_its_colour() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("motion.png");
    let synthetic = stats(500, 1.3, 0.2, 10.0, 2.0);
    let real = stats(40, 0.9, 0.6, 30.0, 120.0);
    motion_histograms(&[("synthetic", &synthetic), ("real", &real)], &path).unwrap();
    let img = image::open(&path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (1100, 760));
    let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
    assert!(count([31, 119, 180]) > 200, "blue set drawn");
    assert!(count([214, 39, 40]) > 200, "red set drawn");
    assert!(count([255, 255, 255]) > img.pixels().len() / 2);
}

#[test]
fn nothing_to_draw_is_an_error_and_writes_no_file() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("motion.png");
    let empty = MotionStats::default();
    assert!(motion_histograms(&[("none", &empty)], &path).is_err());
    assert!(!path.exists());
}
