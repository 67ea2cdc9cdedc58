//! A procedural scene for the map's benchmarks, long run and frame-level tests: box-shaped objects in a room (or on
//! an open floor), rendered to z16 depth and instance labels by a tiny ray caster, with a synthetic detector whose
//! class scores waver with the viewing angle. Not a simulator: the real one lives under `drivers/sim`.

#![allow(dead_code)] // each including target uses a different part

use std::f64::consts::PI;
use std::io::Write;
use std::path::Path;

use lookaround_map::{DepthImage, Detection, Frame, MaskView, PinholeIntrinsics};
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// One box-shaped object.
#[derive(Debug, Clone, Copy)]
pub struct SceneBox {
    pub min_m: [f64; 3],
    pub max_m: [f64; 3],
    pub class: usize,
    pub confused_with: usize,
}

/// Boxes on a floor at z = 0, optionally inside a room (walls and ceiling of an axis-aligned box).
#[derive(Debug, Clone)]
pub struct Scene {
    pub boxes: Vec<SceneBox>,
    pub room: Option<([f64; 3], [f64; 3])>,
}

/// Pinhole camera of the renderer.
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Camera {
    /// A camera with the simulator's 79° horizontal field of view.
    pub fn hfov79(width: u32, height: u32) -> Self {
        let fx = f64::from(width) / 2.0 / (79.0f64.to_radians() / 2.0).tan();
        Self {
            width,
            height,
            fx,
            fy: fx,
            cx: f64::from(width) / 2.0 - 0.5,
            cy: f64::from(height) / 2.0 - 0.5,
        }
    }
}

/// Metres per depth unit of the rendered z16 images.
pub const DEPTH_SCALE: f64 = 0.001;

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

impl Scene {
    /// A 10 m × 8 m × 3 m room with `n` boxes along its walls and in the middle.
    pub fn room(n: usize, seed: u64) -> Self {
        let mut rng = Lcg(seed);
        let mut boxes = Vec::new();
        for i in 0..n {
            let a = i as f64 / n as f64 * 2.0 * PI;
            let (r_x, r_y) = if i % 3 == 0 { (1.5, 1.0) } else { (3.8, 2.8) };
            let (x, y) = (r_x * a.cos(), r_y * a.sin());
            let (sx, sy, sz) = (
                0.4 + rng.next() * 0.8,
                0.4 + rng.next() * 0.8,
                0.4 + rng.next() * 1.0,
            );
            let class = i % 6;
            boxes.push(SceneBox {
                min_m: [x - sx / 2.0, y - sy / 2.0, 0.0],
                max_m: [x + sx / 2.0, y + sy / 2.0, sz],
                class,
                confused_with: (class + 1 + (i / 6) % 5) % 6,
            });
        }
        Self {
            boxes,
            room: Some(([-5.0, -4.0, -0.01], [5.0, 4.0, 3.0])),
        }
    }

    /// An open floor `side_m` square with a box every `spacing_m`, no walls.
    pub fn field(side_m: f64, spacing_m: f64, seed: u64) -> Self {
        let mut rng = Lcg(seed);
        let mut boxes = Vec::new();
        let n = (side_m / spacing_m) as i64;
        for i in 0..n {
            for j in 0..n {
                let x = -side_m / 2.0 + (i as f64 + 0.5) * spacing_m + (rng.next() - 0.5) * spacing_m * 0.3;
                let y = -side_m / 2.0 + (j as f64 + 0.5) * spacing_m + (rng.next() - 0.5) * spacing_m * 0.3;
                let (sx, sy, sz) = (
                    0.3 + rng.next() * 0.7,
                    0.3 + rng.next() * 0.7,
                    0.3 + rng.next() * 1.0,
                );
                let class = ((i * 7 + j * 3) % 6) as usize;
                boxes.push(SceneBox {
                    min_m: [x - sx / 2.0, y - sy / 2.0, 0.0],
                    max_m: [x + sx / 2.0, y + sy / 2.0, sz],
                    class,
                    confused_with: (class + 1 + (i as usize % 5)) % 6,
                });
            }
        }
        Self { boxes, room: None }
    }
}

