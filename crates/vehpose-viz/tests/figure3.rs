//! Figure 3 is a real picture: the right size, one colour per threshold curve, labelled.

use vehpose_data::scene::Split;
use vehpose_data::segment::{
    CountRow, FIGURE3_THRESHOLDS, Protocol, SegmentConfig, SegmentationReport,
};

fn report() -> SegmentationReport {
    let config = SegmentConfig::new(Protocol::paper());
    let mut counts = Vec::new();
    for np in 1..=4 {
        for k in 0..=4 {
            for split in [Split::Train, Split::Validation] {
                for &th in &FIGURE3_THRESHOLDS {
                    let count = ((1000.0 / np as f64) * (th / 30.0).powf(k as f64 * 0.5)) as usize;
                    counts.push(CountRow {
                        np,
                        k,
                        split,
                        threshold: th,
                        count,
                    });
                }
            }
        }
    }
    SegmentationReport {
        format: "vehpose-segmentation".into(),
        version: 1,
        config,
        split_seed: 0,
        split_fractions: [0.7, 0.15],
        source_manifest_hash: "sha256:test".into(),
        skeleton: Default::default(),
        scenes_per_split: Default::default(),
        counts,
        notes: vec![],
    }
}

#[test]
fn figure3_has_three_panels_and_every_curve_colour() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("figure3.png");
    vehpose_viz::figure3(&report(), &path).unwrap();
    let img = image::open(&path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (1560, 470));
    let has = |c: [u8; 3]| img.pixels().any(|p| p.0 == c);
    for c in [
        [215, 48, 39],
        [244, 109, 67],
        [166, 166, 0],
        [102, 189, 99],
        [43, 131, 186],
        [94, 60, 153],
    ] {
        assert!(has(c), "curve colour {c:?} missing");
    }
    // Text was drawn (dark anti-aliased pixels beyond the black axes).
    let dark = img.pixels().filter(|p| p.0.iter().all(|&v| v < 80)).count();
    assert!(dark > 2000, "{dark}");
    // No temporary file is left beside it.
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 1);
}

#[test]
fn a_failed_draw_leaves_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("no-such-dir").join("figure3.png");
    assert!(vehpose_viz::figure3(&report(), &path).is_err());
    assert!(!path.exists());
}
