//! Rendering matches the geometry: known depths, back-projection onto the surfaces, amodal counts,
//! the depth noise model and appearance domains.

#![allow(clippy::unwrap_used, reason = "tests fail loudly on set-up errors")]

use lookaround_sim::appearance::AppearanceDomain;
use lookaround_sim::geometry::{Footprint, Prism};
use lookaround_sim::scene::{Object, Part, PartRole, Room, RoomKind};
use lookaround_sim::{
    CameraConfig, CameraPreset, InstancePixels, ObjectClass, ObjectKind, Pose2, Renderer, RgbdFrame, Scene,
    SceneConfig, Sim, SimConfig,
};
use nalgebra::Point3;

const T: f64 = 0.1;

fn wall(cx: f64, cy: f64, hx: f64, hy: f64) -> Prism {
    Prism {
        footprint: Footprint::Rect {
            cx_m: cx,
            cy_m: cy,
            hx_m: hx,
            hy_m: hy,
            yaw_rad: 0.0,
        },
        z0_m: 0.0,
        z1_m: 2.5,
    }
}

/// One 6 m × 4 m room with a 1 m cube-ish box at (4, 1).
fn box_room() -> Scene {
    let domain = AppearanceDomain::home();
    let block = Prism {
        footprint: Footprint::Rect {
            cx_m: 4.0,
            cy_m: 1.0,
            hx_m: 0.5,
            hy_m: 0.5,
            yaw_rad: 0.0,
        },
        z0_m: 0.0,
        z1_m: 1.0,
    };
    let kind = ObjectKind::Target(ObjectClass::DiningTable);
    Scene {
        seed: 0,
        bounds_m: [0.0, 0.0, 6.0, 4.0],
        wall_height_m: 2.5,
        wall_thickness_m: T,
        rooms: vec![Room {
            kind: RoomKind::LivingRoom,
            rect_m: [0.0, 0.0, 6.0, 4.0],
        }],
        doors: vec![],
        walls: vec![
            wall(3.0, 0.0, 3.05, T / 2.0),
            wall(3.0, 4.0, 3.05, T / 2.0),
            wall(0.0, 2.0, T / 2.0, 2.05),
            wall(6.0, 2.0, T / 2.0, 2.05),
        ],
        objects: vec![Object {
            instance_id: 1,
            kind,
            room: 0,
            pose: Pose2::new(4.0, 1.0, 0.0),
            size_m: [1.0, 1.0, 1.0],
            parts: vec![Part {
                prism: block,
                role: PartRole::Main,
            }],
            appearance: domain.object(kind, 1),
        }],
        start: Pose2::new(1.0, 2.0, 0.0),
        structure: domain.structure(0),
        appearance_domain: domain.name.clone(),
    }
}

fn render(scene: &Scene, camera: &CameraConfig, pose: Pose2) -> (RgbdFrame, InstancePixels) {
    let d = AppearanceDomain::home();
    let mut r = Renderer::new(scene, d.ambient, d.light_dir);
    let mut frame = RgbdFrame::default();
    let mut px = InstancePixels::default();
    r.render(camera, &pose, 0, &mut frame, &mut px);
    (frame, px)
}

#[test]
fn depth_of_a_known_wall_and_floor() {
    let scene = box_room();
    let cam = CameraConfig::preset(CameraPreset::Habitat, 64, 48);
    // Facing +x from (1, 3): the wall face at x = 6 - T/2 is 4.95 m ahead, the box is off to the right.
    let (frame, _) = render(&scene, &cam, Pose2::new(1.0, 3.0, 0.0));
    let k = frame.intrinsics.unwrap();
    let expected = 6.0 - T / 2.0 - 1.0;
    // A fronto-parallel wall has the same z-depth everywhere it is seen.
    for (u, v) in [(32, 24), (28, 20), (36, 30), (32, 18)] {
        let d = frame.depth_m(u, v).unwrap();
        assert!(
            (d - expected).abs() <= 0.001,
            "pixel ({u},{v}): {d} vs {expected}"
        );
        assert_eq!(frame.instance_id[(v * k.width + u) as usize], 0);
    }
    // Bottom row sees the floor: z-depth = camera height / ray slope.
    let v = k.height - 1;
    let y = (f64::from(v) - k.cy) / k.fy;
    let d = frame.depth_m(32, v).unwrap();
    assert!(
        (d - cam.height_m / y).abs() <= 0.001,
        "floor {d} vs {}",
        cam.height_m / y
    );
    // Looking straight at the box from (1, 1): its face is at x = 3.5, 2.5 m ahead.
    let (frame, px) = render(&scene, &cam, Pose2::new(1.0, 1.0, 0.0));
    assert!((frame.depth_m(32, 24).unwrap() - 2.5).abs() <= 0.001);
    assert_eq!(frame.instance_id[(24 * 64 + 32) as usize], 1);
    assert!(px.visible_px[1] > 0);
    assert_eq!(px.amodal_px[1], px.visible_px[1], "nothing occludes the box");
}

