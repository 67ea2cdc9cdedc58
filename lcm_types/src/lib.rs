//! The lookaround LCM message types and the codec core they are encoded with.
//!
//! For: every message that crosses a process boundary, with encodings and fingerprints equal to what the
//! real `lcm-gen` produces from the same `.lcm` files. Not for: transport (see `runtime/lcm`).

pub mod codec;

pub use codec::{DecodeError, Message};
