//! What a decision earns: one reward signal of the map ([`Rewards`]) per exploration policy of the paper.

use lookaround_map::{Rewards, ScoreKind};

/// The reward a decision earns: the map's reward signal of one exploration policy of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum RewardKind {
    /// Look Around: increase of the total disagreement, entropy of the mean softmax (the paper's Eq. 1).
    LookaroundEntropy,
    /// Look Around with the mean cosine distance between an object's logit vectors.
    LookaroundCosine,
    /// Look Around with the mean Euclidean distance between an object's score vectors.
    LookaroundEuclidean,
    /// Look Around with the count of distinct classes an object was given (adapted from Semantic Curiosity).
    LookaroundCount,
    /// SEAL: new voxels in objects whose largest mean class score is above the confidence threshold.
    Seal,
    /// Semantic Curiosity: new top-down cells onto which more than one class was projected.
    Curiosity,
    /// Informative Trajectories: KL(detection ‖ the object's mean) plus a bonus for objects torn between
    /// two classes.
    Informative,
    /// Coverage (NeuralSLAM's global policy): newly explored area, m².
    Coverage,
}

impl RewardKind {
    /// Every reward, in the order of the hello's list.
    pub const ALL: [Self; 8] = [
        Self::LookaroundEntropy,
        Self::LookaroundCosine,
        Self::LookaroundEuclidean,
        Self::LookaroundCount,
        Self::Seal,
        Self::Curiosity,
        Self::Informative,
        Self::Coverage,
    ];

    /// The name on the command line and in the hello.
    pub fn name(self) -> &'static str {
        match self {
            Self::LookaroundEntropy => "lookaround-entropy",
            Self::LookaroundCosine => "lookaround-cosine",
            Self::LookaroundEuclidean => "lookaround-euclidean",
            Self::LookaroundCount => "lookaround-count",
            Self::Seal => "seal",
            Self::Curiosity => "curiosity",
            Self::Informative => "informative",
            Self::Coverage => "coverage",
        }
    }

    /// The disagreement score the map must compute (it sets H as well as the Look Around reward); the
    /// configured one for the other rewards.
    pub fn score_kind(self) -> Option<ScoreKind> {
        match self {
            Self::LookaroundEntropy => Some(ScoreKind::Entropy),
            Self::LookaroundCosine => Some(ScoreKind::Cosine),
            Self::LookaroundEuclidean => Some(ScoreKind::Euclidean),
            Self::LookaroundCount => Some(ScoreKind::Count),
            _ => None,
        }
    }

    /// This reward out of every signal the map computed over a decision.
    pub fn of(self, r: &Rewards) -> f64 {
        match self {
            Self::LookaroundEntropy
            | Self::LookaroundCosine
            | Self::LookaroundEuclidean
            | Self::LookaroundCount => r.look_around,
            Self::Seal => r.seal,
            Self::Curiosity => r.semantic_curiosity,
            Self::Informative => r.informative_trajectories,
            Self::Coverage => r.coverage_m2,
        }
    }
}
