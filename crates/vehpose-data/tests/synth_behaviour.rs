//! The vehicles carry information about the pedestrians' futures.

use vehpose_data::Scene;
use vehpose_data::synth::{
    Encounter, InteractionStats, SynthConfig, generate_scene, simulate_encounter,
};

fn root(s: &Scene, f: usize) -> [f64; 3] {
    s.pedestrians[0].poses[f].expect("the pedestrian is always present")[0]
}

#[test]
fn courteous_and_assertive_drivers_lead_to_different_pedestrian_futures() {
    let courteous = simulate_encounter(&Encounter {
        courteous: true,
        ..Encounter::default()
    });
    let assertive = simulate_encounter(&Encounter {
        courteous: false,
        ..Encounter::default()
    });
    let t_c = courteous
        .crossing_start_s
        .expect("crosses in front of the courteous car");
    let t_a = assertive
        .crossing_start_s
        .expect("crosses after the assertive car");
    // The courteous driver slows down for the waiting pedestrian, who goes first.
    assert!(
        courteous.vehicle_min_speed < 6.0,
        "courteous min speed {}",
        courteous.vehicle_min_speed
    );
    assert!(t_c < courteous.vehicle_passed_s.unwrap_or(f64::INFINITY));
    // The assertive driver keeps its speed; the pedestrian waits until it has passed.
    assert!(
        assertive.vehicle_min_speed > 0.95 * 11.0,
        "assertive min speed {}",
        assertive.vehicle_min_speed
    );
    let passed = assertive
        .vehicle_passed_s
        .expect("the assertive car passes");
    assert!(
        t_a >= passed,
        "started at {t_a} before the car passed at {passed}"
    );
    assert!(t_a - t_c > 1.5, "start times {t_c} vs {t_a}");
    assert_eq!(assertive.stats.waited_for_vehicle, 1);
    assert_eq!(assertive.stats.started_after_vehicle, 1);
    assert_eq!(courteous.stats.waited_for_vehicle, 0);

    // Same pedestrian, same past: the same root and legs until the first one starts to move
    // (the trunk turns towards the car, which is where the two cars differ)...
    let (a, c) = (&assertive.scene, &courteous.scene);
    assert_eq!(a.num_frames(), c.num_frames());
    let fps = 25.0;
    let until = (t_c * fps) as usize;
    assert!(until > 10);
    for f in 0..until {
        let (pa, pc) = (
            a.pedestrians[0].poses[f].unwrap(),
            c.pedestrians[0].poses[f].unwrap(),
        );
        assert_eq!(pa[..7], pc[..7], "frame {f}");
        for (ja, jc) in pa.iter().zip(pc.iter()) {
            let d = ((ja[0] - jc[0]).powi(2) + (ja[1] - jc[1]).powi(2) + (ja[2] - jc[2]).powi(2))
                .sqrt();
            assert!(d < 0.05, "frame {f}: joints {d} m apart");
        }
    }
    // ...and two seconds after the courteous start they are far apart.
    let f = ((t_c + 2.0) * fps) as usize;
    let (ra, rc) = (root(a, f), root(c, f));
    let d = ((ra[0] - rc[0]).powi(2) + (ra[1] - rc[1]).powi(2)).sqrt();
    assert!(
        d > 1.5,
        "roots only {d} m apart two seconds after the courteous start"
    );
    // The vehicles differ only in their driving; the courteous one is still before the
    // crosswalk when the pedestrian steps off.
    assert_eq!(a.vehicles.len(), 1);
    assert_eq!(c.vehicles.len(), 1);
}

#[test]
fn without_a_vehicle_the_pedestrian_just_goes() {
    let none = simulate_encounter(&Encounter {
        with_vehicle: false,
        ..Encounter::default()
    });
    let assertive = simulate_encounter(&Encounter {
        courteous: false,
        ..Encounter::default()
    });
    assert!(none.scene.vehicles.is_empty());
    let t0 = none.crossing_start_s.unwrap();
    assert!(t0 < 2.5, "look + reaction only: {t0}");
    assert!(assertive.crossing_start_s.unwrap() > t0 + 1.5);
    assert_eq!(none.stats.vehicle_triggered, 0);
}

#[test]
fn a_far_assertive_car_does_not_hold_the_pedestrian() {
    // A car 90 m away at 9 m/s (10 s) is outside every critical gap.
    let far = simulate_encounter(&Encounter {
        courteous: false,
        vehicle_distance_m: 70.0,
        vehicle_speed: 7.0,
        ..Encounter::default()
    });
    let none = simulate_encounter(&Encounter {
        with_vehicle: false,
        ..Encounter::default()
    });
    assert_eq!(far.crossing_start_s, none.crossing_start_s);
}

#[test]
fn sets_have_many_vehicle_triggered_changes() {
    let cfg = SynthConfig {
        duration_s: 12.0,
        ..SynthConfig::default()
    };
    let mut total = InteractionStats::default();
    for i in 0..10 {
        total.merge(&generate_scene(&cfg, i).1);
    }
    eprintln!("{total}");
    assert!(total.crossings >= 40, "{total}");
    assert!(total.waited_for_vehicle >= 12, "{total}");
    assert!(total.started_after_vehicle >= 6, "{total}");
    assert!(total.started_on_yield >= 2, "{total}");
    assert!(
        total.stepped_back + total.hesitated + total.sped_up >= 3,
        "{total}"
    );
    assert!(total.yielding_vehicles >= 5, "{total}");
    assert!(total.vehicle_triggered * 10 >= total.pedestrians, "{total}");
    assert!(
        total.vehicle_triggered
            <= total.waited_for_vehicle
                + total.started_after_vehicle
                + total.sped_up
                + total.stepped_back
                + total.hesitated
    );
}

#[test]
fn no_traffic_means_no_vehicle_triggered_changes() {
    let cfg = SynthConfig {
        duration_s: 10.0,
        vehicles_per_lane_per_s: 0.0,
        ..SynthConfig::default()
    };
    let mut total = InteractionStats::default();
    for i in 0..4 {
        let (s, st) = generate_scene(&cfg, i);
        assert!(s.vehicles.is_empty());
        total.merge(&st);
    }
    assert!(total.crossings > 5, "{total}");
    assert_eq!(total.vehicle_triggered, 0, "{total}");
}

#[test]
fn rolling_prob_sets_who_walks_on_at_a_clear_curb() {
    let rolled = |rolling_prob: f64| {
        let cfg = SynthConfig {
            duration_s: 10.0,
            crosser_fraction: 0.7,
            rolling_prob,
            ..SynthConfig::default()
        };
        let mut total = InteractionStats::default();
        for i in 0..6 {
            total.merge(&generate_scene(&cfg, i).1);
        }
        total
    };
    let (never, default, always) = (rolled(0.0), rolled(0.6), rolled(1.0));
    assert_eq!(never.rolling_crossings, 0, "{never}");
    assert!(default.rolling_crossings > 0, "{default}");
    assert!(
        always.rolling_crossings > default.rolling_crossings,
        "{default}\n{always}"
    );
    let bad = SynthConfig {
        rolling_prob: 1.5,
        ..SynthConfig::default()
    };
    let err = bad.validate().unwrap_err().to_string();
    assert!(err.contains("rolling_prob"), "{err}");
}
