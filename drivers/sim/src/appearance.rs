//! Surface appearance: materials, texture patterns and the *appearance domain* they are drawn from.
//!
//! Geometry and appearance are drawn from separate streams: the same scene seed under two domains
//! gives the same rooms and furniture with different colours, patterns and lighting, which is how a
//! detector trained on one domain is shown a shift on another ([`crate::Scene::restyle`]).

use serde::{Deserialize, Serialize};

use crate::class::{DistractorKind, ObjectClass, ObjectKind};
use crate::rng::{self, Rng};

/// A texture pattern evaluated at the world position of a surface point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pattern {
    /// One colour.
    Plain,
    /// Horizontal bands of the accent colour.
    Stripes,
    /// A 3D checkerboard of base and accent.
    Checker,
    /// Per-cell random brightness (fabric, stone).
    Speckle,
}

/// How a surface looks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Base colour, linear-ish sRGB 0..255.
    pub rgb: [u8; 3],
    /// Second colour used by the pattern.
    pub accent_rgb: [u8; 3],
    /// Pattern kind.
    pub pattern: Pattern,
    /// Pattern period (m).
    pub pattern_scale_m: f64,
}

/// `x.floor() as i64` for every `x` (saturating, NaN to 0) without the libm call baseline x86-64 makes
/// for `floor` (no SSE4.1): the albedo of every pixel takes up to three.
#[inline]
pub(crate) fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    i.saturating_sub(i64::from((i as f64) > x))
}

/// `x.round()` (halves away from zero) for every `x`, without the libm call for the finite values
/// below 2^52 in magnitude, the only ones with a fraction.
#[inline]
pub(crate) fn round_f64(x: f64) -> f64 {
    if x.is_nan() || x.abs() >= 4_503_599_627_370_496.0 {
        return x.round();
    }
    let t = x as i64 as f64; // towards zero; `x - t` is exact here
    let f = x - t;
    let r = if f >= 0.5 {
        t + 1.0
    } else if f <= -0.5 {
        t - 1.0
    } else {
        t
    };
    r.copysign(x) // −0.3 rounds to −0.0, as `round` does
}

impl Material {
    /// The material with its colours and pattern frequency computed once, for a renderer that asks its
    /// albedo at every pixel (the seven divisions would be most of the cost).
    #[must_use]
    pub fn prepare(&self) -> PreparedMaterial {
        PreparedMaterial {
            base: self.rgb.map(|c| f32::from(c) / 255.0),
            accent: self.accent_rgb.map(|c| f32::from(c) / 255.0),
            inv_scale: 1.0 / self.pattern_scale_m.max(1e-3),
            pattern: self.pattern,
        }
    }
}

/// A [`Material`] ready for per-pixel albedo: the same values, computed once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreparedMaterial {
    base: [f32; 3],
    accent: [f32; 3],
    inv_scale: f64,
    pattern: Pattern,
}

impl PreparedMaterial {
    /// The albedo (0..1 per channel) at world point `p` (the pattern of [`Pattern`] in the colours of the
    /// [`Material`]).
    #[must_use]
    #[inline]
    pub fn albedo(&self, p: [f64; 3]) -> [f32; 3] {
        let (base, accent, inv) = (self.base, self.accent, self.inv_scale);
        match self.pattern {
            Pattern::Plain => base,
            Pattern::Stripes => {
                if (floor_i64(p[2] * inv)) & 1 == 0 {
                    base
                } else {
                    accent
                }
            }
            Pattern::Checker => {
                let k = floor_i64(p[0] * inv) + floor_i64(p[1] * inv) + floor_i64(p[2] * inv);
                if k & 1 == 0 { base } else { accent }
            }
            Pattern::Speckle => {
                let h = rng::hash(&[
                    floor_i64(p[0] * inv) as u64,
                    floor_i64(p[1] * inv) as u64,
                    floor_i64(p[2] * inv) as u64,
                ]);
                let f = 0.8 + 0.4 * rng::unit(h) as f32;
                base.map(|c| (c * f).min(1.0))
            }
        }
    }
}

