//! The RGB-D renderer: an exact ray caster over the scene's vertical prisms.
//!
//! Because the camera is level and every solid is a vertical prism, all pixels of one image column
//! share one horizontal ray. Each column is cast once in 2D against every footprint, giving a
//! sorted list of spans `[t_in, t_out]` (t is the z-depth along the optical axis); each pixel then
//! only intersects its height line `h(t) = h_cam - y t` with the spans' height ranges, stopping at
//! the first wall. Floor and ceiling are planes. The cost is O(columns × solids + pixels × spans
//! before the first wall) instead of O(pixels × solids).
//!
//! Besides colour and depth the renderer fills an instance-id buffer and, per object, the visible
//! pixel count and the *amodal* pixel count (pixels the object would cover with nothing in front),
//! which the detector needs for its visible fraction.

use crate::appearance::{PreparedMaterial, round_f64};
use crate::camera::{CameraConfig, Intrinsics};
use crate::geometry::{Pose2, PreparedFootprint};
use crate::rng;
use crate::scene::{PartRole, Scene};

/// One rendered frame. Buffers are row-major, `width * height` pixels.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RgbdFrame {
    /// Pinhole intrinsics of the image.
    pub intrinsics: Option<Intrinsics>,
    /// Colour, 3 bytes per pixel (r, g, b).
    pub rgb8: Vec<u8>,
    /// Depth in units of `depth_scale_m`; 0 = no reading.
    pub depth_z16: Vec<u16>,
    /// Metres per depth unit.
    pub depth_scale_m: f64,
    /// Ground-truth instance id per pixel; 0 = walls, floor, ceiling.
    pub instance_id: Vec<u16>,
}

impl RgbdFrame {
    /// Image width (px).
    #[must_use]
    pub fn width(&self) -> u32 {
        self.intrinsics.map_or(0, |k| k.width)
    }

    /// Image height (px).
    #[must_use]
    pub fn height(&self) -> u32 {
        self.intrinsics.map_or(0, |k| k.height)
    }

    /// Depth at pixel `(u, v)` in metres; `None` for missing readings or outside the image.
    #[must_use]
    pub fn depth_m(&self, u: u32, v: u32) -> Option<f64> {
        let w = self.width();
        if u >= w || v >= self.height() {
            return None;
        }
        let d = *self.depth_z16.get((v * w + u) as usize)?;
        (d > 0).then(|| f64::from(d) * self.depth_scale_m)
    }
}

/// Per-object pixel counts of one frame, indexed by instance id (index 0 unused).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct InstancePixels {
    /// Pixels where the object is the first surface hit.
    pub visible_px: Vec<u32>,
    /// Pixels the object would cover with nothing in front, inside the image (computed for
    /// objects with at least one visible pixel, 0 for the others).
    pub amodal_px: Vec<u32>,
    /// Visible bounding box `[u0, v0, u1, v1]` (inclusive), for objects with visible pixels.
    pub visible_box: Vec<[u32; 4]>,
}

#[derive(Debug, Clone, Copy)]
struct Solid {
    footprint: PreparedFootprint,
    /// The footprint's bounding circle, grown by [`BOUND_MARGIN_M`]: centre and radius.
    bound: ([f64; 2], f64),
    z0: f64,
    z1: f64,
    /// 0 for walls, otherwise the object's instance id.
    owner: u16,
    material: PreparedMaterial,
}

/// One image column's horizontal ray and its visible spans `spans[start..end]`.
#[derive(Debug, Clone, Copy)]
struct Column {
    start: usize,
    end: usize,
    dir: [f64; 2],
    norm: f64,
}

#[derive(Debug, Clone, Copy)]
struct SpanHit {
    t_in: f64,
    t_out: f64,
    z0: f64,
    z1: f64,
    /// [`Renderer::shade`] of a pixel of this column that sees the span's side (it does not depend on the
    /// pixel's row), taken once here.
    side_shade: f32,
    solid: u32,
    owner: u16,
}

/// Renders one scene; keeps the scene's solids and scratch buffers between frames.
#[derive(Debug, Clone)]
pub struct Renderer {
    solids: Vec<Solid>,
    floor: PreparedMaterial,
    ceiling: PreparedMaterial,
    wall_height_m: f64,
    ambient: f32,
    light_dir: [f64; 3],
    n_objects: usize,
    spans: Vec<SpanHit>,
    column_start: Vec<usize>,
    columns: Vec<Column>,
    depth_m: Vec<f32>,
    amodal_scratch: Vec<(u16, u32, u32)>,
}

