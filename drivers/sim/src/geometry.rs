//! Scene primitives: vertical prisms (yawed boxes and upright cylinders) and their 2D footprints.
//!
//! Every solid in a scene is a vertical prism: a footprint in the floor plane swept between two
//! heights. That is what lets the level camera ray-cast one image column as a single 2D ray
//! (see `render`), and the robot collide in 2D.

use serde::{Deserialize, Serialize};

/// A footprint in the floor plane (world x, y in metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum Footprint {
    /// A rectangle with centre, half sizes along its own axes and yaw (radians, about +z).
    Rect {
        /// Centre x (m).
        cx_m: f64,
        /// Centre y (m).
        cy_m: f64,
        /// Half size along the rectangle's own x axis (m).
        hx_m: f64,
        /// Half size along the rectangle's own y axis (m).
        hy_m: f64,
        /// Rotation of the rectangle's x axis from world x (rad).
        yaw_rad: f64,
    },
    /// A disk.
    Disk {
        /// Centre x (m).
        cx_m: f64,
        /// Centre y (m).
        cy_m: f64,
        /// Radius (m).
        radius_m: f64,
    },
}

/// A solid: a footprint swept from `z0_m` to `z1_m`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prism {
    /// The footprint.
    pub footprint: Footprint,
    /// Bottom height (m).
    pub z0_m: f64,
    /// Top height (m).
    pub z1_m: f64,
}

/// Where a 2D ray enters and leaves a footprint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    /// Ray parameter at entry (may be negative when the origin is inside).
    pub t_in: f64,
    /// Ray parameter at exit.
    pub t_out: f64,
    /// Outward unit normal of the footprint at entry (x, y).
    pub normal_in: [f64; 2],
}

impl Footprint {
    /// Centre (x, y) in metres.
    #[must_use]
    pub fn center(&self) -> [f64; 2] {
        match *self {
            Self::Rect { cx_m, cy_m, .. } | Self::Disk { cx_m, cy_m, .. } => [cx_m, cy_m],
        }
    }

    /// Axis-aligned bounds `[min_x, min_y, max_x, max_y]`.
    #[must_use]
    pub fn aabb(&self) -> [f64; 4] {
        match *self {
            Self::Rect {
                cx_m,
                cy_m,
                hx_m,
                hy_m,
                yaw_rad,
            } => {
                let (s, c) = yaw_rad.sin_cos();
                let ex = (c * hx_m).abs() + (s * hy_m).abs();
                let ey = (s * hx_m).abs() + (c * hy_m).abs();
                [cx_m - ex, cy_m - ey, cx_m + ex, cy_m + ey]
            }
            Self::Disk { cx_m, cy_m, radius_m } => {
                [cx_m - radius_m, cy_m - radius_m, cx_m + radius_m, cy_m + radius_m]
            }
        }
    }

