//! Mask erosion and lifting of mask pixels to voxel keys.

use nalgebra::{Isometry3, Vector3};

use crate::input::{DepthImage, MaskView, PinholeIntrinsics};

/// Erodes `mask` with a `size`×`size` square into `out` (box-sized). Pixels outside the image count as set
/// (OpenCV's default border for `erode`), pixels inside the image but outside the box as unset. Only box rows
/// `0, row_stride, 2·row_stride, …` of `out` are computed (the rows the lifter samples); the others are 0.
/// Both passes are AND-ing of shifted byte slices (the compiler vectorises them); `hpass` is box-sized scratch.
pub fn erode(
    mask: &MaskView<'_>,
    image_w: u32,
    image_h: u32,
    size: u32,
    row_stride: usize,
    out: &mut Vec<u8>,
    hpass: &mut Vec<u8>,
) {
    let (w, h) = (mask.width as usize, mask.height as usize);
    out.clear();
    if size <= 1 {
        out.extend(mask.data.iter().map(|v| u8::from(*v != 0)));
        return;
    }
    let r = (size / 2) as usize;
    let (x0, y0) = (mask.x0 as usize, mask.y0 as usize);
    let (iw, ih) = (image_w as usize, image_h as usize);
    hpass.clear();
    hpass.extend(mask.data.iter().map(|v| u8::from(*v != 0)));
    out.resize(w * h, 0);
    // Horizontal: out = AND over the columns i-d and i+d, d = 1..=r, of the row (written into `out`, then swapped
    // in the vertical pass's role as its source).
    for row in 0..h {
        let src = &hpass[row * w..(row + 1) * w];
        let dst = &mut out[row * w..(row + 1) * w];
        dst.copy_from_slice(src);
        for d in 1..=r {
            if d < w {
                for (o, s) in dst[d..].iter_mut().zip(&src[..w - d]) {
                    *o &= *s;
                }
                for (o, s) in dst[..w - d].iter_mut().zip(&src[d..]) {
                    *o &= *s;
                }
            }
            // Columns whose neighbour at distance d is outside the box: unset if that neighbour is in the image.
            for (i, o) in dst.iter_mut().enumerate().take(d.min(w)) {
                if x0 + i >= d {
                    *o = 0;
                }
            }
            let start = w.saturating_sub(d);
            for (i, o) in dst.iter_mut().enumerate().skip(start) {
                if x0 + i + d < iw {
                    *o = 0;
                }
            }
        }
    }
    std::mem::swap(out, hpass);
    out.clear();
    out.resize(w * h, 0);
    // Vertical, only on sampled rows: AND of the horizontally eroded rows y-d and y+d, d = 1..=r.
    for row in (0..h).step_by(row_stride.max(1)) {
        let dst = &mut out[row * w..(row + 1) * w];
        dst.copy_from_slice(&hpass[row * w..(row + 1) * w]);
        for d in 1..=r {
            for other in [row.checked_sub(d), Some(row + d)] {
                match other {
                    Some(o) if o < h => {
                        for (v, s) in dst.iter_mut().zip(&hpass[o * w..(o + 1) * w]) {
                            *v &= *s;
                        }
                    }
                    // Outside the box: unset when inside the image, ignored when outside it.
                    Some(o) => {
                        if y0 + o < ih {
                            dst.fill(0);
                        }
                    }
                    None => {
                        if y0 + row >= d {
                            dst.fill(0);
                        }
                    }
                }
            }
        }
    }
}

/// `x.floor()` as an integer without the libm call (x86-64 without SSE4.1 has no floor instruction); saturates
/// like `as` for values beyond the range.
#[inline]
pub fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    // Saturating: below i64::MIN, `as` already gave MIN (and `i - 1` would overflow).
    if (i as f64) > x { i.saturating_sub(1) } else { i }
}

/// Per-frame constants for lifting pixels to world points.
#[derive(Debug, Clone)]
pub struct Lifter {
    r0: Vector3<f64>,
    r1: Vector3<f64>,
    r2: Vector3<f64>,
    t: Vector3<f64>,
    k: PinholeIntrinsics,
    scale: f64,
    min_units: u32,
    max_units: u32,
    /// `(u - cx) / fx` of every column `u` of the depth image: the same value [`Lifter::point`] would
    /// compute, divided once per frame instead of once per pixel.
    column_terms: Vec<f64>,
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
            column_terms: (0..depth.width).map(|u| (f64::from(u) - k.cx) / k.fx).collect(),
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
        let column = match self.column_terms.get(u as usize) {
            Some(&c) => c,
            None => (f64::from(u) - self.k.cx) / self.k.fx,
        };
        let dir = self.r0 * column + row_base;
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

    #[test]
    fn floor_i64_equals_floor() {
        for x in [
            -2.5,
            -2.0,
            -1e-12,
            -0.0,
            0.0,
            1e-12,
            0.999_999,
            1.0,
            7.5,
            -7.5,
            1e9 + 0.5,
            -1e9 - 0.5,
            // Beyond i64's range both saturate (the subtraction once overflowed here).
            -1e300,
            1e300,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NAN,
        ] {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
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
            stride in 1usize..4,
            seed in any::<u64>(),
        ) {
            let mut s = seed | 1;
            let data: Vec<u8> = (0..w * h).map(|_| { s ^= s << 13; s ^= s >> 7; s ^= s << 17; u8::from(s % 5 != 0) }).collect();
            let mask = MaskView { x0, y0, width: w, height: h, data: &data };
            let (mut out, mut hp) = (Vec::new(), Vec::new());
            erode(&mask, iw, ih, size, stride, &mut out, &mut hp);
            let expected = if size <= 1 { data.iter().map(|v| u8::from(*v != 0)).collect() } else { reference(&mask, iw, ih, size) };
            // Rows the lifter samples must match the definition (with no erosion every row is copied).
            let rows: Vec<usize> = if size <= 1 { (0..h as usize).collect() } else { (0..h as usize).step_by(stride).collect() };
            for row in rows {
                let span = row * w as usize..(row + 1) * w as usize;
                prop_assert_eq!(&out[span.clone()], &expected[span]);
            }
        }
    }
}
