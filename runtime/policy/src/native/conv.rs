//! The encoder's layers: 3 × 3 convolutions with padding 1, each followed by ReLU and, for the first
//! three, a 2 × 2 max-pool of stride 2 — in the order of `models/lookaround_models/policy_net.py`.
//!
//! The first convolution (2 input channels) runs directly, row by row. The other four run as Winograd
//! F(2 × 2, 3 × 3) (Lavin & Gray, "Fast Algorithms for Convolutional Neural Networks", 2016): each 2 × 2
//! output tile from a 4 × 4 input tile in 16 products instead of 36, so the 16 elementwise products become
//! 16 matrix products over channels ([`super::gemm`]). A 2 × 2 output tile is exactly one window of the
//! max-pool that follows, so pooling is folded into the output transform: `relu(max(y) + bias)` equals the
//! pooled `relu(y + bias)` exactly (rounding is monotonic).
//!
//! Activations are channel-major, `[channel][row][column]`, as in torch.

use super::gemm::{self, PackedA, gemm, mul_add};

/// A 3 × 3 convolution's weights as torch stores them: `[out][in][3][3]`, and its bias.
#[derive(Debug, Clone)]
pub struct ConvWeights {
    pub cin: usize,
    pub cout: usize,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

/// `out = maxpool2(x)`, `x` is `c × h × w` (h, w even), `out` is `c × h/2 × w/2`.
#[inline(always)]
pub fn max_pool2(x: &[f32], c: usize, h: usize, w: usize, out: &mut [f32]) {
    let (oh, ow) = (h / 2, w / 2);
    for (plane, dst) in x.chunks_exact(h * w).take(c).zip(out.chunks_exact_mut(oh * ow)) {
        for (rows, d) in plane.chunks_exact(2 * w).zip(dst.chunks_exact_mut(ow)) {
            let (r0, r1) = rows.split_at(w);
            for ((d, a), b) in d.iter_mut().zip(r0.chunks_exact(2)).zip(r1.chunks_exact(2)) {
                *d = a[0].max(a[1]).max(b[0].max(b[1]));
            }
        }
    }
}

/// The first convolution, run directly: two output channels × two output rows (one pool window high) ×
/// [`DIRECT_COLUMNS`] columns in registers, each of the 9 × cin taps adding a shifted, contiguous stretch of
/// an input row times one weight, over an input copy padded by one zero on each side. Then ReLU and the
/// 2 × 2 pool. (Two input channels are too few for Winograd's matrix products to pay.)
#[derive(Debug, Clone)]
pub struct DirectPooled {
    w: ConvWeights,
}

/// Output columns per register block of [`DirectPooled`].
pub const DIRECT_COLUMNS: usize = 16;

impl DirectPooled {
    /// The convolution of `w`; see [`Self::fits`] for the inputs it runs on.
    pub fn new(w: ConvWeights) -> Self {
        Self { w }
    }

    /// Whether an `h × w` input can be run: even output channels, `w` a multiple of [`DIRECT_COLUMNS`],
    /// `h` even.
    pub fn fits(&self, h: usize, w: usize) -> bool {
        self.w.cout.is_multiple_of(2) && w.is_multiple_of(DIRECT_COLUMNS) && w > 0 && h.is_multiple_of(2)
    }

    /// f32s of scratch [`Self::run`] needs for an `h × w` input.
    pub fn scratch_len(&self, h: usize, w: usize) -> usize {
        self.w.cin * (h + 2) * (w + 2)
    }

