//! The furniture catalogue: each kind's size and solids in its own frame (origin at the footprint
//! centre on the floor, front towards +x), drawn from a seed.
//!
//! One function per kind, each a short recipe of prisms; [`build_object`] picks the recipe. Placement
//! in a room is [`super::furnish`]'s, materials are [`crate::appearance`]'s.

use crate::class::{DistractorKind, ObjectClass, ObjectKind};
use crate::geometry::{Footprint, Prism};
use crate::rng::{self, Rng};

use super::elements::PartRole::{Main, Secondary};
use super::elements::{Part, PartRole};

/// The solids of an object under construction, with the material each wears.
type Solids = Vec<(Prism, PartRole)>;

/// An object's size `[depth, width, height]` and parts in its own frame (origin at the footprint
/// centre, front towards +x), drawn from `seed`.
#[must_use]
pub fn build_object(kind: ObjectKind, seed: u64) -> ([f64; 3], Vec<Part>) {
    let mut r = Rng::new(rng::hash(&[seed, 0x7368_6170]));
    let mut parts: Solids = Vec::new();
    let recipe = match kind {
        ObjectKind::Target(ObjectClass::Couch) => couch,
        ObjectKind::Target(ObjectClass::Bed) => bed,
        ObjectKind::Target(ObjectClass::DiningTable) => dining_table,
        ObjectKind::Target(ObjectClass::Toilet) => toilet,
        ObjectKind::Target(ObjectClass::Tv) => tv,
        ObjectKind::Target(ObjectClass::PottedPlant) => potted_plant,
        ObjectKind::Distractor(DistractorKind::Chair) => chair,
        ObjectKind::Distractor(DistractorKind::Cabinet) => cabinet,
        ObjectKind::Distractor(DistractorKind::Shelf) => shelf,
        ObjectKind::Distractor(DistractorKind::Lamp) => lamp,
    };
    let size = recipe(&mut r, &mut parts);
    let parts = parts
        .into_iter()
        .map(|(prism, role)| Part { prism, role })
        .collect();
    (size, parts)
}

/// A couch: back, seat cushion and two arms.
fn couch(r: &mut Rng, parts: &mut Solids) -> [f64; 3] {
    let w = r.range(1.6, 2.4);
    let d = r.range(0.8, 1.0);
    let seat_h = r.range(0.4, 0.48);
    let back_h = r.range(0.8, 0.95);
    let arm_h = r.range(0.55, 0.68);
    let aw = r.range(0.14, 0.22);
    let bt = r.range(0.16, 0.24);
    let (hx, hy) = (d / 2.0, w / 2.0);
    parts.push((rect(-hx, -hx + bt, -hy, hy, 0.0, back_h), Main));
    parts.push((rect(-hx + bt, hx, -hy + aw, hy - aw, 0.0, seat_h), Secondary));
    parts.push((rect(-hx + bt, hx, hy - aw, hy, 0.0, arm_h), Main));
    parts.push((rect(-hx + bt, hx, -hy, -hy + aw, 0.0, arm_h), Main));
    [d, w, back_h]
}

/// A bed: base, mattress, headboard, pillow, sometimes a footboard.
fn bed(r: &mut Rng, parts: &mut Solids) -> [f64; 3] {
    let w = if r.chance(0.4) {
        r.range(0.9, 1.2)
    } else {
        r.range(1.4, 1.9)
    };
    let l = r.range(1.95, 2.15);
    let base_h = r.range(0.25, 0.35);
    let top = base_h + r.range(0.18, 0.28);
    let head_h = r.range(0.9, 1.25);
    let (hx, hy) = (l / 2.0, w / 2.0);
    parts.push((rect(-hx, hx, -hy, hy, 0.0, base_h), Main));
    parts.push((
        rect(-hx + 0.06, hx - 0.03, -hy + 0.03, hy - 0.03, base_h, top),
        Secondary,
    ));
    parts.push((rect(-hx, -hx + 0.06, -hy, hy, 0.0, head_h), Main));
    parts.push((
        rect(-hx + 0.1, -hx + 0.45, -hy + 0.1, hy - 0.1, top, top + 0.12),
        Secondary,
    ));
    if r.chance(0.4) {
        parts.push((rect(hx - 0.05, hx, -hy, hy, 0.0, top + 0.1), Main));
    }
    [l, w, head_h]
}