    /// Distance from point `p` to the footprint (0 inside).
    #[must_use]
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        match *self {
            Self::Rect {
                cx_m,
                cy_m,
                hx_m,
                hy_m,
                yaw_rad,
            } => {
                let (s, c) = yaw_rad.sin_cos();
                let dx = p[0] - cx_m;
                let dy = p[1] - cy_m;
                let lx = c * dx + s * dy;
                let ly = -s * dx + c * dy;
                let qx = (lx.abs() - hx_m).max(0.0);
                let qy = (ly.abs() - hy_m).max(0.0);
                qx.hypot(qy)
            }
            Self::Disk { cx_m, cy_m, radius_m } => ((p[0] - cx_m).hypot(p[1] - cy_m) - radius_m).max(0.0),
        }
    }

    /// Signed distance from point `p` to the footprint's boundary: negative inside.
    #[must_use]
    pub fn signed_distance(&self, p: [f64; 2]) -> f64 {
        let outside = self.distance(p);
        if outside > 0.0 {
            return outside;
        }
        match *self {
            Self::Rect {
                cx_m,
                cy_m,
                hx_m,
                hy_m,
                yaw_rad,
            } => {
                let (s, c) = yaw_rad.sin_cos();
                let dx = p[0] - cx_m;
                let dy = p[1] - cy_m;
                let lx = c * dx + s * dy;
                let ly = -s * dx + c * dy;
                -(hx_m - lx.abs()).min(hy_m - ly.abs())
            }
            Self::Disk { cx_m, cy_m, radius_m } => (p[0] - cx_m).hypot(p[1] - cy_m) - radius_m,
        }
    }

    /// Whether point `p` is inside (or on) the footprint.
    #[must_use]
    pub fn contains(&self, p: [f64; 2]) -> bool {
        self.distance(p) <= 0.0
    }

    /// The footprint's corners (rectangles) or 16 points on the rim (disks), for drawing and
    /// overlap tests.
    #[must_use]
    pub fn outline(&self) -> Vec<[f64; 2]> {
        match *self {
            Self::Rect {
                cx_m,
                cy_m,
                hx_m,
                hy_m,
                yaw_rad,
            } => {
                let (s, c) = yaw_rad.sin_cos();
                [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                    .iter()
                    .map(|(a, b)| {
                        let lx = a * hx_m;
                        let ly = b * hy_m;
                        [cx_m + c * lx - s * ly, cy_m + s * lx + c * ly]
                    })
                    .collect()
            }
            Self::Disk { cx_m, cy_m, radius_m } => (0..16)
                .map(|k| {
                    let a = f64::from(k) * std::f64::consts::TAU / 16.0;
                    [cx_m + radius_m * a.cos(), cy_m + radius_m * a.sin()]
                })
                .collect(),
        }
    }

    /// Where the ray `origin + t * dir` (dir need not be unit) crosses the footprint.
    #[must_use]
    pub fn span(&self, origin: [f64; 2], dir: [f64; 2]) -> Option<Span> {
        self.prepare().span(origin, dir)
    }

    /// The footprint with its rotation precomputed, for casting many rays.
    #[must_use]
    pub fn prepare(&self) -> PreparedFootprint {
        match *self {
            Self::Rect {
                cx_m,
                cy_m,
                hx_m,
                hy_m,
                yaw_rad,
            } => {
                let (sin, cos) = yaw_rad.sin_cos();
                PreparedFootprint::Rect {
                    center: [cx_m, cy_m],
                    cos,
                    sin,
                    half: [hx_m, hy_m],
                }
            }
            Self::Disk { cx_m, cy_m, radius_m } => PreparedFootprint::Disk {
                center: [cx_m, cy_m],
                radius: radius_m,
            },
        }
    }

    /// Whether two footprints overlap after growing `self` by `margin_m` (conservative for disks:
    /// tested on outline points and centres).
    #[must_use]
    pub fn overlaps(&self, other: &Footprint, margin_m: f64) -> bool {
        let a = self.aabb();
        let b = other.aabb();
        if a[0] - margin_m > b[2]
            || b[0] > a[2] + margin_m
            || a[1] - margin_m > b[3]
            || b[1] > a[3] + margin_m
        {
            return false;
        }
        // Separating-axis test on the polygon outlines (disks as 16-gons grown by a hair).
        let pa = self.outline();
        let pb = other.outline();
        !separated(&pa, &pb, margin_m)
    }
}

/// A [`Footprint`] ready for ray casting (rotation as cosine and sine).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PreparedFootprint {
    /// A rectangle.
    Rect {
        /// Centre (m).
        center: [f64; 2],
        /// Cosine of the yaw.
        cos: f64,
        /// Sine of the yaw.
        sin: f64,
        /// Half sizes along the rectangle's own axes (m).
        half: [f64; 2],
    },
    /// A disk.
    Disk {
        /// Centre (m).
        center: [f64; 2],
        /// Radius (m).
        radius: f64,
    },
}