/// Distance from a world point to the surface of a prism (the absolute signed distance).
fn surface_distance(p: &Point3<f64>, prism: &Prism) -> f64 {
    let dx = prism.footprint.signed_distance([p.x, p.y]);
    let dz = (prism.z0_m - p.z).max(p.z - prism.z1_m);
    if dx <= 0.0 && dz <= 0.0 {
        (-dx).min(-dz)
    } else {
        dx.max(0.0).hypot(dz.max(0.0))
    }
}

#[test]
fn back_projected_pixels_land_on_the_surface_they_show() {
    let config = SimConfig {
        scene_seed: 5,
        camera: CameraConfig::preset(CameraPreset::D455, 160, 120),
        ..SimConfig::default()
    };
    let mut config = config;
    config.camera.noise.enabled = false;
    let mut sim = Sim::new(config).unwrap();
    let mut checked = 0;
    for turn in 0..6 {
        for _ in 0..6 {
            sim.step(lookaround_sim::Action::TurnLeft);
        }
        let obs = sim.observe();
        let k = obs.frame.intrinsics.unwrap();
        let world_from_camera = obs.world_from_base * obs.base_from_camera;
        for v in (0..k.height).step_by(7) {
            for u in (0..k.width).step_by(5) {
                let Some(depth_m) = obs.frame.depth_m(u, v) else {
                    continue;
                };
                let p = world_from_camera * k.back_project(u, v, depth_m);
                let id = obs.frame.instance_id[(v * k.width + u) as usize];
                let scene = sim.scene();
                // 1 mm depth quantisation moves the point by at most ~1 mm / cos(angle).
                let tol = 0.004;
                let dist = if id == 0 {
                    let walls = scene
                        .walls
                        .iter()
                        .map(|w| surface_distance(&p, w))
                        .fold(f64::INFINITY, f64::min);
                    walls.min(p.z.abs()).min((p.z - scene.wall_height_m).abs())
                } else {
                    let o = scene.object(id).unwrap();
                    o.parts
                        .iter()
                        .map(|q| surface_distance(&p, &q.prism))
                        .fold(f64::INFINITY, f64::min)
                };
                assert!(
                    dist < tol,
                    "turn {turn} pixel ({u},{v}) id {id}: {dist} m off the surface at {p:?}"
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 1000, "{checked} pixels checked");
}

#[test]
fn occluded_objects_have_more_amodal_than_visible_pixels() {
    let mut scene = box_room();
    // A thin screen in front of the box hides its lower half.
    let screen = Prism {
        footprint: Footprint::Rect {
            cx_m: 2.5,
            cy_m: 1.0,
            hx_m: 0.05,
            hy_m: 0.8,
            yaw_rad: 0.0,
        },
        z0_m: 0.0,
        z1_m: 0.6,
    };
    let kind = ObjectKind::Target(ObjectClass::Couch);
    scene.objects.push(Object {
        instance_id: 2,
        kind,
        room: 0,
        pose: Pose2::new(2.5, 1.0, 0.0),
        size_m: [0.1, 1.6, 0.6],
        parts: vec![Part {
            prism: screen,
            role: PartRole::Main,
        }],
        appearance: AppearanceDomain::home().object(kind, 2),
    });
    let cam = CameraConfig::preset(CameraPreset::Habitat, 128, 96);
    let (_, px) = render(&scene, &cam, Pose2::new(1.0, 1.0, 0.0));
    assert!(px.visible_px[1] > 0 && px.visible_px[2] > 0);
    let share = f64::from(px.visible_px[1]) / f64::from(px.amodal_px[1]);
    assert!(share > 0.2 && share < 0.8, "visible share of the box {share}");
    assert_eq!(px.amodal_px[2], px.visible_px[2]);
}

#[test]
fn depth_noise_grows_with_distance_and_drops_edges() {
    let scene = Scene::generate(9, &SceneConfig::default()).unwrap();
    let clean_cam = CameraConfig::preset(CameraPreset::Habitat, 160, 120);
    let mut noisy_cam = clean_cam.clone();
    noisy_cam.noise.enabled = true;
    // Of eight headings from the start, the one that sees farthest.
    let far_px = |pose: Pose2| {
        let (f, _) = render(&scene, &clean_cam, pose);
        f.depth_z16
            .iter()
            .filter(|d| f64::from(**d) * f.depth_scale_m > 3.0)
            .count()
    };
    let pose = (0..8)
        .map(|k| {
            Pose2::new(
                scene.start.x_m,
                scene.start.y_m,
                f64::from(k) * std::f64::consts::FRAC_PI_4,
            )
        })
        .max_by_key(|p| far_px(*p))
        .unwrap();
    let (clean, _) = render(&scene, &clean_cam, pose);
    let (noisy, _) = render(&scene, &noisy_cam, pose);
    let (mut near_err, mut near_n, mut far_err, mut far_n) = (0.0, 0, 0.0, 0);
    let (mut edge_drop, mut edge_n, mut flat_drop, mut flat_n) = (0, 0, 0, 0);
    let w = 160usize;
    for i in 0..clean.depth_z16.len() {
        let z = f64::from(clean.depth_z16[i]) * clean.depth_scale_m;
        if z == 0.0 {
            continue;
        }
        let (u, v) = (i % w, i / w);
        let is_edge = [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)].iter().any(|(du, dv)| {
            let (nu, nv) = (u as i64 + du, v as i64 + dv);
            if nu < 0 || nv < 0 || nu >= 160 || nv >= 120 {
                return false;
            }
            let zn = f64::from(clean.depth_z16[nv as usize * w + nu as usize]) * clean.depth_scale_m;
            (zn - z).abs() > 0.06 * z
        });
        let dropped = noisy.depth_z16[i] == 0;
        if is_edge {
            edge_n += 1;
            edge_drop += usize::from(dropped);
        } else {
            flat_n += 1;
            flat_drop += usize::from(dropped);
        }
        if dropped {
            continue;
        }
        let e = (f64::from(noisy.depth_z16[i]) * noisy.depth_scale_m - z).abs();
        if z < 1.5 {
            near_err += e;
            near_n += 1;
        } else if z > 3.0 {
            far_err += e;
            far_n += 1;
        }
    }
    assert!(
        near_n > 50 && far_n > 50 && edge_n > 20,
        "{near_n} near, {far_n} far, {edge_n} edge pixels"
    );
    let (near, far) = (near_err / f64::from(near_n), far_err / f64::from(far_n));
    assert!(far > 3.0 * near, "mean error near {near} m, far {far} m");
    let edge_rate = edge_drop as f64 / edge_n as f64;
    let flat_rate = flat_drop as f64 / flat_n as f64;
    assert!(
        edge_rate > 0.3 && flat_rate < 0.02,
        "dropout at edges {edge_rate}, elsewhere {flat_rate}"
    );
}

#[test]
fn appearance_domains_shift_colour_but_not_geometry() {
    let cfg = SceneConfig::default();
    let a = Scene::generate(11, &cfg).unwrap();
    let mut b = a.clone();
    b.restyle(&AppearanceDomain::shifted());
    let cam = CameraConfig::preset(CameraPreset::Habitat, 80, 60);
    let (fa, _) = render(&a, &cam, a.start);
    let (fb, _) = render(&b, &cam, b.start);
    assert_eq!(fa.depth_z16, fb.depth_z16);
    assert_eq!(fa.instance_id, fb.instance_id);
    let diff: f64 = fa
        .rgb8
        .iter()
        .zip(&fb.rgb8)
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).abs())
        .sum::<f64>()
        / fa.rgb8.len() as f64;
    assert!(diff > 10.0, "mean colour difference {diff}");
}