/// Nearest depth the ray caster reports (m).
const NEAR_M: f64 = 0.01;

/// How much the bounding circles that skip the exact ray test are grown (m): far more than any rounding of
/// that test, so that a solid it would report is never skipped.
const BOUND_MARGIN_M: f64 = 1e-3;

/// Whether the ray `cam + t · dir` (`d2` = |dir|², `dn` = |dir|) can meet the circle `bound` at some
/// t > [`NEAR_M`]: false when the circle is off the ray's line (|dir| × distance > |dir| × r) or its far
/// side is behind NEAR_M. No division: a column asks it of every solid, and the exact test it spares
/// takes two. `dir` must not be zero (a column's is at least a unit vector).
#[inline]
fn may_reach(bound: ([f64; 2], f64), cam: [f64; 2], dir: [f64; 2], d2: f64, dn: f64) -> bool {
    debug_assert!(d2 > 0.0, "a ray needs a direction");
    let (c, r) = bound;
    let (ex, ey) = (c[0] - cam[0], c[1] - cam[1]);
    let cross = ex * dir[1] - ey * dir[0];
    cross * cross <= r * r * d2 && ex * dir[0] + ey * dir[1] + r * dn > NEAR_M * d2
}

/// The bounding circle of a footprint, grown by [`BOUND_MARGIN_M`].
fn bound_of(footprint: &PreparedFootprint) -> ([f64; 2], f64) {
    match *footprint {
        PreparedFootprint::Rect { center, half, .. } => (
            center,
            (half[0] * half[0] + half[1] * half[1]).sqrt() + BOUND_MARGIN_M,
        ),
        PreparedFootprint::Disk { center, radius } => (center, radius + BOUND_MARGIN_M),
    }
}

impl Renderer {
    /// Prepares `scene` for rendering with lighting from its appearance domain.
    #[must_use]
    pub fn new(scene: &Scene, ambient: f64, light_dir: [f64; 3]) -> Self {
        let mut solids: Vec<Solid> = scene
            .walls
            .iter()
            .map(|w| {
                let footprint = w.footprint.prepare();
                Solid {
                    footprint,
                    bound: bound_of(&footprint),
                    z0: w.z0_m,
                    z1: w.z1_m,
                    owner: 0,
                    material: scene.structure.wall.prepare(),
                }
            })
            .collect();
        for o in &scene.objects {
            for p in &o.parts {
                let material = match p.role {
                    PartRole::Main => o.appearance.main,
                    PartRole::Secondary => o.appearance.secondary,
                };
                let footprint = p.prism.footprint.prepare();
                solids.push(Solid {
                    footprint,
                    bound: bound_of(&footprint),
                    z0: p.prism.z0_m,
                    z1: p.prism.z1_m,
                    owner: o.instance_id,
                    material: material.prepare(),
                });
            }
        }
        let n = (light_dir[0].powi(2) + light_dir[1].powi(2) + light_dir[2].powi(2))
            .sqrt()
            .max(1e-9);
        Self {
            solids,
            floor: scene.structure.floor.prepare(),
            ceiling: scene.structure.ceiling.prepare(),
            wall_height_m: scene.wall_height_m,
            ambient: ambient.clamp(0.0, 1.0) as f32,
            light_dir: light_dir.map(|c| c / n),
            n_objects: scene.objects.len(),
            spans: Vec::new(),
            column_start: Vec::new(),
            columns: Vec::new(),
            depth_m: Vec::new(),
            amodal_scratch: Vec::new(),
        }
    }