/// Camera (optical frame: x right, y down, z forward) at `eye` looking towards `target` (world z up).
pub fn look_at(eye: [f64; 3], target: [f64; 3]) -> Isometry3<f64> {
    let e = Vector3::from(eye);
    let f = (Vector3::from(target) - e).normalize();
    let right = f.cross(&Vector3::z()).normalize();
    let down = f.cross(&right);
    let m = Rotation3::from_basis_unchecked(&[right, down, f]);
    Isometry3::from_parts(Translation3::from(e), UnitQuaternion::from_rotation_matrix(&m))
}

/// Renders depth (z16, [`DEPTH_SCALE`]) and labels (box index + 1, 0 = floor/walls/nothing), only testing boxes
/// within `max_range_m` of the camera.
pub fn render(
    scene: &Scene,
    cam: &Camera,
    world_from_camera: &Isometry3<f64>,
    max_range_m: f64,
    depth: &mut Vec<u16>,
    labels: &mut Vec<u8>,
) {
    let n = (cam.width * cam.height) as usize;
    depth.clear();
    depth.resize(n, 0);
    labels.clear();
    labels.resize(n, 0);
    let o = world_from_camera.translation.vector;
    let r = world_from_camera.rotation.to_rotation_matrix();
    let near: Vec<(usize, &SceneBox)> = scene
        .boxes
        .iter()
        .enumerate()
        .filter(|(_, b)| {
            let c = Vector3::new(
                (b.min_m[0] + b.max_m[0]) / 2.0,
                (b.min_m[1] + b.max_m[1]) / 2.0,
                (b.min_m[2] + b.max_m[2]) / 2.0,
            );
            (c - o).norm() < max_range_m + 1.0
        })
        .collect();
    for v in 0..cam.height {
        for u in 0..cam.width {
            // Unnormalised direction with camera z = 1, so the ray parameter t is the optical depth.
            let d = r * Vector3::new(
                (f64::from(u) - cam.cx) / cam.fx,
                (f64::from(v) - cam.cy) / cam.fy,
                1.0,
            );
            let mut best = f64::INFINITY;
            let mut label = 0u8;
            if d.z < -1e-9 {
                best = -o.z / d.z;
            }
            if let Some((lo, hi)) = scene.room {
                for a in 0..3 {
                    if d[a].abs() > 1e-12 {
                        let bound = if d[a] > 0.0 { hi[a] } else { lo[a] };
                        let t = (bound - o[a]) / d[a];
                        if t > 0.0 && t < best {
                            best = t;
                        }
                    }
                }
            }
            for (i, b) in &near {
                let (mut t0, mut t1) = (0.0f64, best);
                let mut hit = true;
                for a in 0..3 {
                    let inv = 1.0 / d[a];
                    let (mut ta, mut tb) = ((b.min_m[a] - o[a]) * inv, (b.max_m[a] - o[a]) * inv);
                    if ta > tb {
                        std::mem::swap(&mut ta, &mut tb);
                    }
                    t0 = t0.max(ta);
                    t1 = t1.min(tb);
                    if t0 > t1 {
                        hit = false;
                        break;
                    }
                }
                if hit && t0 > 0.0 && t0 < best {
                    best = t0;
                    label = (*i + 1).min(255) as u8;
                }
            }
            if best.is_finite() && best < max_range_m {
                let idx = (v * cam.width + u) as usize;
                depth[idx] = (best / DEPTH_SCALE).round().min(65535.0) as u16;
                labels[idx] = label;
            }
        }
    }
}

/// A detection with owned data.
#[derive(Debug, Clone)]
pub struct OwnedDetection {
    pub score: f32,
    pub class_scores: Vec<f32>,
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
    pub mask: Vec<u8>,
}

