//! Temporal resampling (SPEC §3): any frame rate to any other, positions linearly, heading
//! along the shorter arc, and never across a gap longer than a set limit — there the agent
//! is absent.
//!
//! For a target time `t`, each track looks at its own present samples: the last one at or
//! before `t` and the first one at or after it. A sample exactly at `t` is copied; otherwise
//! the two are interpolated when they are at most `max_gap` apart, so short detection
//! dropouts are bridged and long absences are not. Times outside a track's first..last
//! present sample are absent (no extrapolation).

use crate::error::{Error, Result};
use crate::geometry::{VehicleBox, lerp_angle};
use crate::interactions::Interactions;
use crate::scene::{BoxTrack, PedestrianTrack, Scene, US_PER_S, VehicleTrack};
use crate::skeleton::Pose;

/// Parameters of a resampling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResampleOptions {
    /// Target frame rate in Hz.
    pub fps: f64,
    /// Longest time between two present samples that may be interpolated across, seconds.
    /// The default 0.25 s bridges one missing frame at 10 Hz but not two.
    pub max_gap_s: f64,
}

/// The default longest gap between present samples that resampling bridges (s).
pub const MAX_GAP_S: f64 = 0.25;

/// The highest frame rate resampling writes (motion capture's rates are 100–240 Hz).
pub const MAX_FPS: f64 = 1000.0;

impl ResampleOptions {
    /// Resampling to `fps` with the default gap limit.
    pub fn new(fps: f64) -> Self {
        Self {
            fps,
            max_gap_s: MAX_GAP_S,
        }
    }

    /// Checks that both values are finite and positive, and the rate at most
    /// [`MAX_FPS`] (a rate of a million frames per second filled 3 GB in 8 s).
    pub fn validate(&self) -> Result<()> {
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= MAX_FPS) {
            return Err(Error::Invalid(format!(
                "target frame rate must be a positive number of at most {MAX_FPS} fps, got {}",
                self.fps
            )));
        }
        if !(self.max_gap_s.is_finite() && self.max_gap_s >= 0.0) {
            return Err(Error::Invalid(format!(
                "maximum gap must be a non-negative number of seconds, got {}",
                self.max_gap_s
            )));
        }
        Ok(())
    }
}

/// Values that can be interpolated between two samples (`w` = 0 gives `a`, 1 gives `b`).
pub trait Interpolate: Copy {
    fn interpolate(a: &Self, b: &Self, w: f64) -> Self;
}

impl Interpolate for Pose {
    fn interpolate(a: &Self, b: &Self, w: f64) -> Self {
        let mut out = *a;
        for (o, (pa, pb)) in out.iter_mut().zip(a.iter().zip(b.iter())) {
            for k in 0..3 {
                o[k] = pa[k] + (pb[k] - pa[k]) * w;
            }
        }
        out
    }
}

impl Interpolate for VehicleBox {
    fn interpolate(a: &Self, b: &Self, w: f64) -> Self {
        let lerp = |x: f64, y: f64| x + (y - x) * w;
        VehicleBox {
            center: [
                lerp(a.center[0], b.center[0]),
                lerp(a.center[1], b.center[1]),
                lerp(a.center[2], b.center[2]),
            ],
            length: lerp(a.length, b.length),
            width: lerp(a.width, b.width),
            height: lerp(a.height, b.height),
            heading: lerp_angle(a.heading, b.heading, w),
        }
    }
}

/// A regular time base from `start_us` to at most `end_us` at `fps`: frame k at
/// `start_us + round(k · 10⁶ / fps)` (integer microseconds, no drift).
pub fn time_base(start_us: i64, end_us: i64, fps: f64) -> Vec<i64> {
    let mut out = Vec::new();
    if end_us < start_us || !(fps.is_finite() && fps > 0.0) {
        return out;
    }
    let span = (end_us - start_us) as f64;
    let n = (span * fps / US_PER_S + 1e-9).floor() as i64;
    out.reserve(n as usize + 1);
    for k in 0..=n {
        let t = start_us + (k as f64 * US_PER_S / fps).round() as i64;
        if t <= end_us {
            out.push(t);
        }
    }
    out
}