/// The two materials of an object: its main body and a secondary part (bedding, screen, foliage).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectAppearance {
    /// Body material.
    pub main: Material,
    /// Secondary material.
    pub secondary: Material,
}

/// Materials of the building.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StructureAppearance {
    /// Walls.
    pub wall: Material,
    /// Floor.
    pub floor: Material,
    /// Ceiling.
    pub ceiling: Material,
}

/// The distribution appearances are drawn from. Two domains with different fields give a visible
/// shift in colour, texture and lighting for the same geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct AppearanceDomain {
    /// Name, for files and logs.
    pub name: String,
    /// Mixed into every appearance draw, so two domains differ even for the same scene seed.
    pub salt: u64,
    /// Added to every class's typical hue, deg.
    pub hue_shift_deg: f64,
    /// Spread of hue around the typical hue, deg (uniform +-).
    pub hue_spread_deg: f64,
    /// Saturation range [lo, hi] of object main colours, 0..1.
    pub saturation: [f64; 2],
    /// Value (brightness) range [lo, hi] of object main colours, 0..1.
    pub value: [f64; 2],
    /// Relative weights of the patterns [plain, stripes, checker, speckle].
    pub pattern_weights: [f64; 4],
    /// Range [lo, hi] of the pattern period, m.
    pub pattern_scale_m: [f64; 2],
    /// Range [lo, hi] of the wall colour's value, 0..1 (walls are low-saturation).
    pub wall_value: [f64; 2],
    /// Share of ambient light in the shading, 0..1; the rest is directional.
    pub ambient: f64,
    /// Direction towards the light, world frame (need not be unit).
    pub light_dir: [f64; 3],
}

impl Default for AppearanceDomain {
    fn default() -> Self {
        Self::home()
    }
}

impl AppearanceDomain {
    /// The default domain: warm homes, mostly plain and speckled fabrics, light from above.
    #[must_use]
    pub fn home() -> Self {
        Self {
            name: "home".into(),
            salt: 0,
            hue_shift_deg: 0.0,
            hue_spread_deg: 25.0,
            saturation: [0.25, 0.65],
            value: [0.35, 0.85],
            pattern_weights: [0.5, 0.15, 0.1, 0.25],
            pattern_scale_m: [0.08, 0.25],
            wall_value: [0.75, 0.95],
            ambient: 0.45,
            light_dir: [0.3, 0.2, 1.0],
        }
    }

    /// A shifted domain: cooler hues, stronger patterns, darker walls, light from the side.
    #[must_use]
    pub fn shifted() -> Self {
        Self {
            name: "shifted".into(),
            salt: 0x5eed_0001,
            hue_shift_deg: 140.0,
            hue_spread_deg: 60.0,
            saturation: [0.1, 0.9],
            value: [0.2, 0.95],
            pattern_weights: [0.15, 0.3, 0.35, 0.2],
            pattern_scale_m: [0.04, 0.15],
            wall_value: [0.45, 0.7],
            ambient: 0.3,
            light_dir: [1.0, -0.6, 0.5],
        }
    }