/// A plain per-pixel reference: every pixel's 3D ray against every solid, floor and ceiling.
fn reference_depth_and_id(scene: &Scene, cam: &CameraConfig, pose: Pose2) -> (Vec<f64>, Vec<u16>) {
    let k = cam.intrinsics();
    let (s, c) = pose.yaw_rad.sin_cos();
    let origin = pose.transform([cam.forward_offset_m, 0.0]);
    let solids: Vec<(&Prism, u16)> = scene
        .walls
        .iter()
        .map(|w| (w, 0))
        .chain(
            scene
                .objects
                .iter()
                .flat_map(|o| o.parts.iter().map(move |p| (&p.prism, o.instance_id))),
        )
        .collect();
    let mut depth = Vec::new();
    let mut ids = Vec::new();
    for v in 0..k.height {
        for u in 0..k.width {
            let x = (f64::from(u) - k.cx) / k.fx;
            let y = (f64::from(v) - k.cy) / k.fy;
            // Ray p(t) = origin + t (forward + x right) - t y up; t is the z-depth.
            let dir = [c + x * s, s - x * c];
            let mut best = f64::INFINITY;
            let mut id = 0;
            if y > 0.0 {
                best = cam.height_m / y;
            } else if y < 0.0 {
                best = (cam.height_m - scene.wall_height_m) / y;
            }
            for (prism, owner) in &solids {
                let Some(span) = prism.footprint.span(origin, dir) else {
                    continue;
                };
                let (mut lo, mut hi) = (span.t_in.max(0.01), span.t_out);
                if y != 0.0 {
                    let a = (cam.height_m - prism.z1_m) / y;
                    let b = (cam.height_m - prism.z0_m) / y;
                    lo = lo.max(a.min(b));
                    hi = hi.min(a.max(b));
                } else if cam.height_m < prism.z0_m || cam.height_m > prism.z1_m {
                    continue;
                }
                if lo <= hi && lo < best {
                    best = lo;
                    id = *owner;
                }
            }
            depth.push(best);
            ids.push(id);
        }
    }
    (depth, ids)
}

