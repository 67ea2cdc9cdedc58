//! The daemon's wiring: what joins the ports to the semantic map, the policy and the planner.
//!
//! For: the `lookaround run` process — pairing frames with their detections and poses ([`sync`]),
//! bounded stages, status. Not for: algorithms (they live in `lookaround_map`, `lookaround_plan` and take
//! plain data) or wire formats (`lcm_types`, `lookaround_lcm`).

pub mod ingest;
pub mod pose;
pub mod sync;