    /// Draws the appearance of one object from this domain; `seed` is the object's appearance seed.
    #[must_use]
    pub fn object(&self, kind: ObjectKind, seed: u64) -> ObjectAppearance {
        let mut r = Rng::new(rng::hash(&[seed, self.salt]));
        // (hue deg, saturation scale, value scale) of the main body and of the secondary part.
        let (main, secondary) = match kind {
            ObjectKind::Target(ObjectClass::Couch) => {
                ((r.range(0.0, 360.0), 1.0, 1.0), (r.range(0.0, 360.0), 0.8, 1.0))
            }
            ObjectKind::Target(ObjectClass::Bed) => ((30.0, 0.8, 0.6), (r.range(0.0, 360.0), 0.35, 1.25)),
            ObjectKind::Target(ObjectClass::DiningTable) => ((28.0, 0.9, 0.7), (28.0, 0.9, 0.5)),
            ObjectKind::Target(ObjectClass::Toilet) => ((200.0, 0.05, 1.3), (200.0, 0.05, 1.2)),
            ObjectKind::Target(ObjectClass::Tv) => ((220.0, 0.1, 0.25), (230.0, 0.3, 0.15)),
            ObjectKind::Target(ObjectClass::PottedPlant) => ((18.0, 1.1, 0.8), (110.0, 1.2, 0.7)),
            ObjectKind::Distractor(DistractorKind::Chair) => {
                ((32.0, 0.8, 0.7), (r.range(0.0, 360.0), 0.7, 1.0))
            }
            ObjectKind::Distractor(DistractorKind::Cabinet) => ((35.0, 0.5, 1.0), (35.0, 0.3, 1.2)),
            ObjectKind::Distractor(DistractorKind::Shelf) => ((30.0, 0.7, 0.8), (30.0, 0.5, 0.9)),
            ObjectKind::Distractor(DistractorKind::Lamp) => ((45.0, 0.2, 0.5), (50.0, 0.3, 1.3)),
        };
        ObjectAppearance {
            main: self.material(&mut r, main),
            secondary: self.material(&mut r, secondary),
        }
    }

    /// Draws the building's materials; `seed` is the scene's appearance seed.
    #[must_use]
    pub fn structure(&self, seed: u64) -> StructureAppearance {
        let mut r = Rng::new(rng::hash(&[seed, self.salt, 0x57]));
        let wall_hue = r.range(0.0, 360.0) + self.hue_shift_deg;
        let wall_rgb = hsv(
            wall_hue,
            r.range(0.03, 0.15),
            r.range(self.wall_value[0], self.wall_value[1]),
        );
        let wall = Material {
            rgb: wall_rgb,
            accent_rgb: wall_rgb,
            pattern: Pattern::Plain,
            pattern_scale_m: 1.0,
        };
        let floor_base = hsv(
            28.0 + self.hue_shift_deg * 0.3,
            r.range(0.3, 0.6),
            r.range(0.35, 0.6),
        );
        let floor_accent = hsv(
            28.0 + self.hue_shift_deg * 0.3,
            r.range(0.3, 0.6),
            r.range(0.25, 0.5),
        );
        let floor = Material {
            rgb: floor_base,
            accent_rgb: floor_accent,
            pattern: if r.chance(0.5) {
                Pattern::Checker
            } else {
                Pattern::Speckle
            },
            pattern_scale_m: r.range(0.3, 0.6),
        };
        let c = hsv(0.0, 0.0, 0.95);
        let ceiling = Material {
            rgb: c,
            accent_rgb: c,
            pattern: Pattern::Plain,
            pattern_scale_m: 1.0,
        };
        StructureAppearance { wall, floor, ceiling }
    }

    fn material(&self, r: &mut Rng, (hue, sat_scale, val_scale): (f64, f64, f64)) -> Material {
        let h = hue + self.hue_shift_deg + r.range(-self.hue_spread_deg, self.hue_spread_deg);
        let s = (r.range(self.saturation[0], self.saturation[1]) * sat_scale).clamp(0.0, 1.0);
        let v = (r.range(self.value[0], self.value[1]) * val_scale).clamp(0.05, 1.0);
        let rgb = hsv(h, s, v);
        let accent = hsv(
            h + r.range(-30.0, 30.0),
            s * 0.8,
            (v * r.range(0.55, 0.8)).clamp(0.0, 1.0),
        );
        let pattern = [
            Pattern::Plain,
            Pattern::Stripes,
            Pattern::Checker,
            Pattern::Speckle,
        ][r.weighted(&self.pattern_weights)];
        Material {
            rgb,
            accent_rgb: accent,
            pattern,
            pattern_scale_m: r.range(self.pattern_scale_m[0], self.pattern_scale_m[1]),
        }
    }
}

