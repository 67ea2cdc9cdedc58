//! Mask erosion and lifting of mask pixels to voxel keys.

use nalgebra::{Isometry3, Vector3};

use crate::input::{DepthImage, MaskView, PinholeIntrinsics};

/// Erodes `mask` with a `size`×`size` square into `out` (box-sized). Pixels outside the image count as set
/// (OpenCV's default border for `erode`), pixels inside the image but outside the box as unset.
/// `hpass` and `counts` are scratch (box pixels and box columns).
pub fn erode(
    mask: &MaskView<'_>,
    image_w: u32,
    image_h: u32,
    size: u32,
    out: &mut Vec<u8>,
    hpass: &mut Vec<u8>,
    counts: &mut Vec<u32>,
) {
    let (w, h) = (mask.width as usize, mask.height as usize);
    out.clear();
    if size <= 1 {
        out.extend(mask.data.iter().map(|v| u8::from(*v != 0)));
        return;
    }
    let r = (size / 2) as i64;
    let (x0, y0) = (i64::from(mask.x0), i64::from(mask.y0));
    // The window of box column i spans frame columns [x - r, x + r] clipped to the image; it must stay inside the
    // box and be all set. In box coordinates the clipped window is [lo, hi]; any part in the image but outside the
    // box fails.
    let window = |i: i64, origin: i64, len: i64, image_len: i64| -> Option<(usize, usize)> {
        let x = origin + i;
        let lo = (x - r).max(0) - origin;
        let hi = (x + r).min(image_len - 1) - origin;
        (lo >= 0 && hi < len).then_some((lo as usize, hi as usize))
    };
    hpass.clear();
    hpass.resize(w * h, 0);
    for row in 0..h {
        let src = &mask.data[row * w..(row + 1) * w];
        // Prefix counts of set pixels: the window [lo, hi] passes when all of it is set.
        let dst = &mut hpass[row * w..(row + 1) * w];
        let mut run = 0usize;
        counts.clear();
        counts.push(0);
        for v in src {
            run += usize::from(*v != 0);
            counts.push(run as u32);
        }
        for (i, d) in dst.iter_mut().enumerate() {
            *d = match window(i as i64, x0, w as i64, i64::from(image_w)) {
                Some((lo, hi)) => u8::from((counts[hi + 1] - counts[lo]) as usize == hi - lo + 1),
                None => 0,
            };
        }
    }
    out.resize(w * h, 0);
    // Vertical pass with per-column prefix counts carried down the rows: counts[row][col] flattened would cost
    // (h+1)*w; instead keep a sliding sum per column over the clipped window.
    counts.clear();
    counts.resize(w, 0);
    let mut lo_prev = 0usize;
    let mut hi_prev: isize = -1;
    for row in 0..h {
        let Some((lo, hi)) = window(row as i64, y0, h as i64, i64::from(image_h)) else {
            continue;
        };
        // Slide the window [lo_prev, hi_prev] to [lo, hi] (both ends only move down).
        while (hi_prev as i64) < hi as i64 {
            hi_prev += 1;
            let r0 = hi_prev as usize * w;
            for (c, v) in counts.iter_mut().zip(&hpass[r0..r0 + w]) {
                *c += u32::from(*v);
            }
        }
        while lo_prev < lo {
            if (lo_prev as isize) <= hi_prev {
                let r0 = lo_prev * w;
                for (c, v) in counts.iter_mut().zip(&hpass[r0..r0 + w]) {
                    *c -= u32::from(*v);
                }
            }
            lo_prev += 1;
        }
        let need = (hi - lo + 1) as u32;
        for (o, c) in out[row * w..(row + 1) * w].iter_mut().zip(counts.iter()) {
            *o = u8::from(*c == need);
        }
    }
}

/// Per-frame constants for lifting pixels to world points.
#[derive(Debug, Clone, Copy)]
pub struct Lifter {
    r0: Vector3<f64>,
    r1: Vector3<f64>,
    r2: Vector3<f64>,
    t: Vector3<f64>,
    k: PinholeIntrinsics,
    scale: f64,
    min_units: u32,
    max_units: u32,
}