/// Resamples one track given at `src_t` onto `dst_t` (both strictly increasing).
pub fn resample_track<T: Interpolate>(
    src_t: &[i64],
    values: &[Option<T>],
    dst_t: &[i64],
    max_gap_us: i64,
) -> Vec<Option<T>> {
    debug_assert_eq!(src_t.len(), values.len());
    // Present samples only, so dropouts count as gaps.
    let present: Vec<(i64, &T)> = src_t
        .iter()
        .zip(values.iter())
        .filter_map(|(&t, v)| v.as_ref().map(|v| (t, v)))
        .collect();
    let mut out = Vec::with_capacity(dst_t.len());
    let mut j = 0; // first present sample with time >= t (targets increase)
    for &t in dst_t {
        while j < present.len() && present[j].0 < t {
            j += 1;
        }
        let value = match present.get(j) {
            Some(&(tb, vb)) if tb == t => Some(*vb),
            Some(&(tb, vb)) if j > 0 => {
                let (ta, va) = present[j - 1];
                (tb - ta <= max_gap_us)
                    .then(|| T::interpolate(va, vb, (t - ta) as f64 / (tb - ta) as f64))
            }
            _ => None,
        };
        out.push(value);
    }
    out
}

/// Resamples a whole scene onto a regular time base at `opts.fps` that starts at the
/// scene's first frame. Tracks left with no present frame are kept (all absent) so agent
/// ids stay stable; callers that write files drop them.
pub fn resample_scene(scene: &Scene, opts: &ResampleOptions) -> Result<Scene> {
    opts.validate()?;
    scene.validate().map_err(|d| Error::Scene {
        scene: scene.id.clone(),
        message: d.to_string(),
    })?;
    let src = &scene.timestamps_us;
    let dst = match (src.first(), src.last()) {
        (Some(&a), Some(&b)) => time_base(a, b, opts.fps),
        _ => Vec::new(),
    };
    let gap = (opts.max_gap_s * US_PER_S).round() as i64;
    Ok(Scene {
        id: scene.id.clone(),
        source: scene.source.clone(),
        split: scene.split,
        pedestrians: scene
            .pedestrians
            .iter()
            .map(|p| PedestrianTrack {
                id: p.id.clone(),
                poses: resample_track(src, &p.poses, &dst, gap),
            })
            .collect(),
        vehicles: scene
            .vehicles
            .iter()
            .map(|v| VehicleTrack {
                id: v.id.clone(),
                category: v.category.clone(),
                boxes: resample_track(src, &v.boxes, &dst, gap),
            })
            .collect(),
        box_tracks: scene
            .box_tracks
            .iter()
            .map(|b| BoxTrack {
                id: b.id.clone(),
                category: b.category.clone(),
                boxes: resample_track(src, &b.boxes, &dst, gap),
            })
            .collect(),
        // Events are times, kept; effects are per frame, kept only on the same time base.
        interactions: Interactions {
            events: scene.interactions.events.clone(),
            effects: scene.interactions.effects.clone().filter(|_| dst == *src),
        },
        timestamps_us: dst,
    })
}

/// Resamples every scene of `set` and writes the result as a new scene set at `out`,
/// shard by shard in parallel (memory bounded by one shard per worker). Tracks with no
/// present frame after resampling are dropped. The output keeps the input's skeleton.
pub fn resample_set(
    set: &crate::format::SceneSet,
    opts: &ResampleOptions,
    out: &std::path::Path,
    write: crate::format::WriteOptions,
) -> Result<crate::format::Manifest> {
    use rayon::prelude::*;
    opts.validate()?;
    let write = crate::format::WriteOptions {
        skeleton: set.skeleton(),
        ..write
    };
    let per_shard = write.scenes_per_shard.max(1);
    let writer = crate::format::SceneSetWriter::create(out, write)?;
    let shards = set.len().div_ceil(per_shard);
    (0..shards).into_par_iter().try_for_each(|k| {
        let scenes = (k * per_shard..((k + 1) * per_shard).min(set.len()))
            .map(|i| {
                let mut s = resample_scene(&set.read_scene(i)?, opts)?;
                s.pedestrians
                    .retain(|p| p.poses.iter().any(Option::is_some));
                s.vehicles.retain(|v| v.boxes.iter().any(Option::is_some));
                s.box_tracks.retain(|b| b.boxes.iter().any(Option::is_some));
                let mut kept = std::mem::take(&mut s.interactions);
                kept.retain_tracks_of(&s);
                s.interactions = kept;
                Ok(s)
            })
            .collect::<Result<Vec<_>>>()?;
        writer.write_shard(k, &scenes)
    })?;
    writer.finish()
}