    /// `x` is `cin × h × w`; `out` is `cout × h/2 × w/2`. [`Self::fits`] must hold.
    #[inline(always)]
    pub fn run<const FMA: bool>(&self, x: &[f32], h: usize, w: usize, scratch: &mut [f32], out: &mut [f32]) {
        const N: usize = DIRECT_COLUMNS;
        let ConvWeights {
            cin,
            cout,
            weight,
            bias,
        } = &self.w;
        let (cin, cout) = (*cin, *cout);
        let (pw, ph) = (w + 2, h + 2);
        let padded = &mut scratch[..cin * ph * pw];
        padded.fill(0.0);
        for c in 0..cin {
            for y in 0..h {
                padded[(c * ph + y + 1) * pw + 1..][..w].copy_from_slice(&x[(c * h + y) * w..][..w]);
            }
        }
        let padded = &*padded;
        let (oh, ow) = (h / 2, w / 2);
        for co in (0..cout).step_by(2) {
            let taps = &weight[co * cin * 9..][..2 * cin * 9];
            let (t0, t1) = taps.split_at(cin * 9);
            for i in 0..oh {
                for x0 in (0..w).step_by(N) {
                    // a{channel}{row}: channels co and co + 1, output rows 2i and 2i + 1.
                    let (mut a00, mut a01, mut a10, mut a11) =
                        ([0.0f32; N], [0.0f32; N], [0.0f32; N], [0.0f32; N]);
                    for c in 0..cin {
                        let (w0, w1) = (&t0[c * 9..][..9], &t1[c * 9..][..9]);
                        // Padded rows 2i .. 2i+3 feed output row 2i with tap row r and 2i+1 with r - 1.
                        for r in 0..4 {
                            let row = &padded[(c * ph + 2 * i + r) * pw + x0..][..N + 2];
                            for dx in 0..3 {
                                let seg: &[f32; N] = row[dx..dx + N].try_into().expect("N columns");
                                if r < 3 {
                                    let (wa, wb) = (w0[r * 3 + dx], w1[r * 3 + dx]);
                                    for j in 0..N {
                                        a00[j] = mul_add::<FMA>(wa, seg[j], a00[j]);
                                        a10[j] = mul_add::<FMA>(wb, seg[j], a10[j]);
                                    }
                                }
                                if r > 0 {
                                    let (wa, wb) = (w0[(r - 1) * 3 + dx], w1[(r - 1) * 3 + dx]);
                                    for j in 0..N {
                                        a01[j] = mul_add::<FMA>(wa, seg[j], a01[j]);
                                        a11[j] = mul_add::<FMA>(wb, seg[j], a11[j]);
                                    }
                                }
                            }
                        }
                    }
                    let acc = [[a00, a01], [a10, a11]];
                    for (ch, acc) in acc.iter().enumerate() {
                        let b = bias[co + ch];
                        let dst = &mut out[((co + ch) * oh + i) * ow + x0 / 2..][..N / 2];
                        for (j, d) in dst.iter_mut().enumerate() {
                            let m = acc[0][2 * j]
                                .max(acc[0][2 * j + 1])
                                .max(acc[1][2 * j].max(acc[1][2 * j + 1]));
                            *d = (m + b).max(0.0);
                        }
                    }
                }
            }
        }
    }
}

/// A 3 × 3 convolution (padding 1) + ReLU as Winograd F(2 × 2, 3 × 3), optionally followed by the 2 × 2
/// pool. Weights are transformed (`U = G g Gᵀ`, in f64, then rounded once) and packed at construction.
#[derive(Debug, Clone)]
pub struct Winograd {
    cin: usize,
    cout: usize,
    /// `U[ξ]`, cout × cin, for each of the 16 tile positions ξ.
    u: Vec<PackedA>,
    bias: Vec<f32>,
}

/// A block of tiles' transformed input and products together at most this large (unless one tile row is
/// larger): they stay in L2 from the input transform to the output transform.
pub const BLOCK_BYTES: usize = 192 * 1024;

/// Floats between the transformed input's 16 planes beyond their size: planes a power of two apart
/// would share L1 sets, and the input transform writes all 16 at once.
const PLANE_PAD: usize = 16;

/// Scratch lengths (f32s) for [`Winograd::run`]: transformed input and products of one block.
pub fn winograd_scratch(cin: usize, cout: usize, h: usize, w: usize) -> (usize, usize) {
    let tiles = (h / 2) * (w / 2);
    (16 * (cin * tiles + PLANE_PAD), 16 * cout * tiles)
}

impl Winograd {
    pub fn new(w: &ConvWeights) -> Self {
        const G: [[f64; 3]; 4] = [
            [1.0, 0.0, 0.0],
            [0.5, 0.5, 0.5],
            [0.5, -0.5, 0.5],
            [0.0, 0.0, 1.0],
        ];
        let (cin, cout) = (w.cin, w.cout);
        let mut u = vec![vec![0.0f32; cout * cin]; 16];
        for co in 0..cout {
            for ci in 0..cin {
                let g = &w.weight[(co * cin + ci) * 9..][..9];
                let mut gg = [[0.0f64; 3]; 4];
                for (a, row) in gg.iter_mut().enumerate() {
                    for (col, v) in row.iter_mut().enumerate() {
                        *v = (0..3).map(|r| G[a][r] * f64::from(g[r * 3 + col])).sum();
                    }
                }
                for a in 0..4 {
                    for b in 0..4 {
                        let v: f64 = (0..3).map(|col| gg[a][col] * G[b][col]).sum();
                        u[a * 4 + b][co * cin + ci] = v as f32;
                    }
                }
            }
        }
        Self {
            cin,
            cout,
            u: u.iter().map(|m| PackedA::new(m, cout, cin)).collect(),
            bias: w.bias.clone(),
        }
    }