/// HSV (hue in degrees, s and v in 0..1) to 8-bit RGB.
#[must_use]
pub fn hsv(hue_deg: f64, s: f64, v: f64) -> [u8; 3] {
    let h = hue_deg.rem_euclid(360.0) / 60.0;
    let c = v * s;
    let x = c * (1.0 - ((h % 2.0) - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r, g, b].map(|ch| ((ch + m).clamp(0.0, 1.0) * 255.0).round() as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The prepared albedo is the per-call formula it replaced (colours and frequency once per material),
    /// bit for bit, for every pattern at points on and off the pattern's cell edges.
    #[test]
    fn the_prepared_albedo_is_the_per_call_formula() {
        let per_call = |m: &Material, p: [f64; 3]| -> [f32; 3] {
            let base = m.rgb.map(|c| f32::from(c) / 255.0);
            let accent = m.accent_rgb.map(|c| f32::from(c) / 255.0);
            let inv = 1.0 / m.pattern_scale_m.max(1e-3);
            let cell = p.map(|c| floor_i64(c * inv));
            match m.pattern {
                Pattern::Plain => base,
                Pattern::Stripes => {
                    if cell[2] & 1 == 0 {
                        base
                    } else {
                        accent
                    }
                }
                Pattern::Checker => {
                    if (cell[0] + cell[1] + cell[2]) & 1 == 0 {
                        base
                    } else {
                        accent
                    }
                }
                Pattern::Speckle => {
                    let f = 0.8 + 0.4 * rng::unit(rng::hash(&cell.map(|c| c as u64))) as f32;
                    base.map(|c| (c * f).min(1.0))
                }
            }
        };
        let mut r = Rng::new(11);
        for i in 0..4000 {
            let m = Material {
                rgb: [r.int(0, 255) as u8, r.int(0, 255) as u8, r.int(0, 255) as u8],
                accent_rgb: [r.int(0, 255) as u8, r.int(0, 255) as u8, r.int(0, 255) as u8],
                pattern: [
                    Pattern::Plain,
                    Pattern::Stripes,
                    Pattern::Checker,
                    Pattern::Speckle,
                ][i % 4],
                pattern_scale_m: [0.0, 0.07, 0.1, 0.35][i / 4 % 4],
            };
            let p = [r.range(-20.0, 20.0), r.range(-20.0, 20.0), r.range(0.0, 3.0)];
            let edge = p.map(|c| (c / 0.1).round() * 0.1);
            for q in [p, edge] {
                assert_eq!(
                    m.prepare().albedo(q).map(f32::to_bits),
                    per_call(&m, q).map(f32::to_bits),
                    "{m:?} {q:?}"
                );
            }
        }
    }

    #[test]
    fn floor_and_round_without_libm_are_std_s_own() {
        let mut values = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            0.49999999999999994,
            -0.49999999999999994,
            1e-300,
            -1e-300,
            3.0,
            -3.0,
            4_503_599_627_370_495.5,
            -4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            9.3e18,
            -9.3e18,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            f64::EPSILON,
        ];
        let mut state = 99u64;
        for _ in 0..100_000 {
            state = rng::mix64(state);
            let scale = [1e-3, 1.0, 255.0, 4e4, 1e12][(state % 5) as usize];
            values.push((rng::unit(state) - 0.5) * 2.0 * scale);
        }
        for x in values {
            assert_eq!(floor_i64(x), x.floor() as i64, "floor of {x:e}");
            let (got, want) = (round_f64(x), x.round());
            assert!(
                got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                "round of {x:e}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn domains_change_colour_not_determinism() {
        let kind = ObjectKind::Target(ObjectClass::Couch);
        let a1 = AppearanceDomain::home().object(kind, 42);
        let a2 = AppearanceDomain::home().object(kind, 42);
        let b = AppearanceDomain::shifted().object(kind, 42);
        assert_eq!(a1, a2);
        assert_ne!(a1.main.rgb, b.main.rgb);
    }

    #[test]
    fn hsv_primaries() {
        assert_eq!(hsv(0.0, 1.0, 1.0), [255, 0, 0]);
        assert_eq!(hsv(120.0, 1.0, 1.0), [0, 255, 0]);
        assert_eq!(hsv(240.0, 1.0, 1.0), [0, 0, 255]);
        assert_eq!(hsv(0.0, 0.0, 0.5), [128, 128, 128]);
    }
}
