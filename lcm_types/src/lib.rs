//! The lookaround LCM message types and the codec core they are encoded with.
//!
//! For: every message that crosses a process boundary, with encodings and fingerprints equal to what the
//! real `lcm-gen` produces from the same `.lcm` files (`lcm/*.lcm`, generated into Rust at build time by
//! `tools/lcmgen`), a registry of those types for tools (`lookaround types`, `spy --json`, MCAP schemas), and
//! the run-length mask helpers of `detections_t`. Not for: transport (see `runtime/lcm`).
//!
//! ```
//! use lcm_types::{Message, lookaround::Goal};
//! let goal = Goal { x_m: 1.5, y_m: -2.0, policy_name: "random".into(), ..Goal::default() };
//! let bytes = goal.encode_to_vec();
//! assert_eq!(Goal::decode(&bytes), Ok(goal));
//! ```

pub mod codec;
pub mod examples;
pub mod rle;

pub use codec::{DecodeError, EncodeError, Message, TypeInfo};

include!(concat!(env!("OUT_DIR"), "/lookaround.rs"));

/// Every lookaround type: full name, fingerprint, `.lcm` source, and a decoder to JSON.
pub fn registry() -> &'static [TypeInfo] {
    REGISTRY
}

/// The fingerprint of the type with full name `name` (`lookaround.goal_t`), if it is ours.
pub fn fingerprint_of(name: &str) -> Option<u64> {
    REGISTRY.iter().find(|t| t.name == name).map(|t| t.fingerprint)
}

/// The type whose messages start with `fingerprint`, if it is ours (what a spy uses to recognise a message).
pub fn type_of_fingerprint(fingerprint: u64) -> Option<&'static TypeInfo> {
    REGISTRY.iter().find(|t| t.fingerprint == fingerprint)
}