    /// Renders the view of a camera on a robot at `world_from_base` into `frame` and `pixels`,
    /// reusing their buffers. `frame_index` seeds the depth noise.
    pub fn render(
        &mut self,
        camera: &CameraConfig,
        world_from_base: &Pose2,
        frame_index: u64,
        frame: &mut RgbdFrame,
        pixels: &mut InstancePixels,
    ) {
        let k = camera.intrinsics();
        let (w, h) = (k.width as usize, k.height as usize);
        frame.intrinsics = Some(k);
        frame.depth_scale_m = camera.depth_scale_m;
        frame.rgb8.resize(w * h * 3, 0);
        frame.depth_z16.resize(w * h, 0);
        frame.instance_id.resize(w * h, 0);
        self.depth_m.resize(w * h, 0.0);
        let n_ids = self.n_objects + 1;
        pixels.visible_px.clear();
        pixels.visible_px.resize(n_ids, 0);
        pixels.amodal_px.clear();
        pixels.amodal_px.resize(n_ids, 0);
        pixels.visible_box.clear();
        pixels.visible_box.resize(n_ids, [u32::MAX, u32::MAX, 0, 0]);

        let (sin_yaw, cos_yaw) = world_from_base.yaw_rad.sin_cos();
        let forward = [cos_yaw, sin_yaw];
        let right = [sin_yaw, -cos_yaw];
        let cam = world_from_base.transform([camera.forward_offset_m, 0.0]);
        let hc = camera.height_m;
        let ceiling = self.wall_height_m;
        // Pass 1, per column: the 2D spans of every solid, sorted, cut after the first wall.
        self.spans.clear();
        self.column_start.clear();
        self.columns.clear();
        for u in 0..w {
            let x = (u as f64 - k.cx) / k.fx;
            let dir = [forward[0] + x * right[0], forward[1] + x * right[1]];
            let start = self.spans.len();
            self.column_start.push(start);
            let d2 = dir[0] * dir[0] + dir[1] * dir[1];
            let dn = d2.sqrt();
            let norm = (dir[0] * dir[0] + dir[1] * dir[1] + 1.0).sqrt();
            for (i, s) in self.solids.iter().enumerate() {
                if !may_reach(s.bound, cam, dir, d2, dn) {
                    continue;
                }
                if let Some(sp) = s.footprint.span(cam, dir)
                    && sp.t_out > NEAR_M
                {
                    self.spans.push(SpanHit {
                        t_in: sp.t_in,
                        t_out: sp.t_out,
                        z0: s.z0,
                        z1: s.z1,
                        side_shade: self.shade([sp.normal_in[0], sp.normal_in[1], 0.0], dir, 0.0, norm),
                        solid: i as u32,
                        owner: s.owner,
                    });
                }
            }
            let col = &mut self.spans[start..];
            col.sort_unstable_by(|a, b| a.t_in.total_cmp(&b.t_in));
            // Everything behind the first wall is hidden; walls span floor to ceiling.
            let t_wall = col
                .iter()
                .filter(|s| s.owner == 0 && s.z0 <= 0.0 && s.z1 >= ceiling)
                .map(|s| s.t_in.max(NEAR_M))
                .fold(f64::INFINITY, f64::min);
            let visible_end = col.iter().position(|s| s.t_in > t_wall).unwrap_or(col.len());
            self.columns.push(Column {
                start,
                end: start + visible_end,
                dir,
                norm,
            });
        }

        // Pass 2, row by row (so writes are sequential): the nearest hit along each pixel's ray.
        for v in 0..h {
            let y = (v as f64 - k.cy) / k.fy;
            let recip_y = if y.abs() > 1e-12 { 1.0 / y } else { 0.0 };
            for (u, column) in self.columns.iter().enumerate() {
                let col = &self.spans[column.start..column.end];
                let dir = column.dir;
                // Floor (y > 0) or ceiling (y < 0) first.
                let (mut best, mut nz) = if y > 1e-12 {
                    (hc * recip_y, 1.0)
                } else if y < -1e-12 {
                    ((hc - ceiling) * recip_y, -1.0)
                } else {
                    (f64::INFINITY, 0.0)
                };
                let mut hit: Option<usize> = None;
                // Until a side is hit, the surface is horizontal: its normal is [0, 0, nz].
                let mut side_shade = None;
                for (j, s) in col.iter().enumerate() {
                    if s.t_in >= best {
                        break;
                    }
                    let (zlo, zhi) = if y > 1e-12 {
                        ((hc - s.z1) * recip_y, (hc - s.z0) * recip_y)
                    } else if y < -1e-12 {
                        ((hc - s.z0) * recip_y, (hc - s.z1) * recip_y)
                    } else if s.z0 <= hc && hc <= s.z1 {
                        (f64::NEG_INFINITY, f64::INFINITY)
                    } else {
                        continue;
                    };
                    let lo = s.t_in.max(zlo).max(NEAR_M);
                    let hi = s.t_out.min(zhi);
                    if lo <= hi && lo < best {
                        best = lo;
                        hit = Some(j);
                        if lo == s.t_in {
                            side_shade = Some(s.side_shade);
                        } else {
                            nz = if y > 0.0 { 1.0 } else { -1.0 };
                            side_shade = None;
                        }
                    }
                }
                let px = v * w + u;
                let world = [cam[0] + best * dir[0], cam[1] + best * dir[1], hc - best * y];
                let (material, owner) = match hit {
                    Some(j) => (&self.solids[col[j].solid as usize].material, col[j].owner),
                    None if nz > 0.0 => (&self.floor, 0),
                    None => (&self.ceiling, 0),
                };
                let albedo = material.albedo(world);
                let shade = side_shade.unwrap_or_else(|| self.shade([0.0, 0.0, nz], dir, y, column.norm));
                for (out, a) in frame.rgb8[px * 3..px * 3 + 3].iter_mut().zip(albedo) {
                    *out = (a * shade * 255.0).clamp(0.0, 255.0) as u8;
                }
                self.depth_m[px] = if best.is_finite() { best as f32 } else { 0.0 };
                frame.instance_id[px] = owner;
                if owner != 0 {
                    let id = usize::from(owner);
                    pixels.visible_px[id] += 1;
                    let b = &mut pixels.visible_box[id];
                    b[0] = b[0].min(u as u32);
                    b[1] = b[1].min(v as u32);
                    b[2] = b[2].max(u as u32);
                    b[3] = b[3].max(v as u32);
                }
            }
        }
        self.amodal(&k, hc, pixels);
        self.encode_depth(camera, frame_index, frame);
    }