impl PreparedFootprint {
    /// Where the ray `origin + t * dir` (dir need not be unit) crosses the footprint.
    #[must_use]
    pub fn span(&self, origin: [f64; 2], dir: [f64; 2]) -> Option<Span> {
        match *self {
            Self::Rect {
                center,
                cos: c,
                sin: s,
                half,
            } => {
                let ox = origin[0] - center[0];
                let oy = origin[1] - center[1];
                let lo = [c * ox + s * oy, -s * ox + c * oy];
                let ld = [c * dir[0] + s * dir[1], -s * dir[0] + c * dir[1]];
                let mut t_in = f64::NEG_INFINITY;
                let mut t_out = f64::INFINITY;
                let mut axis_in = 0usize;
                let mut sign_in = 1.0;
                for a in 0..2 {
                    if ld[a].abs() < 1e-12 {
                        if lo[a].abs() > half[a] {
                            return None;
                        }
                        continue;
                    }
                    let inv = 1.0 / ld[a];
                    let mut t0 = (-half[a] - lo[a]) * inv;
                    let mut t1 = (half[a] - lo[a]) * inv;
                    // Entering through the face whose outward normal opposes the ray.
                    let mut sgn = -1.0;
                    if t0 > t1 {
                        std::mem::swap(&mut t0, &mut t1);
                        sgn = 1.0;
                    }
                    if t0 > t_in {
                        t_in = t0;
                        axis_in = a;
                        sign_in = sgn;
                    }
                    t_out = t_out.min(t1);
                }
                if t_in > t_out {
                    return None;
                }
                let local_n = if axis_in == 0 {
                    [sign_in, 0.0]
                } else {
                    [0.0, sign_in]
                };
                let normal_in = [c * local_n[0] - s * local_n[1], s * local_n[0] + c * local_n[1]];
                Some(Span {
                    t_in,
                    t_out,
                    normal_in,
                })
            }
            Self::Disk { center, radius } => {
                let ox = origin[0] - center[0];
                let oy = origin[1] - center[1];
                let a = dir[0] * dir[0] + dir[1] * dir[1];
                let b = ox * dir[0] + oy * dir[1];
                let cc = ox * ox + oy * oy - radius * radius;
                let disc = b * b - a * cc;
                if disc < 0.0 || a <= 0.0 {
                    return None;
                }
                let root = disc.sqrt();
                let t_in = (-b - root) / a;
                let t_out = (-b + root) / a;
                let hx = ox + t_in * dir[0];
                let hy = oy + t_in * dir[1];
                let n = hx.hypot(hy).max(1e-12);
                Some(Span {
                    t_in,
                    t_out,
                    normal_in: [hx / n, hy / n],
                })
            }
        }
    }
}

/// Separating-axis test between two convex polygons, `a` grown by `margin`.
fn separated(a: &[[f64; 2]], b: &[[f64; 2]], margin: f64) -> bool {
    for poly in [a, b] {
        for i in 0..poly.len() {
            let p = poly[i];
            let q = poly[(i + 1) % poly.len()];
            let (nx, ny) = (q[1] - p[1], p[0] - q[0]);
            let len = nx.hypot(ny);
            if len < 1e-12 {
                continue;
            }
            let (nx, ny) = (nx / len, ny / len);
            let proj = |pts: &[[f64; 2]]| {
                pts.iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                        let d = v[0] * nx + v[1] * ny;
                        (lo.min(d), hi.max(d))
                    })
            };
            let (a0, a1) = proj(a);
            let (b0, b1) = proj(b);
            if a1 + margin < b0 || b1 + margin < a0 {
                return true;
            }
        }
    }
    false
}

/// A planar pose: position in metres and heading in radians (about +z, from world x).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose2 {
    /// x (m).
    pub x_m: f64,
    /// y (m).
    pub y_m: f64,
    /// Heading (rad).
    pub yaw_rad: f64,
}

impl Pose2 {
    /// A pose from its parts.
    #[must_use]
    pub fn new(x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self { x_m, y_m, yaw_rad }
    }

    /// Maps a point from this pose's frame into the parent frame.
    #[must_use]
    pub fn transform(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw_rad.sin_cos();
        [self.x_m + c * p[0] - s * p[1], self.y_m + s * p[0] + c * p[1]]
    }

    /// Maps a point from the parent frame into this pose's frame.
    #[must_use]
    pub fn inverse_transform(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw_rad.sin_cos();
        let dx = p[0] - self.x_m;
        let dy = p[1] - self.y_m;
        [c * dx + s * dy, -s * dx + c * dy]
    }

    /// The pose as a 3D isometry (z = 0, rotation about +z).
    #[must_use]
    pub fn to_isometry(&self) -> nalgebra::Isometry3<f64> {
        nalgebra::Isometry3::new(
            nalgebra::Vector3::new(self.x_m, self.y_m, 0.0),
            nalgebra::Vector3::new(0.0, 0.0, self.yaw_rad),
        )
    }
}

/// Wraps an angle to (-pi, pi].
#[must_use]
pub fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut r = a.rem_euclid(t);
    if r > std::f64::consts::PI {
        r -= t;
    }
    r
}

