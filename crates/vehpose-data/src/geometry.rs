//! Vehicle boxes and their corner conventions (SPEC §1, Waymo order), plus the small
//! geometric helpers the rest of the crate shares.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Euclidean distance between two 3D points.
pub fn dist3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let mut r = (a + PI).rem_euclid(2.0 * PI) - PI;
    if r <= -PI {
        r += 2.0 * PI;
    }
    r
}

/// Interpolates from angle `a` to `b` along the shorter arc (`t` in [0, 1]); the result is
/// wrapped to (−π, π].
pub fn lerp_angle(a: f64, b: f64, t: f64) -> f64 {
    wrap_angle(a + wrap_angle(b - a) * t)
}

/// A 3D bounding box of a vehicle: center, size and yaw, world frame (z up), metres.
///
/// `length` runs along the heading, `width` across it; `heading` is the yaw of the box's
/// +x axis, counter-clockwise from the world +x axis, in radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VehicleBox {
    pub center: [f64; 3],
    pub length: f64,
    pub width: f64,
    pub height: f64,
    pub heading: f64,
}

/// Number of box corners.
pub const NUM_CORNERS: usize = 8;
/// Coordinate values of one box's corners in a flat buffer (corner-major, x y z):
/// `NUM_CORNERS × 3`.
pub const CORNER_VALUES: usize = NUM_CORNERS * 3;

/// The 12 edges of a box as corner index pairs: bottom face, top face, vertical edges.
pub const BOX_EDGES: [(usize, usize); 12] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 0),
    (4, 5),
    (5, 6),
    (6, 7),
    (7, 4),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

impl VehicleBox {
    /// The 8 corners in the Waymo order: bottom face (z − h/2) first, then the top face,
    /// each counter-clockwise seen from above starting at the front-left corner
    /// (+l/2, +w/2), (−l/2, +w/2), (−l/2, −w/2), (+l/2, −w/2); world = R_z(heading)·local + center.
    pub fn corners(&self) -> [[f64; 3]; NUM_CORNERS] {
        let (s, c) = self.heading.sin_cos();
        let (hl, hw, hh) = (self.length / 2.0, self.width / 2.0, self.height / 2.0);
        let local = [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)];
        let mut out = [[0.0; 3]; NUM_CORNERS];
        for (face, dz) in [-hh, hh].into_iter().enumerate() {
            for (k, &(lx, ly)) in local.iter().enumerate() {
                out[face * 4 + k] = [
                    self.center[0] + c * lx - s * ly,
                    self.center[1] + s * lx + c * ly,
                    self.center[2] + dz,
                ];
            }
        }
        out
    }

    /// Whether the point lies inside the box grown by `margin` on every side.
    pub fn contains(&self, p: [f64; 3], margin: f64) -> bool {
        let (s, c) = self.heading.sin_cos();
        let (dx, dy, dz) = (
            p[0] - self.center[0],
            p[1] - self.center[1],
            p[2] - self.center[2],
        );
        let lx = c * dx + s * dy;
        let ly = -s * dx + c * dy;
        lx.abs() <= self.length / 2.0 + margin
            && ly.abs() <= self.width / 2.0 + margin
            && dz.abs() <= self.height / 2.0 + margin
    }

    /// Whether every field is a finite number and the size is non-negative.
    pub fn is_valid(&self) -> bool {
        self.center.iter().all(|v| v.is_finite())
            && [self.length, self.width, self.height]
                .iter()
                .all(|v| v.is_finite() && *v >= 0.0)
            && self.heading.is_finite()
    }
}

/// Horizontal distance (m) from the point `(x, y)` to the footprint of a box given by its
/// corners in the Waymo order (the bottom face, corners 0–3, a rectangle): 0 inside it.
pub fn footprint_distance(corners: &[[f64; 3]], x: f64, y: f64) -> f64 {
    let (c0, c1, c3) = (corners[0], corners[1], corners[3]);
    // Half extents along the length (front → back edge) and the width (left → right).
    let ex = [(c0[0] - c1[0]) / 2.0, (c0[1] - c1[1]) / 2.0];
    let ey = [(c0[0] - c3[0]) / 2.0, (c0[1] - c3[1]) / 2.0];
    let (hl, hw) = (ex[0].hypot(ex[1]), ey[0].hypot(ey[1]));
    // Unit axes; a degenerate (zero-length) side takes the normal of the other.
    let ux = if hl > 1e-12 {
        [ex[0] / hl, ex[1] / hl]
    } else if hw > 1e-12 {
        [ey[1] / hw, -ey[0] / hw]
    } else {
        [1.0, 0.0]
    };
    let center = [
        (corners[0][0] + corners[2][0]) / 2.0,
        (corners[0][1] + corners[2][1]) / 2.0,
    ];
    let d = [x - center[0], y - center[1]];
    let along = (d[0] * ux[0] + d[1] * ux[1]).abs() - hl;
    let across = (-d[0] * ux[1] + d[1] * ux[0]).abs() - hw;
    along.max(0.0).hypot(across.max(0.0))
}