    /// Brightness of a surface of `normal` seen along column direction `dir` (`norm` = |(dir, 1)|) at row
    /// height `y`: ambient plus Lambert and a headlight term. For a side (`normal[2]` = 0) the row does not
    /// matter: `normal[2] · y` is ±0, which the absolute value forgets.
    #[inline]
    fn shade(&self, normal: [f64; 3], dir: [f64; 2], y: f64, norm: f64) -> f32 {
        let lambert =
            (normal[0] * self.light_dir[0] + normal[1] * self.light_dir[1] + normal[2] * self.light_dir[2])
                .max(0.0);
        let head = ((normal[0] * dir[0] + normal[1] * dir[1] - normal[2] * y) / norm).abs();
        self.ambient + (1.0 - self.ambient) * (0.55 * lambert as f32 + 0.45 * head as f32)
    }

    /// Counts, per visible object, the pixels it would cover with nothing in front.
    fn amodal(&mut self, k: &Intrinsics, hc: f64, pixels: &mut InstancePixels) {
        let h = k.height as i64;
        for u in 0..self.column_start.len() {
            let start = self.column_start[u];
            let end = self.column_start.get(u + 1).copied().unwrap_or(self.spans.len());
            self.amodal_scratch.clear();
            for s in &self.spans[start..end] {
                if s.owner == 0 || pixels.visible_px[usize::from(s.owner)] == 0 {
                    continue;
                }
                let a = s.t_in.max(NEAR_M);
                let b = s.t_out;
                if b <= a {
                    continue;
                }
                // Over t in [a, b] the rays through [z0, z1] have y in [min (hc-z1)/t, max (hc-z0)/t].
                let y_lo = ((hc - s.z1) / a).min((hc - s.z1) / b);
                let y_hi = ((hc - s.z0) / a).max((hc - s.z0) / b);
                let v0 = ((y_lo * k.fy + k.cy).ceil() as i64).max(0);
                let v1 = ((y_hi * k.fy + k.cy).floor() as i64).min(h - 1);
                if v1 >= v0 {
                    self.amodal_scratch.push((s.owner, v0 as u32, v1 as u32));
                }
            }
            self.amodal_scratch.sort_unstable();
            let mut i = 0;
            while i < self.amodal_scratch.len() {
                let (owner, mut lo, mut hi) = self.amodal_scratch[i];
                let mut count = 0u32;
                i += 1;
                while i < self.amodal_scratch.len() && self.amodal_scratch[i].0 == owner {
                    let (_, a, b) = self.amodal_scratch[i];
                    if a > hi + 1 {
                        count += hi - lo + 1;
                        lo = a;
                        hi = b;
                    } else {
                        hi = hi.max(b);
                    }
                    i += 1;
                }
                count += hi - lo + 1;
                pixels.amodal_px[usize::from(owner)] += count;
            }
        }
        // Visible pixels are always part of the amodal area; guard against rounding at span edges.
        for (a, v) in pixels.amodal_px.iter_mut().zip(&pixels.visible_px) {
            *a = (*a).max(*v);
        }
    }