/// The not-a-knot cubic spline through `y` at 0, 1, …, n − 1 (n ≥ 4) evaluated at each
/// of `xs` (within 0 ..= n − 1): what scipy's `interp1d(kind="cubic")` gives on uniform
/// knots, the interpolation of Waymo-3DSkelMo's windows (SPEC §2a).
///
/// With unit spacing the spline's second derivatives `M` solve
/// `M[i−1] + 4 M[i] + M[i+1] = 6 (y[i+1] − 2 y[i] + y[i−1])` for the interior knots, and
/// not-a-knot (one cubic over the first two and over the last two intervals) adds
/// `M[0] − 2 M[1] + M[2] = 0` and its mirror; substituting those into the first and last
/// interior equations gives `M[1]` and `M[n−2]` directly, and the rest is tridiagonal.
///
/// # Panics
/// With fewer than 4 values (a protocol is checked for that before it is used).
pub fn cubic_not_a_knot(y: &[f64], xs: &[f64]) -> Vec<f64> {
    let n = y.len();
    assert!(n >= 4, "a not-a-knot cubic spline needs 4 values, got {n}");
    let d = |i: usize| 6.0 * (y[i + 1] - 2.0 * y[i] + y[i - 1]);
    let mut m = vec![0.0; n];
    m[1] = d(1) / 6.0;
    m[n - 2] = d(n - 2) / 6.0;
    // Thomas algorithm over M[2] ..= M[n−3] (rows 1 4 1), M[1] and M[n−2] known.
    let inner = n.saturating_sub(4);
    if inner > 0 {
        let mut c = vec![0.0; inner];
        let mut r = vec![0.0; inner];
        for k in 0..inner {
            let i = k + 2;
            let mut rhs = d(i);
            if k == 0 {
                rhs -= m[1];
            }
            if k == inner - 1 {
                rhs -= m[n - 2];
            }
            let (prev_c, prev_r) = if k == 0 {
                (0.0, 0.0)
            } else {
                (c[k - 1], r[k - 1])
            };
            let denom = 4.0 - prev_c;
            c[k] = 1.0 / denom;
            r[k] = (rhs - prev_r) / denom;
        }
        for k in (0..inner).rev() {
            let next = if k + 1 < inner { m[k + 3] } else { 0.0 };
            m[k + 2] = r[k] - c[k] * next;
        }
    }
    m[0] = 2.0 * m[1] - m[2];
    m[n - 1] = 2.0 * m[n - 2] - m[n - 3];
    xs.iter()
        .map(|&x| {
            let i = (x.floor().max(0.0) as usize).min(n - 2);
            let t = x - i as f64;
            let s = 1.0 - t;
            s * y[i] + t * y[i + 1] + ((s * s * s - s) * m[i] + (t * t * t - t) * m[i + 1]) / 6.0
        })
        .collect()
}

