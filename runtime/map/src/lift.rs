//! Mask erosion and lifting of mask pixels to voxel keys.

use nalgebra::{Isometry3, Vector3};

use crate::input::{DepthImage, MaskView, PinholeIntrinsics};

/// Erodes `mask` with a `size`×`size` square into `out` (box-sized). Pixels outside the image count as set
/// (OpenCV's default border for `erode`), pixels inside the image but outside the box as unset. Only box rows
/// `0, row_stride, 2·row_stride, …` of `out` are computed (the rows the lifter samples); the others are 0.
/// The square is separable and its border rule too (a window's centre is in the box, so a row or column of it
/// that leaves the box inside the image holds an unset pixel): each sampled row is the vertical AND of its
/// window's rows into `row` (box-wide scratch), then the horizontal AND of that, both over shifted byte
/// slices, which the compiler vectorises.
pub fn erode(
    mask: &MaskView<'_>,
    image_w: u32,
    image_h: u32,
    size: u32,
    row_stride: usize,
    out: &mut Vec<u8>,
    row: &mut Vec<u8>,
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
    out.resize(w * h, 0);
    row.clear();
    row.resize(w, 0);
    let set = |v: &u8| u8::from(*v != 0);
    for y in (0..h).step_by(row_stride.max(1)) {
        // A window row outside the box but inside the image unsets the whole row.
        let above_unset = y < r && y0 > 0;
        let below_unset = y + r >= h && y0 + h < ih;
        if above_unset || below_unset {
            continue;
        }
        let first = y.saturating_sub(r);
        let last = (y + r).min(h - 1);
        for (acc, v) in row.iter_mut().zip(&mask.data[first * w..(first + 1) * w]) {
            *acc = set(v);
        }
        for o in first + 1..=last {
            for (acc, v) in row.iter_mut().zip(&mask.data[o * w..(o + 1) * w]) {
                *acc &= set(v);
            }
        }
        let dst = &mut out[y * w..(y + 1) * w];
        dst.copy_from_slice(row);
        for d in 1..=r {
            if d < w {
                for (o, s) in dst[d..].iter_mut().zip(&row[..w - d]) {
                    *o &= *s;
                }
                for (o, s) in dst[..w - d].iter_mut().zip(&row[d..]) {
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
}

/// `x.floor()` as an integer without the libm call (x86-64 without SSE4.1 has no floor instruction); saturates
/// like `as` for values beyond the range.
#[inline]
pub fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    // Saturating: below i64::MIN, `as` already gave MIN (and `i - 1` would overflow).
    if (i as f64) > x { i.saturating_sub(1) } else { i }
}

/// `1.5 · 2^52`: adding it to an `f64` of magnitude below 2^51 rounds it to an integer held in the sum's low
/// mantissa bits.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;

/// `x.floor()` as an `i32` for `x` within the `i32` range, by the magic-number rounding: additions, a compare and
/// the sum's low bits, where `as` would be a conversion plus saturation checks — and all of it vectorises on
/// baseline x86-64 (no SSE4.1 floor). Equal to `floor_i64(x) as i32` for every `x` in `[-2^31, 2^31)` (test).
#[inline(always)]
pub fn floor_i32_in_range(x: f64) -> i32 {
    let y = x + ROUND_MAGIC;
    // The rounded integer as an f64 (exact) and as the sum's low 32 bits (two's complement).
    let rounded = y - ROUND_MAGIC;
    (y.to_bits() as i32).wrapping_sub(i32::from(rounded > x))
}

/// The voxel coordinate of `x` = a world coordinate / voxel size: its floor, saturating beyond the `i32` range
/// (beyond every block, so the voxel update drops and counts it). Every voxel key of the crate is three of
/// these: the lift's, the point path's and reconciliation's, so that all agree.
#[inline(always)]
pub fn voxel_coord(x: f64) -> i32 {
    floor_i32_in_range(x.clamp(-2_147_483_648.0, 2_147_483_647.0))
}

/// Sampled pixels lifted per call of [`Lifter::row_keys`]: its scratch lives on the stack.
pub const ROW_CHUNK: usize = 64;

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

    /// Voxel keys of a run of one row's pixels, sampled every `stride` from the first and at most
    /// [`ROW_CHUNK`] of them, in column order, each dropped when its mask byte is 0, its depth out of range, or
    /// its key equal to the previous one kept (`last`, updated): the lifter's per-pixel loop in three passes
    /// without branches (gather the valid samples; their keys, which vectorise; drop repeats). `mask`, `depth`
    /// and `columns` (the columns' terms, [`Lifter::column_terms`]) cover the same run of pixels; `row_base` as
    /// [`Lifter::row_base`]; `inv` is 1 / voxel size. Writes the kept keys to the front of `out` and returns how
    /// many. Keys are the [`voxel_coord`]s of [`Lifter::point`] · `inv`, bit for bit. `stride` ≥ 1.
    #[allow(clippy::too_many_arguments)] // the row's three slices, its stride and the lift's state
    #[inline]
    pub fn row_keys(
        &self,
        row_base: &Vector3<f64>,
        mask: &[u8],
        depth: &[u16],
        columns: &[f64],
        stride: usize,
        inv: f64,
        last: &mut [i32; 3],
        out: &mut [[i32; 3]; ROW_CHUNK],
    ) -> usize {
        debug_assert!(stride >= 1, "a stride of 0 samples nothing");
        let len = mask.len().min(depth.len()).min(columns.len());
        let count = len.div_ceil(stride).min(ROW_CHUNK);
        let (mask, depth, columns) = (&mask[..len], &depth[..len], &columns[..len]);
        let mut zs = [0.0f64; ROW_CHUNK];
        let mut terms = [0.0f64; ROW_CHUNK];
        let mut n = 0;
        for j in 0..count {
            let i = j * stride;
            let units = u32::from(depth[i]);
            zs[n] = f64::from(units) * self.scale;
            terms[n] = columns[i];
            n += usize::from((mask[i] != 0) & (units > self.min_units) & (units < self.max_units));
        }
        let mut keys = [[0i32; ROW_CHUNK]; 3];
        let [kx, ky, kz] = &mut keys;
        let (r0, b, t) = (&self.r0, row_base, &self.t);
        for ((((z, column), kx), ky), kz) in zs[..n]
            .iter()
            .zip(&terms[..n])
            .zip(&mut kx[..n])
            .zip(&mut ky[..n])
            .zip(&mut kz[..n])
        {
            // The same operations, in the same order, as `point`: dir = r0 · column + base; p = t + dir · z.
            let (z, c) = (*z, *column);
            *kx = voxel_coord((t.x + (r0.x * c + b.x) * z) * inv);
            *ky = voxel_coord((t.y + (r0.y * c + b.y) * z) * inv);
            *kz = voxel_coord((t.z + (r0.z * c + b.z) * z) * inv);
        }
        let mut len = 0;
        for ((x, y), z) in kx[..n].iter().zip(&ky[..n]).zip(&kz[..n]) {
            let key = [*x, *y, *z];
            out[len] = key;
            len += usize::from(key != *last);
            *last = key;
        }
        len
    }

    /// `(u - cx) / fx` of every column `u` of the frame's depth image.
    pub fn column_terms(&self) -> &[f64] {
        &self.column_terms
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

    /// A full mask's erosion is decided by the border rules alone: every box of a small image, every size.
    #[test]
    fn erosion_of_a_full_mask_follows_the_border_rules() {
        let (iw, ih) = (9u32, 8u32);
        let (mut out, mut scratch) = (Vec::new(), Vec::new());
        for (x0, y0) in (0..iw).flat_map(|x| (0..ih).map(move |y| (x, y))) {
            for (w, h) in (1..=iw - x0).flat_map(|w| (1..=ih - y0).map(move |h| (w, h))) {
                let data = vec![1u8; (w * h) as usize];
                let mask = MaskView {
                    x0,
                    y0,
                    width: w,
                    height: h,
                    data: &data,
                };
                for (size, stride) in [3u32, 5, 7]
                    .into_iter()
                    .flat_map(|s| (1usize..=3).map(move |t| (s, t)))
                {
                    erode(&mask, iw, ih, size, stride, &mut out, &mut scratch);
                    let expected = reference(&mask, iw, ih, size);
                    for row in (0..h as usize).step_by(stride) {
                        let span = row * w as usize..(row + 1) * w as usize;
                        assert_eq!(
                            &out[span.clone()],
                            &expected[span],
                            "box {x0},{y0} {w}x{h}, size {size}, row {row}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn floor_i32_in_range_equals_floor() {
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        let draws = (0..200_000).map(|i| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            // Uniform over the range, then near integers, then tiny.
            let unit = (s >> 11) as f64 / (1u64 << 53) as f64;
            match i % 3 {
                0 => (unit - 0.5) * 4_294_967_295.0,
                1 => ((unit - 0.5) * 2e4).round() + (unit - 0.5) * 1e-9,
                _ => (unit - 0.5) * 1e-300,
            }
        });
        let edges = [
            -2_147_483_648.0,
            -2_147_483_647.5,
            2_147_483_646.5,
            2_147_483_647.0,
            -0.0,
            0.0,
            -0.5,
            0.5,
            -1.5,
            2.5,
            -1e-300,
            0.999_999_999_999_999_9,
        ];
        for x in edges.into_iter().chain(draws) {
            assert_eq!(floor_i32_in_range(x), floor_i64(x) as i32, "{x}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            rng_seed: proptest::test_runner::RngSeed::Fixed(7),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        /// The chunked, branch-free row lift, driven chunk by chunk over two rows as the fusion drives it, keeps
        /// exactly the keys of the per-pixel loop it replaced.
        #[test]
        fn row_keys_equal_the_per_pixel_loop(
            yaw in -3.2f64..3.2,
            pitch in -0.6f64..0.6,
            tx in -1e3f64..1e3,
            n in 0usize..=3 * ROW_CHUNK,
            stride in 1usize..4,
            seed in any::<u64>(),
        ) {
            let (w, h) = (3 * ROW_CHUNK as u32, 3u32);
            let mut s = seed | 1;
            let mut next = move || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; s };
            // Runs of equal depths, zeros, out-of-range units and a sparse mask.
            let depth: Vec<u16> = (0..w * h).map(|_| match next() % 6 { 0 => 0, 1 => 65_535, _ => 1500 + (next() % 4) as u16 * 7 }).collect();
            let mask: Vec<u8> = (0..2 * n).map(|_| u8::from(next() % 4 != 0)).collect();
            let k = PinholeIntrinsics { fx: 50.0, fy: 50.0, cx: 95.5, cy: 1.0 };
            let image = DepthImage { width: w, height: h, metres_per_unit: 0.001, depth: &depth };
            let pose = Isometry3::new(Vector3::new(tx, -0.5 * tx, 1.2), Vector3::new(pitch, 0.1, yaw));
            let lifter = Lifter::new(&pose, k, &image, 0.1, 15.0);
            let inv = 1.0 / 0.05;
            let (mut expected, mut kept) = (Vec::new(), Vec::new());
            let (mut last_expected, mut last) = ([i32::MIN; 3], [i32::MIN; 3]);
            let mut out = [[0; 3]; ROW_CHUNK];
            for (v, mask) in [1u32, 2].into_iter().zip(mask.chunks_exact(n.max(1))) {
                let base = lifter.row_base(v);
                let row = &depth[(v * w) as usize..][..n];
                for u in (0..n).step_by(stride) {
                    let Some(p) = lifter.point(&base, u as u32, row[u]).filter(|_| mask[u] != 0) else { continue };
                    let key = [floor_i64(p.x * inv) as i32, floor_i64(p.y * inv) as i32, floor_i64(p.z * inv) as i32];
                    if key != last_expected {
                        expected.push(key);
                        last_expected = key;
                    }
                }
                for start in (0..n).step_by(ROW_CHUNK * stride) {
                    let span = start..(start + ROW_CHUNK * stride).min(n);
                    let columns = &lifter.column_terms()[span.clone()];
                    let got = lifter.row_keys(&base, &mask[span.clone()], &row[span], columns, stride, inv, &mut last, &mut out);
                    kept.extend_from_slice(&out[..got]);
                }
            }
            prop_assert_eq!(kept, expected);
            prop_assert_eq!(last, last_expected);
        }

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
            let (mut out, mut scratch) = (Vec::new(), Vec::new());
            erode(&mask, iw, ih, size, stride, &mut out, &mut scratch);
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
