//! Generates the Rust for `lcm/*.lcm` (and, for this crate's tests, `tools/lcmgen/tests/fixtures/*.lcm`)
//! into `OUT_DIR` with `lcmgen`.

use std::path::{Path, PathBuf};

fn lcm_files(dir: &Path) -> Result<Vec<PathBuf>, String> {
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut files = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| format!("{}: {e}", dir.display()))?.path();
        if path.extension().is_some_and(|e| e == "lcm") {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

fn generate(dir: &Path, root: &Path, registry: &str, codec_path: &str, out: &Path) -> Result<(), String> {
    println!("cargo::rerun-if-changed={}", dir.display());
    let files = lcm_files(dir)?;
    for f in &files {
        println!("cargo::rerun-if-changed={}", f.display());
    }
    let refs: Vec<&Path> = files.iter().map(PathBuf::as_path).collect();
    let display = |p: &Path| p.strip_prefix(root).unwrap_or(p).display().to_string();
    let schema = lcmgen::load(lcmgen::read_files(&refs, display).map_err(|e| e.to_string())?)
        .map_err(|e| e.to_string())?;
    let opts = lcmgen::RustOptions {
        codec_path: codec_path.into(),
        registry: Some(registry.into()),
    };
    let code = lcmgen::generate_rust(&schema, &opts).map_err(|e| e.to_string())?;
    std::fs::write(out, code).map_err(|e| format!("{}: {e}", out.display()))
}

fn run() -> Result<(), String> {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").map_err(|e| e.to_string())?);
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").map_err(|e| e.to_string())?);
    let root = manifest
        .parent()
        .ok_or("lcm_types has no parent directory")?
        .to_path_buf();
    generate(
        &manifest.join("lcm"),
        &root,
        "REGISTRY",
        "crate::codec",
        &out_dir.join("lookaround.rs"),
    )?;
    let fixtures = root.join("tools/lcmgen/tests/fixtures");
    generate(
        &fixtures,
        &root,
        "FIXTURE_REGISTRY",
        "lcm_types::codec",
        &out_dir.join("fixtures.rs"),
    )
}

fn main() {
    if let Err(e) = run() {
        eprintln!("lcm_types build: {e}");
        std::process::exit(1);
    }
}
