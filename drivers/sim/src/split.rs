//! The train / validation / test ranges of scene seeds.
//!
//! A leaf: it knows nothing of how a scene is generated, and its one error is its own, so the
//! crate's [`crate::SimError`] can wrap it without a circle.

use serde::{Deserialize, Serialize};

/// Disjoint scene-seed ranges for training, validation and testing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SceneSplit {
    /// Seeds `0 .. 1_000_000`.
    Train,
    /// Seeds `1_000_000 .. 1_100_000`.
    Val,
    /// Seeds `1_100_000 .. 1_200_000`.
    Test,
}

/// A split index past the split's end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("scene split {split:?} has {len} seeds; index {index} is past its end")]
pub struct SeedOutOfSplit {
    /// The split.
    pub split: SceneSplit,
    /// The index asked for.
    pub index: u64,
    /// Number of seeds in the split.
    pub len: u64,
}

impl SceneSplit {
    /// The half-open seed range of the split.
    #[must_use]
    pub fn range(self) -> std::ops::Range<u64> {
        match self {
            Self::Train => 0..1_000_000,
            Self::Val => 1_000_000..1_100_000,
            Self::Test => 1_100_000..1_200_000,
        }
    }

    /// The `index`-th scene seed of the split.
    ///
    /// # Errors
    /// [`SeedOutOfSplit`] when the split has fewer seeds than `index + 1`.
    pub fn seed(self, index: u64) -> Result<u64, SeedOutOfSplit> {
        let r = self.range();
        let seed = r.start.checked_add(index).filter(|s| *s < r.end);
        seed.ok_or(SeedOutOfSplit {
            split: self,
            index,
            len: r.end - r.start,
        })
    }

    /// Which split a seed belongs to, if any.
    #[must_use]
    pub fn of(seed: u64) -> Option<Self> {
        [Self::Train, Self::Val, Self::Test]
            .into_iter()
            .find(|s| s.range().contains(&seed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_are_disjoint() {
        let t = SceneSplit::Train.range();
        let v = SceneSplit::Val.range();
        let e = SceneSplit::Test.range();
        assert!(t.end <= v.start && v.end <= e.start);
        assert_eq!(
            SceneSplit::of(SceneSplit::Val.seed(3).expect("in range")),
            Some(SceneSplit::Val)
        );
        assert!(SceneSplit::Test.seed(100_000).is_err());
    }
}