    /// True depth to z16, with the RealSense-like noise model when enabled.
    fn encode_depth(&self, camera: &CameraConfig, frame_index: u64, frame: &mut RgbdFrame) {
        let k = camera.intrinsics();
        let (w, h) = (k.width as usize, k.height as usize);
        let noise = &camera.noise;
        let scale = 1.0 / camera.depth_scale_m;
        let seed = rng::hash(&[noise.seed, frame_index, 0x6465_7074]);
        for v in 0..h {
            for u in 0..w {
                let px = v * w + u;
                let z = f64::from(self.depth_m[px]);
                let mut z_out = z;
                if noise.enabled && z > 0.0 {
                    let hp = rng::hash(&[seed, px as u64]);
                    let edge = {
                        let near =
                            |q: usize| (f64::from(self.depth_m[q]) - z).abs() > noise.edge_jump_ratio * z;
                        (u > 0 && near(px - 1))
                            || (u + 1 < w && near(px + 1))
                            || (v > 0 && near(px - w))
                            || (v + 1 < h && near(px + w))
                    };
                    let p_drop = if edge { noise.edge_dropout } else { noise.dropout };
                    if rng::unit(hp) < p_drop {
                        z_out = 0.0;
                    } else {
                        z_out = z + noise.sigma_per_m2
                            * z
                            * z
                            * rng::normal_from(rng::mix64(hp), rng::mix64(hp ^ 0x5555));
                    }
                }
                frame.depth_z16[px] = if z_out >= camera.min_depth_m.max(1e-6) && z_out <= camera.max_depth_m
                {
                    round_f64(z_out * scale).clamp(1.0, f64::from(u16::MAX)) as u16
                } else {
                    0
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Footprint;
    use crate::rng::Rng;

    /// The bounding-circle test never skips a solid the exact test reports ahead of NEAR_M: random rectangles
    /// and disks, rays through random points of them, grazing their corners and edges, and from inside.
    #[test]
    fn the_bound_skips_only_what_the_exact_test_would_drop() {
        let mut r = Rng::new(5);
        let (mut reported, mut skipped) = (0, 0);
        for i in 0..200_000 {
            let footprint = if i % 3 == 0 {
                Footprint::Disk {
                    cx_m: r.range(-8.0, 8.0),
                    cy_m: r.range(-8.0, 8.0),
                    radius_m: r.range(0.05, 1.5),
                }
            } else {
                Footprint::Rect {
                    cx_m: r.range(-8.0, 8.0),
                    cy_m: r.range(-8.0, 8.0),
                    hx_m: r.range(0.01, if i % 3 == 1 { 6.0 } else { 1.0 }),
                    hy_m: r.range(0.01, 1.0),
                    yaw_rad: r.range(-3.2, 3.2),
                }
            }
            .prepare();
            let cam = [r.range(-9.0, 9.0), r.range(-9.0, 9.0)];
            let (c, radius) = bound_of(&footprint);
            // Aim at the centre, a point near the bound's edge (grazing), or anywhere.
            let a = r.range(0.0, std::f64::consts::TAU);
            let rho = match i % 4 {
                0 => 0.0,
                1 | 2 => radius - BOUND_MARGIN_M * r.range(0.0, 1.5),
                _ => r.range(0.0, 3.0 * radius),
            };
            let target = [c[0] + rho * a.cos(), c[1] + rho * a.sin()];
            let scale = r.range(0.2, 3.0);
            let dir = [(target[0] - cam[0]) * scale, (target[1] - cam[1]) * scale];
            let d2 = dir[0] * dir[0] + dir[1] * dir[1];
            let hit = footprint.span(cam, dir).is_some_and(|sp| sp.t_out > NEAR_M);
            let may = may_reach((c, radius), cam, dir, d2, d2.sqrt());
            assert!(
                may || !hit,
                "skipped a hit: {footprint:?} from {cam:?} along {dir:?}"
            );
            reported += usize::from(hit);
            skipped += usize::from(!may);
        }
        // Both branches were exercised.
        assert!(
            reported > 10_000 && skipped > 10_000,
            "{reported} hits, {skipped} skipped"
        );
    }
}
