//! The fixture types of `tools/lcmgen/tests/fixtures/` compiled with the emitter, so every language feature
//! the generator accepts is exercised by generated code.

include!(concat!(env!("OUT_DIR"), "/fixtures.rs"));
