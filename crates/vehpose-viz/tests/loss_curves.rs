//! The loss-curve figure is a real picture: right size, one colour per run, and an error
//! (no file) when there is nothing to draw.

use vehpose_viz::{LossCurve, loss_curves};

fn curve(label: &str, scale: f64) -> LossCurve {
    let pts = |f: f64| (1..=6).map(|e| (e as f64, scale * f / e as f64)).collect();
    LossCurve {
        label: label.into(),
        train_loss: pts(30.0),
        validation_loss: pts(34.0),
        validation_jpe: pts(300.0),
    }
}

#[test]
fn loss_curves_draw_each_run_in_its_colour() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("loss.png");
    loss_curves(
        &[curve("tbiformer", 1.0), curve("full", 0.8)],
        "demo",
        &path,
    )
    .unwrap();
    let img = image::open(&path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (1100, 460));
    let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
    assert!(count([31, 119, 180]) > 200, "blue run drawn");
    assert!(count([214, 39, 40]) > 200, "red run drawn");
    // Mostly white background, some dark text.
    assert!(count([255, 255, 255]) > img.pixels().len() / 2);
}

#[test]
fn nothing_to_draw_is_an_error_and_writes_no_file() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("loss.png");
    let empty = LossCurve {
        label: "x".into(),
        train_loss: vec![],
        validation_loss: vec![],
        validation_jpe: vec![],
    };
    assert!(loss_curves(&[empty], "t", &path).is_err());
    assert!(!path.exists());
}