/// A dining table: round on a pedestal (one in four), else rectangular on four legs.
fn dining_table(r: &mut Rng, parts: &mut Solids) -> [f64; 3] {
    let h = r.range(0.72, 0.78);
    if r.chance(0.25) {
        let rad = r.range(0.5, 0.65);
        parts.push((disk(0.0, 0.0, rad, h - 0.04, h), Main));
        parts.push((disk(0.0, 0.0, 0.06, 0.0, h - 0.04), Secondary));
        parts.push((disk(0.0, 0.0, 0.25, 0.0, 0.03), Secondary));
        [2.0 * rad, 2.0 * rad, h]
    } else {
        let l = r.range(1.2, 2.0);
        let w = r.range(0.75, 1.0);
        let leg = r.range(0.025, 0.045);
        let (hx, hy) = (l / 2.0, w / 2.0);
        parts.push((rect(-hx, hx, -hy, hy, h - 0.04, h), Main));
        for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
            parts.push((
                disk(sx * (hx - 0.08), sy * (hy - 0.08), leg, 0.0, h - 0.04),
                Secondary,
            ));
        }
        [l, w, h]
    }
}

/// A toilet: tank, bowl, seat and the tank's foot.
fn toilet(r: &mut Rng, parts: &mut Solids) -> [f64; 3] {
    let d = r.range(0.62, 0.74);
    let tank_w = r.range(0.38, 0.5);
    let tank_d = r.range(0.16, 0.22);
    let bowl_r = r.range(0.17, 0.21);
    let hx = d / 2.0;
    parts.push((
        rect(
            -hx,
            -hx + tank_d,
            -tank_w / 2.0,
            tank_w / 2.0,
            0.35,
            r.range(0.75, 0.85),
        ),
        Main,
    ));
    let bx = (-hx + tank_d + bowl_r).min(hx - bowl_r);
    parts.push((disk(bx, 0.0, bowl_r * 0.7, 0.0, 0.25), Main));
    parts.push((disk(bx, 0.0, bowl_r, 0.25, 0.4), Main));
    parts.push((disk(bx, 0.0, bowl_r + 0.01, 0.4, 0.43), Secondary));
    parts.push((rect(-hx, -hx + tank_d, -0.1, 0.1, 0.0, 0.35), Main));
    [d, tank_w.max(2.0 * bowl_r + 0.02), 0.85]
}

/// A tv on a stand: panel, screen, post and base.
fn tv(r: &mut Rng, parts: &mut Solids) -> [f64; 3] {
    let w = r.range(0.8, 1.5);
    let h = w * 9.0 / 16.0;
    let z0 = r.range(0.5, 0.9);
    let depth = r.range(0.05, 0.09);
    let base_d = 0.25;
    parts.push((rect(-depth / 2.0, 0.0, -w / 2.0, w / 2.0, z0, z0 + h), Main));
    parts.push((
        rect(
            0.0,
            depth / 2.0,
            -w / 2.0 + 0.025,
            w / 2.0 - 0.025,
            z0 + 0.025,
            z0 + h - 0.025,
        ),
        Secondary,
    ));
    parts.push((rect(-0.03, 0.03, -0.04, 0.04, 0.03, z0), Main));
    parts.push((rect(-base_d / 2.0, base_d / 2.0, -0.2, 0.2, 0.0, 0.03), Main));
    [base_d, w, z0 + h]
}

/// A potted plant: pot and three to five stacked disks of foliage.
fn potted_plant(r: &mut Rng, parts: &mut Solids) -> [f64; 3] {
    let pot_r = r.range(0.12, 0.22);
    let pot_h = r.range(0.25, 0.45);
    parts.push((disk(0.0, 0.0, pot_r, 0.0, pot_h), Main));
    let crown = r.range(0.3, 0.9);
    let n = r.int(3, 5);
    let mut reach: f64 = pot_r;
    for k in 0..n {
        let f = f64::from(k as i32) / f64::from(n as i32);
        let rad = r.range(0.15, 0.32) * (1.0 - 0.4 * f);
        let ox = r.range(-0.08, 0.08);
        let oy = r.range(-0.08, 0.08);
        reach = reach.max(rad + ox.hypot(oy));
        parts.push((
            disk(ox, oy, rad, pot_h + f * crown * 0.8, pot_h + (f + 0.45) * crown),
            Secondary,
        ));
    }
    [2.0 * reach, 2.0 * reach, pot_h + 1.45 * crown]
}