    /// `x` is `cin × h × w` (h, w even); `out` is `cout × h/2 × w/2` when `pool`, else `cout × h × w`.
    /// `v` and `m` are scratch of [`winograd_scratch`]'s lengths; `rows` 6·w + 2 f32s. Inlined: a call
    /// with constant sizes gets loops of known length.
    ///
    /// Tiles go in blocks of whole tile rows, as many as keep a block's transformed input and products
    /// within [`BLOCK_BYTES`] (so they stay in L2 between the transforms and the products).
    #[allow(clippy::too_many_arguments)] // the input, its shape, three scratch buffers, the output, the pool
    #[inline(always)]
    pub fn run<const FMA: bool>(
        &self,
        x: &[f32],
        h: usize,
        w: usize,
        v: &mut [f32],
        m: &mut [f32],
        rows: &mut [f32],
        out: &mut [f32],
        pool: bool,
    ) {
        let (cin, cout) = (self.cin, self.cout);
        let (th, tw) = (h / 2, w / 2);
        let per_tile = 16 * (cin + cout) * size_of::<f32>();
        // Whole tile rows, and enough of them for a multiple of the kernel's NR columns where the layer
        // has that many tiles.
        let unit = gemm::NR.div_ceil(tw).min(th);
        let block_rows = ((BLOCK_BYTES / per_tile / tw) / unit * unit).clamp(unit, th);
        let mut i0 = 0;
        while i0 < th {
            let nr = block_rows.min(th - i0);
            let nt = nr * tw;
            // v[ξ][ci][tile], planes `plane` apart; m[co][ξ][tile], so that the output transform reads a
            // channel's 16 products from one stretch of memory.
            let plane = cin * nt + PLANE_PAD;
            let (v, m) = (&mut v[..16 * plane], &mut m[..16 * cout * nt]);
            self.input_transform(x, h, w, i0, nr, plane, v, rows);
            for (xi, u) in self.u.iter().enumerate() {
                gemm::<FMA>(
                    u,
                    &v[xi * plane..][..cin * nt],
                    nt,
                    nt,
                    &mut m[xi * nt..],
                    16 * nt,
                );
            }
            self.output_transform(m, h, w, i0, nr, rows, out, pool);
            i0 += nr;
        }
    }

