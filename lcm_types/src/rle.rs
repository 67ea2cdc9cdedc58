//! The run-length instance masks of `detections_t` (`lookaround.mask_rle_t`).
//!
//! A mask over a `width` x `height` window is read row-major; its runs alternate outside/inside, starting
//! with outside (a first run of 0 when the first pixel is inside), and sum to `width * height`.

use crate::lookaround::MaskRle;

/// Why runs do not describe a mask of the expected size.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RleError {
    #[error("mask window {width}x{height} is negative or too large")]
    Window { width: i32, height: i32 },
    #[error("run {index} has negative length {value}")]
    NegativeRun { index: usize, value: i32 },
    #[error("runs cover {covered} pixels, the window has {expected}")]
    Coverage { covered: u64, expected: u64 },
    #[error("output holds {len} pixels, the window has {expected}")]
    Output { len: usize, expected: usize },
    #[error("mask has {len} pixels, a {width}x{height} window has {expected}")]
    Input {
        len: usize,
        width: i32,
        height: i32,
        expected: u64,
    },
}

fn window_pixels(width: i32, height: i32) -> Result<usize, RleError> {
    let w = usize::try_from(width).map_err(|_| RleError::Window { width, height })?;
    let h = usize::try_from(height).map_err(|_| RleError::Window { width, height })?;
    w.checked_mul(h).ok_or(RleError::Window { width, height })
}

/// Runs of `mask` (row-major, `true` = inside). Runs longer than `i32::MAX` are split with empty runs.
pub fn encode(mask: &[bool]) -> Vec<i32> {
    let mut runs = Vec::new();
    let mut inside = false;
    let mut run: i32 = 0;
    for &px in mask {
        if px != inside {
            runs.push(run);
            run = 0;
            inside = px;
        }
        if run == i32::MAX {
            runs.push(run);
            runs.push(0);
            run = 0;
        }
        run += 1;
    }
    runs.push(run);
    runs
}

/// Writes the mask `runs` describe into `out`, which must hold exactly the `expected` pixels the runs cover.
pub fn decode_into(runs: &[i32], out: &mut [bool]) -> Result<(), RleError> {
    let mut covered: u64 = 0;
    for (index, &value) in runs.iter().enumerate() {
        let len = u64::try_from(value).map_err(|_| RleError::NegativeRun { index, value })?;
        covered = covered.saturating_add(len);
    }
    let expected = out.len() as u64;
    if covered != expected {
        return Err(RleError::Coverage { covered, expected });
    }
    let mut at = 0;
    for (index, &value) in runs.iter().enumerate() {
        let len = usize::try_from(value).map_err(|_| RleError::NegativeRun { index, value })?;
        out[at..at + len].fill(index % 2 == 1);
        at += len;
    }
    Ok(())
}

impl MaskRle {
    /// The mask of a `width` x `height` window at (`x0_px`, `y0_px`); `mask` is row-major, `true` = inside.
    pub fn from_mask(
        x0_px: i32,
        y0_px: i32,
        width: i32,
        height: i32,
        mask: &[bool],
    ) -> Result<MaskRle, RleError> {
        let expected = window_pixels(width, height)?;
        if mask.len() != expected {
            return Err(RleError::Input {
                len: mask.len(),
                width,
                height,
                expected: expected as u64,
            });
        }
        let runs = encode(mask);
        let num_runs = i32::try_from(runs.len()).map_err(|_| RleError::Window { width, height })?;
        Ok(MaskRle {
            x0_px,
            y0_px,
            width,
            height,
            num_runs,
            runs,
        })
    }

    /// Pixels of the window.
    pub fn pixels(&self) -> Result<usize, RleError> {
        window_pixels(self.width, self.height)
    }

    /// Writes the window's pixels into `out` (row-major, length `width * height`), checking every bound.
    pub fn decode_into(&self, out: &mut [bool]) -> Result<(), RleError> {
        let expected = self.pixels()?;
        if out.len() != expected {
            return Err(RleError::Output {
                len: out.len(),
                expected,
            });
        }
        decode_into(&self.runs, out)
    }

    /// Pixels inside the mask.
    pub fn area(&self) -> u64 {
        self.runs
            .iter()
            .skip(1)
            .step_by(2)
            .map(|&r| u64::try_from(r).unwrap_or(0))
            .sum()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests fail loudly on purpose

    use super::*;
    use proptest::prelude::*;

    #[test]
    fn runs_start_outside() {
        assert_eq!(encode(&[true, true, false]), [0, 2, 1]);
        assert_eq!(encode(&[false, false]), [2]);
        assert_eq!(encode(&[]), [0]);
        let m = MaskRle::from_mask(3, 4, 2, 2, &[false, true, true, true]).unwrap();
        assert_eq!((m.runs.as_slice(), m.num_runs, m.area()), (&[1, 3][..], 2, 3));
    }

    #[test]
    fn bad_runs_are_errors() {
        let mut out = [false; 4];
        assert_eq!(
            decode_into(&[1, 2], &mut out),
            Err(RleError::Coverage {
                covered: 3,
                expected: 4
            })
        );
        assert_eq!(
            decode_into(&[5, -1], &mut out),
            Err(RleError::NegativeRun { index: 1, value: -1 })
        );
        assert_eq!(
            decode_into(&[i32::MAX, i32::MAX, i32::MAX], &mut out).unwrap_err(),
            RleError::Coverage {
                covered: 3 * i32::MAX as u64,
                expected: 4
            }
        );
        let m = MaskRle {
            width: -2,
            height: 2,
            ..MaskRle::default()
        };
        assert!(m.decode_into(&mut out).is_err());
        let m = MaskRle {
            width: 3,
            height: 2,
            num_runs: 1,
            runs: vec![6],
            ..MaskRle::default()
        };
        assert_eq!(
            m.decode_into(&mut out),
            Err(RleError::Output { len: 4, expected: 6 })
        );
        assert!(MaskRle::from_mask(0, 0, 3, 3, &[true; 4]).is_err());
    }

    proptest! {
        #[test]
        fn round_trip(mask in proptest::collection::vec(any::<bool>(), 0..400)) {
            let runs = encode(&mask);
            prop_assert!(runs.iter().skip(1).all(|&r| r > 0), "no empty runs but the first");
            let mut out = vec![!mask.first().copied().unwrap_or(false); mask.len()];
            decode_into(&runs, &mut out).unwrap();
            prop_assert_eq!(out, mask);
        }

        #[test]
        fn random_runs_never_panic(runs in proptest::collection::vec(any::<i32>(), 0..8), len in 0usize..64) {
            let mut out = vec![false; len];
            let _ = decode_into(&runs, &mut out);
        }
    }
}