#[test]
fn column_ray_casting_matches_a_per_pixel_reference() {
    let cfg = SceneConfig::default();
    let mut compared = 0usize;
    let mut id_mismatch = 0usize;
    for seed in [1_100_010u64, 1_100_011, 1_100_012] {
        let scene = Scene::generate(seed, &cfg).unwrap();
        let mut cam = CameraConfig::preset(CameraPreset::D455, 64, 48);
        cam.noise.enabled = false;
        for k in 0..6 {
            let pose = Pose2::new(scene.start.x_m, scene.start.y_m, f64::from(k) * 1.05);
            let (frame, _) = render(&scene, &cam, pose);
            let (depth, ids) = reference_depth_and_id(&scene, &cam, pose);
            for (i, (d_ref, id_ref)) in depth.iter().zip(&ids).enumerate() {
                let d = f64::from(frame.depth_z16[i]) * frame.depth_scale_m;
                if *d_ref >= cam.min_depth_m && *d_ref <= cam.max_depth_m {
                    assert!(
                        (d - d_ref).abs() <= 0.0006,
                        "seed {seed} view {k} pixel {i}: {d} (id {}) vs reference {d_ref} (id {id_ref}) pose {pose:?}",
                        frame.instance_id[i]
                    );
                    compared += 1;
                    id_mismatch += usize::from(frame.instance_id[i] != *id_ref);
                }
            }
        }
    }
    assert!(compared > 15_000, "{compared} pixels compared");
    // Exact ties between touching solids may resolve differently; anything more is a bug.
    assert!(
        id_mismatch * 1000 <= compared,
        "{id_mismatch} of {compared} instance ids differ"
    );
}

/// Every byte of 180 frames (colour, depth with noise, instance ids, visible and amodal counts) in three scenes
/// at three sizes, pinned by a hash: speed work on the renderer must leave pictures as they were. A change
/// that means to alter them updates the value and says why in its commit. (Taken 2026-12-21 before the
/// prepared materials, the bounding-circle skip and the per-span side shade, and unchanged by each.)
#[test]
fn frames_are_pinned_byte_for_byte() {
    use lookaround_sim::robot::Action;
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            hash ^= u64::from(*b);
            hash = hash.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for (seed, (w, h)) in [(0u64, (160, 120)), (7, (640, 480)), (1_100_001, (320, 240))] {
        let config = SimConfig {
            scene_seed: seed,
            camera: CameraConfig::preset(CameraPreset::Habitat, w, h),
            ..SimConfig::default()
        };
        let mut sim = Sim::new(config).unwrap();
        for i in 0..60 {
            sim.step(if i % 7 < 4 {
                Action::MoveForward
            } else {
                Action::TurnLeft
            });
            let o = sim.observe();
            eat(&o.frame.rgb8);
            o.frame.depth_z16.iter().for_each(|d| eat(&d.to_le_bytes()));
            o.frame.instance_id.iter().for_each(|d| eat(&d.to_le_bytes()));
            o.pixels.amodal_px.iter().for_each(|d| eat(&d.to_le_bytes()));
            o.pixels.visible_px.iter().for_each(|d| eat(&d.to_le_bytes()));
        }
    }
    assert_eq!(
        format!("{hash:016x}"),
        "f82876afa245af72",
        "the rendered frames changed"
    );
}