    /// `V = Bᵀ d B` for tile rows `i0 .. i0 + nr`, into `v[ξ][ci][tile]` (tiles of the block, row-major;
    /// planes ξ `stride` apart),
    /// `Bᵀ = [[1,0,-1,0],[0,1,1,0],[0,-1,1,0],[0,1,0,-1]]`: first over a tile's four rows (whole image rows
    /// at once), then over its four columns from the even and odd columns of those (`o[j]` is column
    /// 2j - 1, so `o[0]` is the left padding and `e[tw]` the right).
    #[allow(clippy::too_many_arguments)] // one block of one layer
    #[inline(always)]
    fn input_transform(
        &self,
        x: &[f32],
        h: usize,
        w: usize,
        i0: usize,
        nr: usize,
        stride: usize,
        v: &mut [f32],
        rows: &mut [f32],
    ) {
        let cin = self.cin;
        let tw = w / 2;
        let nt = nr * tw;
        let (zero, rest) = rows.split_at_mut(w);
        zero.fill(0.0);
        let zero = &*zero;
        let (s, eo) = rest.split_at_mut(4 * w);
        let (e, o) = eo.split_at_mut(tw + 1);
        let o = &mut o[..tw + 1];
        for ci in 0..cin {
            let plane = &x[ci * h * w..][..h * w];
            for i in i0..i0 + nr {
                let (r0, r1, r2, r3) = (
                    padded_row(plane, zero, 2 * i, h, w),
                    padded_row(plane, zero, 2 * i + 1, h, w),
                    padded_row(plane, zero, 2 * i + 2, h, w),
                    padded_row(plane, zero, 2 * i + 3, h, w),
                );
                {
                    let (s0, s123) = s.split_at_mut(w);
                    let (s1, s23) = s123.split_at_mut(w);
                    let (s2, s3) = s23.split_at_mut(w);
                    for ((s0, a), b) in s0.iter_mut().zip(r0).zip(r2) {
                        *s0 = a - b;
                    }
                    for (((s1, s2), a), b) in s1.iter_mut().zip(s2.iter_mut()).zip(r1).zip(r2) {
                        *s1 = a + b;
                        *s2 = b - a;
                    }
                    for ((s3, a), b) in s3.iter_mut().zip(r1).zip(r3) {
                        *s3 = a - b;
                    }
                }
                for (k, sk) in s.chunks_exact(w).enumerate() {
                    o[0] = 0.0;
                    e[tw] = 0.0;
                    for ((pair, e), o) in sk.chunks_exact(2).zip(e.iter_mut()).zip(o[1..].iter_mut()) {
                        *e = pair[0];
                        *o = pair[1];
                    }
                    let at = (k * 4) * stride + ci * nt + (i - i0) * tw;
                    let (e, o) = (&*e, &*o);
                    for (d, (a, b)) in v[at..][..tw].iter_mut().zip(o.iter().zip(&o[1..])) {
                        *d = a - b;
                    }
                    for (d, (a, b)) in v[at + stride..][..tw].iter_mut().zip(e.iter().zip(&o[1..])) {
                        *d = a + b;
                    }
                    for (d, (a, b)) in v[at + 2 * stride..][..tw].iter_mut().zip(e.iter().zip(&o[1..])) {
                        *d = b - a;
                    }
                    for (d, (a, b)) in v[at + 3 * stride..][..tw].iter_mut().zip(e.iter().zip(&e[1..])) {
                        *d = a - b;
                    }
                }
            }
        }
    }