/// How the vehicle encoder groups the 8 corners before pooling (SPEC §1; the paper's
/// ablation, Table 3). Every group of one grouping has the same number of corners.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum CornerGrouping {
    /// 1 group: all 8 corners.
    All,
    /// 2 groups: front face and back face.
    FrontBack,
    /// 4 groups: the vertical edges.
    VerticalEdges,
    /// 6 groups: the faces.
    Faces,
    /// 8 groups: each corner alone.
    Corners,
    /// 12 groups: each edge (the paper's default).
    Edges,
}

const G1: [&[usize]; 1] = [&[0, 1, 2, 3, 4, 5, 6, 7]];
const G2: [&[usize]; 2] = [&[0, 3, 7, 4], &[1, 2, 6, 5]];
const G4: [&[usize]; 4] = [&[0, 4], &[1, 5], &[2, 6], &[3, 7]];
const G6: [&[usize]; 6] = [
    &[0, 1, 2, 3], // bottom
    &[4, 5, 6, 7], // top
    &[0, 3, 7, 4], // front (+l/2)
    &[1, 2, 6, 5], // back (−l/2)
    &[0, 1, 5, 4], // left (+w/2)
    &[3, 2, 6, 7], // right (−w/2)
];
const G8: [&[usize]; 8] = [&[0], &[1], &[2], &[3], &[4], &[5], &[6], &[7]];
const G12: [&[usize]; 12] = [
    &[0, 1],
    &[1, 2],
    &[2, 3],
    &[3, 0],
    &[4, 5],
    &[5, 6],
    &[6, 7],
    &[7, 4],
    &[0, 4],
    &[1, 5],
    &[2, 6],
    &[3, 7],
];

impl CornerGrouping {
    /// All groupings, by increasing group count.
    pub const ALL: [CornerGrouping; 6] = [
        CornerGrouping::All,
        CornerGrouping::FrontBack,
        CornerGrouping::VerticalEdges,
        CornerGrouping::Faces,
        CornerGrouping::Corners,
        CornerGrouping::Edges,
    ];

    /// The grouping with `n` groups (1, 2, 4, 6, 8 or 12).
    pub fn from_count(n: usize) -> Option<Self> {
        Self::ALL.into_iter().find(|g| g.count() == n)
    }

    /// Number of groups B_V.
    pub fn count(self) -> usize {
        self.groups().len()
    }

