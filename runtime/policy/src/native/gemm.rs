//! The one matrix product the Winograd convolutions need, `C = A · B`, with `A` (the transformed weights)
//! packed once at load and `B` (the transformed input) read in place.
//!
//! Why not a library: matrixmultiply (already in the build through tract's ndarray) packs both operands on
//! every call, which cost an eighth of the network's time on these small products (m ≤ 128, k ≤ 128), and
//! the weights never change. This kernel is 4 rows × 16 columns of `C` in sixteen accumulators' worth of
//! registers, over the whole `k` at once (k ≤ 128 keeps a 16-column panel of `B`, 8 KB, in L1).

/// Rows of `C` per block: `A` is packed in blocks of this many rows.
pub const MR: usize = 4;
/// Columns of `C` per block.
pub const NR: usize = 16;

/// `A` (m × k, row-major) repacked so that a block of [`MR`] rows is read as one stream: element
/// `(block · k + kk) · MR + r` is `A[block · MR + r][kk]`.
#[derive(Debug, Clone)]
pub struct PackedA {
    pub m: usize,
    pub k: usize,
    data: Vec<f32>,
}

impl PackedA {
    /// Packs the row-major `m × k` matrix `a`; `m` must be a multiple of [`MR`].
    pub fn new(a: &[f32], m: usize, k: usize) -> Self {
        assert_eq!(a.len(), m * k);
        assert_eq!(m % MR, 0, "rows {m} not a multiple of {MR}");
        let mut data = vec![0.0; m * k];
        for block in 0..m / MR {
            for kk in 0..k {
                for r in 0..MR {
                    data[(block * k + kk) * MR + r] = a[(block * MR + r) * k + kk];
                }
            }
        }
        Self { m, k, data }
    }
}

/// `c = a · b`: `b` is `k × n` with rows `ldb` apart, `c` is `m × n` with rows `ldc` apart (overwritten;
/// what lies between rows is untouched).
#[inline(always)]
pub fn gemm<const FMA: bool>(a: &PackedA, b: &[f32], ldb: usize, n: usize, c: &mut [f32], ldc: usize) {
    let (m, k) = (a.m, a.k);
    assert!(k == 0 || b.len() >= (k - 1) * ldb + n);
    assert!(m == 0 || (ldc >= n && c.len() >= (m - 1) * ldc + n));
    let full = n - n % NR;
    for block in 0..m / MR {
        let panel = &a.data[block * k * MR..][..k * MR];
        let mut col = 0;
        while col < full {
            let mut acc = [[0.0f32; NR]; MR];
            for (ak, b_row) in panel.chunks_exact(MR).zip(b[col..].chunks(ldb)) {
                let bk_row: &[f32; NR] = b_row[..NR].try_into().expect("NR columns");
                for r in 0..MR {
                    let ar = ak[r];
                    for j in 0..NR {
                        acc[r][j] = mul_add::<FMA>(ar, bk_row[j], acc[r][j]);
                    }
                }
            }
            for (r, row) in acc.iter().enumerate() {
                c[(block * MR + r) * ldc + col..][..NR].copy_from_slice(row);
            }
            col += NR;
        }
        for col in full..n {
            for r in 0..MR {
                let mut s = 0.0f32;
                for kk in 0..k {
                    s = mul_add::<FMA>(panel[kk * MR + r], b[kk * ldb + col], s);
                }
                c[(block * MR + r) * ldc + col] = s;
            }
        }
    }
}

/// `a · b + c`, fused where the caller runs with FMA enabled (one rounding), else two roundings: without
/// the `fma` target feature `f32::mul_add` is a library call.
#[inline(always)]
pub fn mul_add<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_packed_product_equals_the_schoolbook_one_with_ragged_columns_and_row_stride() {
        for &(m, k, n, ldb) in &[
            (4, 1, 16, 16),
            (8, 3, 20, 24),
            (64, 32, 256, 256),
            (12, 128, 5, 9),
        ] {
            let a: Vec<f32> = (0..m * k).map(|i| ((i * 7 % 13) as f32 - 6.0) / 8.0).collect();
            let b: Vec<f32> = (0..k * ldb).map(|i| ((i * 5 % 11) as f32 - 5.0) / 4.0).collect();
            let packed = PackedA::new(&a, m, k);
            let mut c = vec![f32::NAN; m * n];
            gemm::<false>(&packed, &b, ldb, n, &mut c, n);
            for r in 0..m {
                for col in 0..n {
                    let want: f64 = (0..k)
                        .map(|kk| f64::from(a[r * k + kk]) * f64::from(b[kk * ldb + col]))
                        .sum();
                    let got = f64::from(c[r * n + col]);
                    assert!(
                        (want - got).abs() <= 1e-4 * want.abs().max(1.0),
                        "{m}x{k}x{n} at ({r}, {col}): {got} vs {want}"
                    );
                }
            }
        }
    }
}
