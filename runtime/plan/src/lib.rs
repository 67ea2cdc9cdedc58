//! Placeholder; its owner fills it in this session.