    /// The corner indices of each group.
    pub fn groups(self) -> &'static [&'static [usize]] {
        match self {
            CornerGrouping::All => &G1,
            CornerGrouping::FrontBack => &G2,
            CornerGrouping::VerticalEdges => &G4,
            CornerGrouping::Faces => &G6,
            CornerGrouping::Corners => &G8,
            CornerGrouping::Edges => &G12,
        }
    }

    /// Corners per group (the same for every group of a grouping).
    pub fn group_size(self) -> usize {
        self.groups()[0].len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        dist3(a, b) < 1e-12
    }

    #[test]
    fn footprint_distance_of_a_turned_box() {
        // A 4 × 2 m box at (10, 5) turned by 90°: its footprint spans x 9..11, y 3..7.
        let b = VehicleBox {
            center: [10.0, 5.0, 0.75],
            length: 4.0,
            width: 2.0,
            height: 1.5,
            heading: std::f64::consts::FRAC_PI_2,
        };
        let c = b.corners();
        let d = |x, y| footprint_distance(&c, x, y);
        assert!(d(10.0, 5.0) < 1e-12 && d(10.9, 6.9) < 1e-12, "inside");
        assert!((d(10.0, 8.0) - 1.0).abs() < 1e-12, "1 m beyond the front");
        assert!((d(6.0, 5.0) - 3.0).abs() < 1e-12, "3 m beside it");
        assert!(
            (d(12.0, 8.0) - 2f64.sqrt()).abs() < 1e-12,
            "diagonal from a corner"
        );
        // A box of no size is a point.
        let p = VehicleBox {
            length: 0.0,
            width: 0.0,
            ..b
        }
        .corners();
        assert!((footprint_distance(&p, 13.0, 9.0) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn corners_axis_aligned_box_by_hand() {
        let b = VehicleBox {
            center: [10.0, 20.0, 1.0],
            length: 4.0,
            width: 2.0,
            height: 2.0,
            heading: 0.0,
        };
        let c = b.corners();
        let want = [
            [12.0, 21.0, 0.0],
            [8.0, 21.0, 0.0],
            [8.0, 19.0, 0.0],
            [12.0, 19.0, 0.0],
            [12.0, 21.0, 2.0],
            [8.0, 21.0, 2.0],
            [8.0, 19.0, 2.0],
            [12.0, 19.0, 2.0],
        ];
        for k in 0..8 {
            assert!(
                close(c[k], want[k]),
                "corner {k}: {:?} vs {:?}",
                c[k],
                want[k]
            );
        }
    }

    #[test]
    fn corners_quarter_turn_and_half_turns() {
        // heading +π/2: the front points to +y; front-left (+l/2,+w/2) goes to (−w/2, +l/2).
        let b = VehicleBox {
            center: [0.0, 0.0, 0.5],
            length: 4.0,
            width: 2.0,
            height: 1.0,
            heading: std::f64::consts::FRAC_PI_2,
        };
        let c = b.corners();
        assert!(close(c[0], [-1.0, 2.0, 0.0]));
        assert!(close(c[1], [-1.0, -2.0, 0.0]));
        assert!(close(c[2], [1.0, -2.0, 0.0]));
        assert!(close(c[3], [1.0, 2.0, 0.0]));
        assert!(close(c[4], [-1.0, 2.0, 1.0]));
        // heading +π and −π describe the same box: front to −x.
        for h in [PI, -PI] {
            let b = VehicleBox { heading: h, ..b };
            let c = b.corners();
            assert!(dist3(c[0], [-2.0, -1.0, 0.0]) < 1e-12, "{h}: {:?}", c[0]);
            assert!(dist3(c[2], [2.0, 1.0, 0.0]) < 1e-12);
            assert!(dist3(c[7], [-2.0, 1.0, 1.0]) < 1e-12);
        }
    }

    #[test]
    fn edges_have_the_box_dimensions() {
        let b = VehicleBox {
            center: [3.0, -2.0, 0.8],
            length: 4.5,
            width: 1.9,
            height: 1.6,
            heading: 0.7,
        };
        let c = b.corners();
        let lens: Vec<f64> = BOX_EDGES.iter().map(|&(i, j)| dist3(c[i], c[j])).collect();
        let want = [4.5, 1.9, 4.5, 1.9, 4.5, 1.9, 4.5, 1.9, 1.6, 1.6, 1.6, 1.6];
        for (k, (&l, &w)) in lens.iter().zip(want.iter()).enumerate() {
            assert!((l - w).abs() < 1e-12, "edge {k}: {l} vs {w}");
        }
        // Seen from above, the bottom face runs counter-clockwise (positive signed area).
        let mut area = 0.0;
        for k in 0..4 {
            let (p, q) = (c[k], c[(k + 1) % 4]);
            area += p[0] * q[1] - q[0] * p[1];
        }
        assert!((area / 2.0 - 4.5 * 1.9).abs() < 1e-9);
    }

    #[test]
    fn groupings_cover_all_corners() {
        for g in CornerGrouping::ALL {
            let mut hits = [0usize; 8];
            for grp in g.groups() {
                assert_eq!(grp.len(), g.group_size(), "{g:?}");
                for &c in grp.iter() {
                    hits[c] += 1;
                }
            }
            let per_corner = match g {
                CornerGrouping::Faces | CornerGrouping::Edges => 3,
                _ => 1,
            };
            assert!(hits.iter().all(|&h| h == per_corner), "{g:?}: {hits:?}");
            assert_eq!(CornerGrouping::from_count(g.count()), Some(g));
        }
        assert_eq!(CornerGrouping::ALL.map(|g| g.count()), [1, 2, 4, 6, 8, 12]);
        // The edge grouping is exactly the edge list.
        for (grp, &(a, b)) in CornerGrouping::Edges.groups().iter().zip(BOX_EDGES.iter()) {
            assert_eq!(*grp, &[a, b]);
        }
        // Faces are faces: their 4 corners share one local coordinate.
        let b = VehicleBox {
            center: [0.0; 3],
            length: 4.0,
            width: 2.0,
            height: 1.0,
            heading: 0.0,
        };
        let c = b.corners();
        for face in CornerGrouping::Faces.groups() {
            let shared = (0..3).any(|ax| face.iter().all(|&k| c[k][ax] == c[face[0]][ax]));
            assert!(shared, "{face:?} is not a face");
        }
        // The front face is at +l/2.
        assert!(G2[0].iter().all(|&k| c[k][0] == 2.0));
    }

    #[test]
    fn angles_wrap_and_interpolate_the_short_way() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        let m = lerp_angle(PI - 0.1, -PI + 0.1, 0.5);
        assert!((m.abs() - PI).abs() < 1e-12, "{m}");
        assert!((lerp_angle(0.2, 0.4, 0.5) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn contains_respects_heading() {
        let b = VehicleBox {
            center: [0.0, 0.0, 1.0],
            length: 4.0,
            width: 2.0,
            height: 2.0,
            heading: std::f64::consts::FRAC_PI_2,
        };
        assert!(b.contains([0.0, 1.9, 1.0], 0.0));
        assert!(!b.contains([1.9, 0.0, 1.0], 0.0));
    }
}
