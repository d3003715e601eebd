//! Synthetic scenes are a pure function of (seed, index) and the parameters.

use vehpose_data::synth::{SynthConfig, generate_scene, scene_seed};

fn small() -> SynthConfig {
    SynthConfig {
        duration_s: 6.0,
        pedestrians_per_scene: 14.0,
        ..SynthConfig::default()
    }
}

#[test]
fn same_seed_same_scene_other_seed_differs() {
    let cfg = small();
    for index in [0, 1, 7] {
        let (a, sa) = generate_scene(&cfg, index);
        let (b, sb) = generate_scene(&cfg, index);
        assert_eq!(a, b, "scene {index} is not reproducible");
        assert_eq!(sa, sb);
        assert_eq!(a.id, format!("synth-{index:06}"));
    }
    let (a, _) = generate_scene(&cfg, 3);
    let (b, _) = generate_scene(
        &SynthConfig {
            seed: 99,
            ..cfg.clone()
        },
        3,
    );
    assert_ne!(a, b, "another seed must give another scene");
    let (c, _) = generate_scene(&cfg, 4);
    assert_ne!(a, c, "another index must give another scene");
    assert_ne!(scene_seed(0, 1), scene_seed(1, 0));
}

#[test]
fn scene_does_not_depend_on_set_size_or_thread_count() {
    let cfg = small();
    let (a, _) = generate_scene(&cfg, 5);
    let (b, _) = generate_scene(
        &SynthConfig {
            scenes: 1000,
            ..cfg.clone()
        },
        5,
    );
    assert_eq!(a, b);
    // Generated concurrently from several threads: the same scenes.
    let par: Vec<_> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..4)
            .map(|i| {
                s.spawn({
                    let cfg = cfg.clone();
                    move || generate_scene(&cfg, i).0
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (i, scene) in par.iter().enumerate() {
        assert_eq!(scene, &generate_scene(&cfg, i).0);
    }
}

#[test]
fn same_motion_at_every_frame_rate() {
    // Noise-free and without dropouts, a 50 fps scene's even frames are the 25 fps scene.
    let base = SynthConfig {
        noise_m: 0.0,
        dropout_prob: 0.0,
        ..small()
    };
    let (a, _) = generate_scene(
        &SynthConfig {
            fps: 25.0,
            ..base.clone()
        },
        2,
    );
    let (b, _) = generate_scene(
        &SynthConfig {
            fps: 50.0,
            ..base.clone()
        },
        2,
    );
    assert_eq!(b.num_frames(), 2 * a.num_frames() - 1);
    assert_eq!(a.pedestrians.len(), b.pedestrians.len());
    let mut compared = 0;
    for (pa, pb) in a.pedestrians.iter().zip(&b.pedestrians) {
        for f in 0..a.num_frames() {
            match (pa.poses[f], pb.poses[2 * f]) {
                (Some(x), Some(y)) => {
                    for (jx, jy) in x.iter().zip(y.iter()) {
                        for k in 0..3 {
                            assert!((jx[k] - jy[k]).abs() < 1e-9, "{} frame {f}", pa.id);
                        }
                    }
                    compared += 1;
                }
                (None, None) => {}
                (x, y) => panic!(
                    "{} frame {f}: presence differs ({} vs {})",
                    pa.id,
                    x.is_some(),
                    y.is_some()
                ),
            }
        }
    }
    assert!(compared > 100);
}