    /// `Y = Aᵀ M A` for tile rows `i0 .. i0 + nr` from `m[co][ξ][tile]`, `Aᵀ = [[1,1,1,0],[0,1,-1,-1]]`,
    /// then bias and ReLU, and the pool if the layer has one.
    #[allow(clippy::too_many_arguments)] // one block of one layer
    #[inline(always)]
    fn output_transform(
        &self,
        m: &[f32],
        h: usize,
        w: usize,
        i0: usize,
        nr: usize,
        rows: &mut [f32],
        out: &mut [f32],
        pool: bool,
    ) {
        let (th, tw) = (h / 2, w / 2);
        let nt = nr * tw;
        let (p, _) = rows.split_at_mut(8 * tw);
        for (co, &b) in self.bias.iter().enumerate() {
            for i in i0..i0 + nr {
                let at = co * 16 * nt + (i - i0) * tw;
                {
                    let (p0, p1) = p.split_at_mut(4 * tw);
                    for (q, (p0, p1)) in p0.chunks_exact_mut(tw).zip(p1.chunks_exact_mut(tw)).enumerate() {
                        let (m0, m1, m2, m3) = (
                            &m[at + q * nt..][..tw],
                            &m[at + (4 + q) * nt..][..tw],
                            &m[at + (8 + q) * nt..][..tw],
                            &m[at + (12 + q) * nt..][..tw],
                        );
                        for (j, (p0, p1)) in p0.iter_mut().zip(p1.iter_mut()).enumerate() {
                            *p0 = m0[j] + m1[j] + m2[j];
                            *p1 = m1[j] - m2[j] - m3[j];
                        }
                    }
                }
                let (p0, p1) = p.split_at(4 * tw);
                let (a0, a1, a2, a3) = quarters(p0, tw);
                let (b0, b1, b2, b3) = quarters(p1, tw);
                if pool {
                    let dst = &mut out[(co * th + i) * tw..][..tw];
                    for (j, d) in dst.iter_mut().enumerate() {
                        let y00 = a0[j] + a1[j] + a2[j];
                        let y01 = a1[j] - a2[j] - a3[j];
                        let y10 = b0[j] + b1[j] + b2[j];
                        let y11 = b1[j] - b2[j] - b3[j];
                        *d = (y00.max(y01).max(y10.max(y11)) + b).max(0.0);
                    }
                } else {
                    let dst = &mut out[(co * h + 2 * i) * w..][..2 * w];
                    let (d0, d1) = dst.split_at_mut(w);
                    for (j, (d0, d1)) in d0.chunks_exact_mut(2).zip(d1.chunks_exact_mut(2)).enumerate() {
                        d0[0] = (a0[j] + a1[j] + a2[j] + b).max(0.0);
                        d0[1] = (a1[j] - a2[j] - a3[j] + b).max(0.0);
                        d1[0] = (b0[j] + b1[j] + b2[j] + b).max(0.0);
                        d1[1] = (b1[j] - b2[j] - b3[j] + b).max(0.0);
                    }
                }
            }
        }
    }
}

/// Row `r - 1` of an `h × w` plane, or `zero` outside it (so that `r = 0` is the padding row above).
#[inline(always)]
fn padded_row<'a>(plane: &'a [f32], zero: &'a [f32], r: usize, h: usize, w: usize) -> &'a [f32] {
    if r == 0 || r > h {
        zero
    } else {
        &plane[(r - 1) * w..][..w]
    }
}

/// The four consecutive `n`-long parts of `x`.
#[inline(always)]
fn quarters(x: &[f32], n: usize) -> (&[f32], &[f32], &[f32], &[f32]) {
    (&x[..n], &x[n..2 * n], &x[2 * n..3 * n], &x[3 * n..4 * n])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform draws in [-0.5, 0.5) from a fixed seed.
    fn draws(seed: u64, n: usize) -> Vec<f32> {
        let mut state = seed;
        (0..n)
            .map(|_| {
                state = state
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5
            })
            .collect()
    }

    fn weights(cin: usize, cout: usize, seed: u64) -> ConvWeights {
        ConvWeights {
            cin,
            cout,
            weight: draws(seed, cout * cin * 9),
            bias: draws(seed + 1, cout),
        }
    }

    /// torch's `relu(conv2d(x, w, b, padding=1))`, then `max_pool2d(·, 2)` if `pool`, in f64.
    fn reference(w: &ConvWeights, x: &[f32], h: usize, width: usize, pool: bool) -> Vec<f32> {
        let mut y = vec![0.0f32; w.cout * h * width];
        for co in 0..w.cout {
            for r in 0..h {
                for c in 0..width {
                    let mut s = f64::from(w.bias[co]);
                    for ci in 0..w.cin {
                        for dy in 0..3 {
                            for dx in 0..3 {
                                let (yy, xx) = ((r + dy).wrapping_sub(1), (c + dx).wrapping_sub(1));
                                if yy < h && xx < width {
                                    s += f64::from(w.weight[((co * w.cin + ci) * 3 + dy) * 3 + dx])
                                        * f64::from(x[(ci * h + yy) * width + xx]);
                                }
                            }
                        }
                    }
                    y[(co * h + r) * width + c] = (s as f32).max(0.0);
                }
            }
        }
        if !pool {
            return y;
        }
        let mut p = vec![0.0f32; w.cout * h * width / 4];
        max_pool2(&y, w.cout, h, width, &mut p);
        p
    }

    fn worst(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
    }

    /// Both instruction paths this machine has.
    fn paths() -> Vec<bool> {
        if super::super::Isa::detect() == super::super::Isa::Avx2Fma {
            vec![false, true]
        } else {
            vec![false]
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn winograd_fma(
        c: &Winograd,
        x: &[f32],
        (h, w): (usize, usize),
        (v, m, rows): (&mut [f32], &mut [f32], &mut [f32]),
        out: &mut [f32],
        pool: bool,
    ) {
        c.run::<true>(x, h, w, v, m, rows, out, pool);
    }

    #[test]
    fn winograd_layers_equal_the_direct_convolution_pooled_or_not() {
        // The network's four Winograd layers at K = 128, one at K = 64 whose tiles are fewer than the
        // kernel's columns, and a non-square input with a ragged last block.
        let cases = [
            (32, 64, 32, 32, true),
            (64, 128, 16, 16, true),
            (128, 64, 8, 8, false),
            (64, 32, 8, 8, false),
            (64, 32, 4, 4, false),
            (8, 4, 30, 70, true),
        ];
        for (n, &(cin, cout, h, w, pool)) in cases.iter().enumerate() {
            let weights = weights(cin, cout, 10 + n as u64);
            let x: Vec<f32> = draws(100 + n as u64, cin * h * w)
                .iter()
                .map(|v| v + 0.5)
                .collect();
            let want = reference(&weights, &x, h, w, pool);
            let conv = Winograd::new(&weights);
            let (vl, ml) = winograd_scratch(cin, cout, h, w);
            for fma in paths() {
                let (mut v, mut m, mut rows) = (vec![0.0; vl], vec![0.0; ml], vec![0.0; 6 * w + 2]);
                let mut got = vec![f32::NAN; want.len()];
                if fma {
                    #[cfg(target_arch = "x86_64")]
                    #[allow(unsafe_code, reason = "the test calls the AVX2 + FMA build of the layer")]
                    // SAFETY: paths() offers fma only where the CPU has AVX2 and FMA.
                    unsafe {
                        winograd_fma(&conv, &x, (h, w), (&mut v, &mut m, &mut rows), &mut got, pool);
                    }
                } else {
                    conv.run::<false>(&x, h, w, &mut v, &mut m, &mut rows, &mut got, pool);
                }
                let err = worst(&want, &got);
                let scale = want.iter().fold(0.0f32, |a, b| a.max(b.abs()));
                assert!(
                    err <= 2e-6 * scale.max(1.0),
                    "case {n} (fma {fma}): {err:e} of {scale}"
                );
            }
        }
    }

    #[test]
    fn the_direct_first_layer_equals_the_direct_convolution_then_the_pool() {
        for (n, &(cin, cout, h, w)) in [(2, 32, 64, 64), (2, 4, 6, 32), (3, 2, 2, 16)].iter().enumerate() {
            let weights = weights(cin, cout, 20 + n as u64);
            let x: Vec<f32> = draws(200 + n as u64, cin * h * w)
                .iter()
                .map(|v| v * 3.0)
                .collect();
            let want = reference(&weights, &x, h, w, true);
            let conv = DirectPooled::new(weights);
            assert!(conv.fits(h, w));
            let mut scratch = vec![0.0; conv.scratch_len(h, w)];
            let mut got = vec![f32::NAN; want.len()];
            conv.run::<false>(&x, h, w, &mut scratch, &mut got);
            let err = worst(&want, &got);
            assert!(err <= 2e-6, "case {n}: {err:e}");
        }
        let odd = DirectPooled::new(weights(2, 3, 1));
        assert!(!odd.fits(64, 64), "odd output channels are not run");
        assert!(
            !DirectPooled::new(weights(2, 4, 1)).fits(64, 60),
            "a width not a multiple of 16 is not run"
        );
    }

    #[test]
    fn the_input_pool_takes_each_windows_maximum() {
        let x = [1.0, 5.0, -2.0, 0.0, 3.0, 2.0, -1.0, -3.0];
        let mut out = [0.0; 2];
        max_pool2(&x, 1, 2, 4, &mut out);
        assert_eq!(out, [5.0, 0.0]);
    }
}
