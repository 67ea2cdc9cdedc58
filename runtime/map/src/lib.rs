//! `lookaround_map`: the semantic voxel map of Look Around (paper Sec. 3.1), the object instances built from
//! it, their disagreement scores, the top-down maps H and M the policy reads, and the reward signals of every
//! exploration policy of the paper.
//!
//! For: plain data in (a z16 depth image, pinhole intrinsics, `world_from_camera`, detections with score,
//! class-score vector and mask), plain data out ([`TopDownMaps`], [`ObjectSummary`], [`Rewards`], [`Snapshot`]);
//! and the projection of Disagreement Reconciliation ([`VoxelIndex`]: object voxels + a frame → which object
//! each pixel shows, [`Projection`]).
//! Not for: transport, LCM, threads, the policy or the planner; the daemon converts messages into [`Frame`].
//!
//! Memory: everything is allocated in [`SemanticMap::new`] within `budget_bytes` and never grows. One voxel costs
//! [`VOXEL_BYTES`] = 25 B, one 8×8×8 block [`BLOCK_BYTES`] (512 voxels + header and index entry); one object
//! record [`object_bytes`]`(C, S)` = 80 + 8·C + (4·C + 8)·S bytes (712 B for C = 7 classes and S = 16 samples:
//! each sample is a vector and its detection id), plus 4 B of per-object scratch. When the block pool is full the
//! blocks farthest from the robot are evicted first, then the least recently seen, and the count is kept.
//!
//! Thread safety: single writer. Every mutating call takes `&mut self`; the type is `Send` and `Sync`, so readers
//! may share `&SemanticMap` only while no one writes (put it behind a `Mutex`/`RwLock` to share across threads).

mod bytes;
mod config;
mod error;
pub mod figure;
mod input;
mod lift;
mod map;
mod objects;
mod reconcile;
mod snapshot;
mod topdown;
mod voxels;

pub use config::{ExploredConfig, MapConfig, RewardConfig, ScoreKind, TopDownConfig};
pub use error::MapError;
pub use input::{
    DepthImage, Detection, DetectionDrops, DropReason, Frame, MAX_TRANSLATION_M, MaskView, PinholeIntrinsics,
};
pub use map::{CELL_FREE, CELL_OCCUPIED, CELL_UNKNOWN, ExploredView};
pub use map::{
    FrameStats, MAX_IMAGE_WIDTH, MapStats, ObjectDetail, ObjectSummary, PointDetection, RewardMark, Rewards,
    SemanticMap, TopDownMaps, score_max, score_of,
};
pub use objects::{Scores, cosine_distance, entropy, euclidean_distance, object_bytes};
pub use reconcile::{INDEX_BLOCK_BYTES, ObjectInView, Projection, VoxelIndex};
pub use snapshot::{Snapshot, class_names, write_npy_f32, write_npy_u16};
pub use topdown::{COLUMN_ENTRY_BYTES, COLUMN_FIXED_BYTES};
pub use voxels::{BLOCK_BYTES, BLOCK_VOXELS, NEIGHBOURS, VOXEL_BYTES};