impl Lifter {
    /// Constants for one frame; depth units strictly inside (min, max) metres are valid.
    pub fn new(
        world_from_camera: &Isometry3<f64>,
        k: PinholeIntrinsics,
        depth: &DepthImage<'_>,
        min_m: f64,
        max_m: f64,
    ) -> Self {
        let r = world_from_camera.rotation.to_rotation_matrix();
        let m = r.matrix();
        let scale = depth.metres_per_unit;
        // Valid units u satisfy min < u * scale < max.
        let min_units = (min_m / scale).floor().clamp(0.0, 65535.0) as u32;
        let max_units = (max_m / scale).ceil().clamp(0.0, 65536.0) as u32;
        Self {
            r0: m.column(0).into(),
            r1: m.column(1).into(),
            r2: m.column(2).into(),
            t: world_from_camera.translation.vector,
            k,
            scale,
            min_units,
            max_units,
        }
    }

    /// World direction (unscaled by depth) of row v's pixels, minus the column term.
    #[inline]
    pub fn row_base(&self, v: u32) -> Vector3<f64> {
        self.r1 * ((f64::from(v) - self.k.cy) / self.k.fy) + self.r2
    }

    /// World point of pixel column u with the row's base, or None if its depth is out of range.
    #[inline]
    pub fn point(&self, row_base: &Vector3<f64>, u: u32, units: u16) -> Option<Vector3<f64>> {
        let units = u32::from(units);
        if units <= self.min_units || units >= self.max_units {
            return None;
        }
        let z = f64::from(units) * self.scale;
        let dir = self.r0 * ((f64::from(u) - self.k.cx) / self.k.fx) + row_base;
        Some(self.t + dir * z)
    }

    /// Camera position in the world.
    pub fn origin(&self) -> Vector3<f64> {
        self.t
    }

    /// World direction of the optical ray through (u, v), unnormalised.
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        self.r0 * ((u - self.k.cx) / self.k.fx) + self.r1 * ((v - self.k.cy) / self.k.fy) + self.r2
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

    use proptest::prelude::*;

    use super::*;

    /// Direct definition: a pixel survives if every image pixel of its window is set (outside the box = unset,
    /// outside the image = set).
    fn reference(mask: &MaskView<'_>, iw: u32, ih: u32, size: u32) -> Vec<u8> {
        let r = i64::from(size / 2);
        let mut out = vec![0u8; mask.data.len()];
        for row in 0..mask.height as i64 {
            for col in 0..mask.width as i64 {
                let (x, y) = (i64::from(mask.x0) + col, i64::from(mask.y0) + row);
                let mut all = true;
                for yy in y - r..=y + r {
                    for xx in x - r..=x + r {
                        if xx < 0 || yy < 0 || xx >= i64::from(iw) || yy >= i64::from(ih) {
                            continue;
                        }
                        let (bx, by) = (xx - i64::from(mask.x0), yy - i64::from(mask.y0));
                        let set = bx >= 0
                            && by >= 0
                            && bx < i64::from(mask.width)
                            && by < i64::from(mask.height)
                            && mask.data[(by * i64::from(mask.width) + bx) as usize] != 0;
                        all &= set;
                    }
                }
                out[(row * i64::from(mask.width) + col) as usize] = u8::from(all);
            }
        }
        out
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            rng_seed: proptest::test_runner::RngSeed::Fixed(7),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        #[test]
        fn erosion_equals_the_definition(
            (iw, ih, x0, y0, w, h) in (4u32..24, 4u32..24).prop_flat_map(|(iw, ih)| (Just(iw), Just(ih), 0..iw, 0..ih))
                .prop_flat_map(|(iw, ih, x0, y0)| (Just(iw), Just(ih), Just(x0), Just(y0), 1..=iw - x0, 1..=ih - y0)),
            size in prop::sample::select(vec![0u32, 1, 3, 5, 7]),
            seed in any::<u64>(),
        ) {
            let mut s = seed | 1;
            let data: Vec<u8> = (0..w * h).map(|_| { s ^= s << 13; s ^= s >> 7; s ^= s << 17; u8::from(s % 5 != 0) }).collect();
            let mask = MaskView { x0, y0, width: w, height: h, data: &data };
            let (mut out, mut hp, mut counts) = (Vec::new(), Vec::new(), Vec::new());
            erode(&mask, iw, ih, size, &mut out, &mut hp, &mut counts);
            let expected = if size <= 1 { data.iter().map(|v| u8::from(*v != 0)).collect() } else { reference(&mask, iw, ih, size) };
            prop_assert_eq!(out, expected);
        }
    }
}