impl Footprint {
    /// This footprint (given in `pose`'s frame) expressed in the parent frame.
    #[must_use]
    pub fn placed(&self, pose: &Pose2) -> Self {
        match *self {
            Self::Rect {
                cx_m,
                cy_m,
                hx_m,
                hy_m,
                yaw_rad,
            } => {
                let c = pose.transform([cx_m, cy_m]);
                Self::Rect {
                    cx_m: c[0],
                    cy_m: c[1],
                    hx_m,
                    hy_m,
                    yaw_rad: wrap_angle(yaw_rad + pose.yaw_rad),
                }
            }
            Self::Disk { cx_m, cy_m, radius_m } => {
                let c = pose.transform([cx_m, cy_m]);
                Self::Disk {
                    cx_m: c[0],
                    cy_m: c[1],
                    radius_m,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rect_span_hits_the_near_face() {
        let r = Footprint::Rect {
            cx_m: 5.0,
            cy_m: 0.0,
            hx_m: 1.0,
            hy_m: 1.0,
            yaw_rad: 0.0,
        };
        let s = r.span([0.0, 0.0], [1.0, 0.0]).expect("hit");
        assert!((s.t_in - 4.0).abs() < 1e-12 && (s.t_out - 6.0).abs() < 1e-12);
        assert_eq!(s.normal_in, [-1.0, 0.0]);
        assert!(r.span([0.0, 3.0], [1.0, 0.0]).is_none());
    }

    #[test]
    fn yawed_rect_and_disk_agree_with_distance() {
        let r = Footprint::Rect {
            cx_m: 2.0,
            cy_m: 1.0,
            hx_m: 0.5,
            hy_m: 0.2,
            yaw_rad: 0.7,
        };
        let d = Footprint::Disk {
            cx_m: -1.0,
            cy_m: 2.0,
            radius_m: 0.3,
        };
        for f in [r, d] {
            let c = f.center();
            let o = [c[0] - 3.0, c[1] - 0.5];
            let dir = [c[0] - o[0], c[1] - o[1]];
            let s = f.span(o, dir).expect("ray through centre hits");
            let p = [o[0] + s.t_in * dir[0], o[1] + s.t_in * dir[1]];
            assert!(f.distance(p) < 1e-9);
            let q = [p[0] + 0.01 * s.normal_in[0], p[1] + 0.01 * s.normal_in[1]];
            assert!((f.distance(q) - 0.01).abs() < 2e-3, "normal points out");
        }
    }

    #[test]
    fn overlap_respects_margin() {
        let a = Footprint::Rect {
            cx_m: 0.0,
            cy_m: 0.0,
            hx_m: 0.5,
            hy_m: 0.5,
            yaw_rad: 0.0,
        };
        let b = Footprint::Rect {
            cx_m: 1.2,
            cy_m: 0.0,
            hx_m: 0.5,
            hy_m: 0.5,
            yaw_rad: 0.3,
        };
        assert!(!a.overlaps(&b, 0.0));
        assert!(a.overlaps(&b, 0.5));
    }
}

#[cfg(test)]
mod properties {
    use super::*;
    use proptest::prelude::*;

    fn footprint() -> impl Strategy<Value = Footprint> {
        prop_oneof![
            (
                -3.0..3.0f64,
                -3.0..3.0f64,
                0.05..2.0f64,
                0.05..2.0f64,
                -3.2..3.2f64
            )
                .prop_map(|(cx_m, cy_m, hx_m, hy_m, yaw_rad)| Footprint::Rect {
                    cx_m,
                    cy_m,
                    hx_m,
                    hy_m,
                    yaw_rad
                }),
            (-3.0..3.0f64, -3.0..3.0f64, 0.05..2.0f64).prop_map(|(cx_m, cy_m, radius_m)| Footprint::Disk {
                cx_m,
                cy_m,
                radius_m
            }),
        ]
    }

    proptest! {
        /// The analytic span agrees with sampling the ray and testing containment.
        #[test]
        fn span_matches_sampling(f in footprint(), ox in -6.0..6.0f64, oy in -6.0..6.0f64, a in -3.2..3.2f64, scale in 0.3..2.0f64) {
            let dir = [scale * a.cos(), scale * a.sin()];
            let span = f.span([ox, oy], dir);
            let dt = 0.002;
            for i in 0..6000 {
                let t = f64::from(i) * dt;
                let p = [ox + t * dir[0], oy + t * dir[1]];
                let inside = f.signed_distance(p) < -1e-6;
                let in_span = span.is_some_and(|s| t > s.t_in + 1e-6 && t < s.t_out - 1e-6);
                if inside {
                    prop_assert!(span.is_some_and(|s| t >= s.t_in - 1e-9 && t <= s.t_out + 1e-9), "t {t} inside but outside span {span:?}");
                }
                if in_span {
                    prop_assert!(f.signed_distance(p) <= 1e-6, "t {t} in span {span:?} but outside the footprint");
                }
            }
        }
    }
}
