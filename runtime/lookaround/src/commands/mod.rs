//! One file per subcommand, each a shim: it parses its arguments, reads the configuration file and calls
//! a library. Files are named for what the subcommand does, not after the crates they call.

pub mod demo;
pub mod mapping;
pub mod queue_files;
pub mod reconcile;
pub mod replay;
pub mod run;
pub mod serve_gym;
pub mod simulate;
pub mod spying;
pub mod types;