/// Window `start .. start + source_frames` of `scene` for the pedestrians `peds` and the
/// vehicles `vehs` (all present throughout), each coordinate interpolated by
/// [`cubic_not_a_knot`] onto `frames` frames spread evenly over the same span (timestamps
/// rounded to µs): the frames a cubic protocol's window is read from (SPEC §2a). Joints and
/// box centers and sizes are interpolated as they are, headings unwrapped first. The tracks
/// are `peds` and `vehs` in the given order; the scene's box-only tracks are left out.
///
/// # Panics
/// When a track is absent in the window or the window leaves the scene.
pub fn cubic_window(
    scene: &Scene,
    start: usize,
    source_frames: usize,
    frames: usize,
    peds: &[usize],
    vehs: &[usize],
) -> Scene {
    let span = (source_frames - 1) as f64;
    let xs: Vec<f64> = (0..frames)
        .map(|k| k as f64 * span / (frames - 1) as f64)
        .collect();
    let t0 = scene.timestamps_us[start] as f64;
    let t1 = scene.timestamps_us[start + source_frames - 1] as f64;
    let timestamps_us = xs
        .iter()
        .map(|x| (t0 + (t1 - t0) * x / span).round() as i64)
        .collect();
    let range = start..start + source_frames;
    let spline = |series: Vec<f64>| cubic_not_a_knot(&series, &xs);
    let pedestrians = peds
        .iter()
        .map(|&p| {
            let track = &scene.pedestrians[p];
            let src: Vec<Pose> = track.poses[range.clone()]
                .iter()
                .map(|x| x.expect("present in window"))
                .collect();
            let mut poses = vec![[[0.0; 3]; crate::skeleton::NUM_JOINTS]; frames];
            for j in 0..crate::skeleton::NUM_JOINTS {
                for a in 0..3 {
                    for (f, v) in spline(src.iter().map(|q| q[j][a]).collect())
                        .into_iter()
                        .enumerate()
                    {
                        poses[f][j][a] = v;
                    }
                }
            }
            PedestrianTrack {
                id: track.id.clone(),
                poses: poses.into_iter().map(Some).collect(),
            }
        })
        .collect();
    let vehicles = vehs
        .iter()
        .map(|&v| {
            let track = &scene.vehicles[v];
            let src: Vec<VehicleBox> = track.boxes[range.clone()]
                .iter()
                .map(|x| x.expect("present in window"))
                .collect();
            let mut heading = Vec::with_capacity(src.len());
            for b in &src {
                let h = match heading.last() {
                    None => b.heading,
                    Some(&prev) => prev + crate::geometry::wrap_angle(b.heading - prev),
                };
                heading.push(h);
            }
            let field = |f: fn(&VehicleBox) -> f64| spline(src.iter().map(f).collect());
            let (cx, cy, cz) = (
                field(|b| b.center[0]),
                field(|b| b.center[1]),
                field(|b| b.center[2]),
            );
            let (l, w, h) = (field(|b| b.length), field(|b| b.width), field(|b| b.height));
            let yaw = spline(heading);
            let boxes = (0..frames)
                .map(|f| {
                    Some(VehicleBox {
                        center: [cx[f], cy[f], cz[f]],
                        length: l[f],
                        width: w[f],
                        height: h[f],
                        heading: crate::geometry::wrap_angle(yaw[f]),
                    })
                })
                .collect();
            VehicleTrack {
                id: track.id.clone(),
                category: track.category.clone(),
                boxes,
            }
        })
        .collect();
    Scene {
        id: scene.id.clone(),
        source: scene.source.clone(),
        split: scene.split,
        timestamps_us,
        pedestrians,
        vehicles,
        box_tracks: Vec::new(),
        interactions: Default::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::wrap_angle;

    fn pose_at(p: [f64; 3]) -> Pose {
        let mut pose = [[0.0; 3]; 15];
        for (j, q) in pose.iter_mut().enumerate() {
            *q = [p[0] + j as f64 * 0.01, p[1], p[2] + j as f64 * 0.1];
        }
        pose
    }

    fn times(fps: f64, secs: f64) -> Vec<i64> {
        time_base(0, (secs * US_PER_S) as i64, fps)
    }

    #[test]
    fn time_base_has_exact_integer_steps() {
        let t = times(25.0, 2.0);
        assert_eq!(t.len(), 51);
        assert!(t.windows(2).all(|w| w[1] - w[0] == 40_000));
        let t = time_base(0, 1_000_000, 30.0);
        assert_eq!(t.len(), 31);
        assert_eq!(t[1], 33_333);
        assert_eq!(t[2], 66_667);
        assert_eq!(*t.last().unwrap(), 1_000_000);
    }

    #[test]
    fn constant_velocity_10_to_25_hz_within_1e_5() {
        let v = [1.3, -0.7, 0.05];
        let p0 = [12.0, -40.0, 0.9];
        let src = times(10.0, 3.0);
        let at = |t: i64| {
            let s = t as f64 / US_PER_S;
            [p0[0] + v[0] * s, p0[1] + v[1] * s, p0[2] + v[2] * s]
        };
        let vals: Vec<Option<Pose>> = src.iter().map(|&t| Some(pose_at(at(t)))).collect();
        let dst = times(25.0, 3.0);
        let out = resample_track(&src, &vals, &dst, 250_000);
        for (k, &t) in dst.iter().enumerate() {
            let want = pose_at(at(t));
            let got = out[k].expect("present");
            for j in 0..15 {
                for a in 0..3 {
                    assert!((got[j][a] - want[j][a]).abs() < 1e-5, "t={t} j={j}");
                }
            }
        }
    }

    #[test]
    fn circle_with_heading_across_pi_within_1e_5() {
        // A vehicle driving a circle of radius 5 m at 0.5 rad/s, sampled at 200 Hz: linear
        // interpolation's chord error is r(ωΔt)²/8 ≈ 4e-6 m; the heading is linear in time
        // and wraps through ±π several times.
        let (r, w) = (5.0, 0.5);
        let at = |t: i64| {
            let s = t as f64 / US_PER_S;
            VehicleBox {
                center: [r * (w * s).cos(), r * (w * s).sin(), 0.8],
                length: 4.5,
                width: 1.9,
                height: 1.6,
                heading: wrap_angle(w * s + std::f64::consts::FRAC_PI_2),
            }
        };
        let src = times(200.0, 20.0);
        let vals: Vec<Option<VehicleBox>> = src.iter().map(|&t| Some(at(t))).collect();
        for fps in [25.0, 10.0, 30.0, 7.0] {
            let dst = times(fps, 20.0);
            let out = resample_track(&src, &vals, &dst, 250_000);
            for (k, &t) in dst.iter().enumerate() {
                let (got, want) = (out[k].unwrap(), at(t));
                for a in 0..3 {
                    assert!((got.center[a] - want.center[a]).abs() < 1e-5, "{fps} t={t}");
                }
                assert!(
                    wrap_angle(got.heading - want.heading).abs() < 1e-5,
                    "{fps} t={t}"
                );
            }
        }
    }

    #[test]
    fn heading_takes_the_short_way_round() {
        let a = VehicleBox {
            center: [0.0; 3],
            length: 4.0,
            width: 2.0,
            height: 1.5,
            heading: 3.0,
        };
        let b = VehicleBox { heading: -3.0, ..a };
        let m = VehicleBox::interpolate(&a, &b, 0.5);
        assert!(
            (m.heading.abs() - std::f64::consts::PI).abs() < 1e-12,
            "{}",
            m.heading
        );
        let q = VehicleBox::interpolate(&a, &b, 0.25);
        assert!((q.heading - (3.0 + (2.0 * std::f64::consts::PI - 6.0) / 4.0)).abs() < 1e-12);
    }

    #[test]
    fn gaps_are_not_bridged_and_short_dropouts_are() {
        let src = times(10.0, 4.0); // 41 frames
        let mut vals: Vec<Option<Pose>> = src
            .iter()
            .map(|&t| Some(pose_at([t as f64 / US_PER_S, 0.0, 0.0])))
            .collect();
        // A 1 s hole: frames 10..=19 absent (present samples at 0.9 s and 2.0 s).
        for v in &mut vals[10..20] {
            *v = None;
        }
        // One dropped frame at 3.0 s (present at 2.9 s and 3.1 s: 0.2 s apart).
        vals[30] = None;
        let dst = times(25.0, 4.0);
        let out = resample_track(&src, &vals, &dst, 250_000);
        for (k, &t) in dst.iter().enumerate() {
            let s = t as f64 / US_PER_S;
            let inside_hole = s > 0.9 + 1e-9 && s < 2.0 - 1e-9;
            assert_eq!(out[k].is_none(), inside_hole, "t={s}");
            if let Some(p) = out[k] {
                assert!((p[0][0] - s).abs() < 1e-9, "t={s}");
            }
        }
        // With a zero gap limit only exact hits survive (every 0.2 s here).
        let out = resample_track(&src, &vals, &dst, 0);
        let hits = out.iter().filter(|v| v.is_some()).count();
        let exact = dst
            .iter()
            .filter(|&&t| src.iter().zip(&vals).any(|(&ts, v)| ts == t && v.is_some()))
            .count();
        assert_eq!(hits, exact);
        assert_eq!(exact, 21 - 5 - 1);
        // No extrapolation before the first or after the last sample.
        let late: Vec<i64> = vec![-40_000, 4_040_000];
        assert!(
            resample_track(&src, &vals, &late, 1_000_000)
                .iter()
                .all(Option::is_none)
        );
    }

    #[test]
    fn scene_resampling_keeps_ids_and_rejects_bad_rates() {
        let src = times(10.0, 1.0);
        let scene = Scene {
            id: "s".into(),
            source: "test".into(),
            split: None,
            timestamps_us: src.clone(),
            pedestrians: vec![PedestrianTrack {
                id: "p1".into(),
                poses: src.iter().map(|_| Some(pose_at([0.0; 3]))).collect(),
            }],
            vehicles: vec![],
            box_tracks: vec![],
            interactions: Default::default(),
        };
        let out = resample_scene(&scene, &ResampleOptions::new(25.0)).unwrap();
        assert_eq!(out.num_frames(), 26);
        assert_eq!(out.pedestrians[0].id, "p1");
        assert_eq!(out.validate(), Ok(()));
        assert!(resample_scene(&scene, &ResampleOptions::new(0.0)).is_err());
        assert!(resample_scene(&scene, &ResampleOptions::new(f64::NAN)).is_err());
    }
}