/// A chair: seat, four legs and a back.
fn chair(r: &mut Rng, parts: &mut Solids) -> [f64; 3] {
    let s = r.range(0.42, 0.5);
    let seat_h = r.range(0.43, 0.48);
    let back_h = r.range(0.8, 0.95);
    let h = s / 2.0;
    parts.push((rect(-h, h, -h, h, seat_h - 0.04, seat_h), Secondary));
    for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        parts.push((
            disk(sx * (h - 0.03), sy * (h - 0.03), 0.02, 0.0, seat_h - 0.04),
            Main,
        ));
    }
    parts.push((rect(-h, -h + 0.04, -h, h, seat_h, back_h), Main));
    [s, s, back_h]
}

/// A cabinet: body and top.
fn cabinet(r: &mut Rng, parts: &mut Solids) -> [f64; 3] {
    let d = r.range(0.35, 0.6);
    let w = r.range(0.5, 1.4);
    let h = r.range(0.5, 1.0);
    parts.push((rect(-d / 2.0, d / 2.0, -w / 2.0, w / 2.0, 0.0, h - 0.03), Main));
    parts.push((
        rect(-d / 2.0, d / 2.0 + 0.01, -w / 2.0, w / 2.0, h - 0.03, h),
        Secondary,
    ));
    [d + 0.02, w, h]
}

/// A shelf: two sides, a back and four to six boards.
fn shelf(r: &mut Rng, parts: &mut Solids) -> [f64; 3] {
    let d = r.range(0.28, 0.4);
    let w = r.range(0.6, 1.2);
    let h = r.range(1.2, 2.0);
    let boards = r.int(3, 5);
    parts.push((rect(-d / 2.0, d / 2.0, -w / 2.0, -w / 2.0 + 0.03, 0.0, h), Main));
    parts.push((rect(-d / 2.0, d / 2.0, w / 2.0 - 0.03, w / 2.0, 0.0, h), Main));
    parts.push((
        rect(-d / 2.0, -d / 2.0 + 0.02, -w / 2.0 + 0.03, w / 2.0 - 0.03, 0.0, h),
        Secondary,
    ));
    for k in 0..=boards {
        let z = h * f64::from(k as i32) / f64::from(boards as i32);
        parts.push((
            rect(
                -d / 2.0 + 0.02,
                d / 2.0,
                -w / 2.0 + 0.03,
                w / 2.0 - 0.03,
                (z - 0.02).max(0.0),
                (z - 0.02).max(0.0) + 0.02,
            ),
            Main,
        ));
    }
    [d, w, h]
}

/// A floor lamp: base, pole and shade.
fn lamp(r: &mut Rng, parts: &mut Solids) -> [f64; 3] {
    let h = r.range(1.3, 1.7);
    let shade = r.range(0.16, 0.25);
    parts.push((disk(0.0, 0.0, 0.15, 0.0, 0.03), Main));
    parts.push((disk(0.0, 0.0, 0.015, 0.03, h - 0.25), Main));
    parts.push((disk(0.0, 0.0, shade, h - 0.3, h), Secondary));
    [2.0 * shade, 2.0 * shade, h]
}

fn rect(x0: f64, x1: f64, y0: f64, y1: f64, z0: f64, z1: f64) -> Prism {
    Prism {
        footprint: Footprint::Rect {
            cx_m: (x0 + x1) / 2.0,
            cy_m: (y0 + y1) / 2.0,
            hx_m: (x1 - x0) / 2.0,
            hy_m: (y1 - y0) / 2.0,
            yaw_rad: 0.0,
        },
        z0_m: z0,
        z1_m: z1,
    }
}

fn disk(cx: f64, cy: f64, radius: f64, z0: f64, z1: f64) -> Prism {
    Prism {
        footprint: Footprint::Disk {
            cx_m: cx,
            cy_m: cy,
            radius_m: radius,
        },
        z0_m: z0,
        z1_m: z1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objects_stay_inside_their_bounds() {
        for seed in 0..5 {
            let (size, parts) = build_object(ObjectKind::Target(ObjectClass::ALL[seed % 6]), seed as u64);
            let b = Footprint::Rect {
                cx_m: 0.0,
                cy_m: 0.0,
                hx_m: size[0] / 2.0 + 1e-9,
                hy_m: size[1] / 2.0 + 1e-9,
                yaw_rad: 0.0,
            };
            for p in parts {
                let bb = p.prism.footprint.aabb();
                assert!(
                    b.contains([bb[0], bb[1]]) && b.contains([bb[2], bb[3]]),
                    "{:?} outside {size:?}",
                    p.prism
                );
                assert!(p.prism.z1_m <= size[2] + 1e-9);
            }
        }
    }
}