/// The synthetic detector: one detection per box with at least `min_pixels` visible pixels, mask cropped to its
/// box, class scores that waver between the true class and its confusion with the viewing angle.
pub fn detect(
    scene: &Scene,
    cam: &Camera,
    world_from_camera: &Isometry3<f64>,
    labels: &[u8],
    min_pixels: usize,
) -> Vec<OwnedDetection> {
    let mut boxes: Vec<(u32, u32, u32, u32, usize)> = vec![(u32::MAX, u32::MAX, 0, 0, 0); 256];
    for v in 0..cam.height {
        for u in 0..cam.width {
            let l = labels[(v * cam.width + u) as usize] as usize;
            if l > 0 {
                let b = &mut boxes[l];
                b.0 = b.0.min(u);
                b.1 = b.1.min(v);
                b.2 = b.2.max(u);
                b.3 = b.3.max(v);
                b.4 += 1;
            }
        }
    }
    let eye = Point3::from(world_from_camera.translation.vector);
    let mut out = Vec::new();
    for (l, &(x0, y0, x1, y1, count)) in boxes.iter().enumerate().skip(1) {
        if count < min_pixels {
            continue;
        }
        let b = &scene.boxes[l - 1];
        let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
        let mut mask = vec![0u8; (w * h) as usize];
        for v in 0..h {
            for u in 0..w {
                mask[(v * w + u) as usize] =
                    u8::from(labels[((y0 + v) * cam.width + x0 + u) as usize] as usize == l);
            }
        }
        let azimuth =
            ((b.min_m[1] + b.max_m[1]) / 2.0 - eye.y).atan2((b.min_m[0] + b.max_m[0]) / 2.0 - eye.x);
        let p_main = 0.3 + 0.65 * (azimuth * (1.0 + (l % 3) as f64)).cos().powi(2);
        let mut class_scores = vec![0.0f32; 7];
        class_scores[b.class] = p_main as f32;
        class_scores[b.confused_with] += ((1.0 - p_main) * 0.8) as f32;
        class_scores[6] += ((1.0 - p_main) * 0.2) as f32;
        let top = class_scores[..6].iter().copied().fold(0.0f32, f32::max);
        out.push(OwnedDetection {
            score: top,
            class_scores,
            x0,
            y0,
            width: w,
            height: h,
            mask,
        });
    }
    out
}

/// Writes an N-d array in NumPy `.npy` format 1.0 with the given dtype descriptor (`<u2`, `|u1`, `<f8`, `<f4`, `<i4`).
pub fn write_npy(path: &Path, descr: &str, shape: &[usize], bytes: &[u8]) -> std::io::Result<()> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_s = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_s}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    f.write_all(b"\x93NUMPY\x01\x00")?;
    f.write_all(&(header.len() as u16).to_le_bytes())?;
    f.write_all(header.as_bytes())?;
    f.write_all(bytes)?;
    f.flush()
}

/// The map's input for one rendered view.
pub fn map_frame<'a>(
    cam: &Camera,
    depth: &'a [u16],
    world_from_camera: Isometry3<f64>,
    detections: &'a [Detection<'a>],
) -> Frame<'a> {
    Frame {
        stamp_ns: 0,
        depth: DepthImage {
            width: cam.width,
            height: cam.height,
            depth,
            metres_per_unit: DEPTH_SCALE,
        },
        intrinsics: PinholeIntrinsics {
            fx: cam.fx,
            fy: cam.fy,
            cx: cam.cx,
            cy: cam.cy,
        },
        world_from_camera,
        detections,
    }
}

/// Borrowed views of owned detections.
pub fn as_detections(dets: &[OwnedDetection]) -> Vec<Detection<'_>> {
    dets.iter()
        .map(|d| Detection {
            score: d.score,
            class_scores: &d.class_scores,
            mask: MaskView {
                x0: d.x0,
                y0: d.y0,
                width: d.width,
                height: d.height,
                data: &d.mask,
            },
        })
        .collect()
}
