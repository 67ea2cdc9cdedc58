//! Fingerprints and byte encodings against the real lcm-gen: the reference Python types are generated inside
//! the test with `.venv/bin/lcm-gen` (or `$LCM_GEN`) and run with `.venv/bin/python` (or `$LCM_PYTHON`).

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use lcmgen::reference::Tools;

fn lcm_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "lcm"))
        .collect();
    files.sort();
    files
}

fn tools() -> Tools {
    Tools::find(&common::workspace_root()).unwrap_or_else(|e| panic!("{e}"))
}

/// Generates the reference Python for our types and the fixtures into a fresh directory.
fn reference_python(tools: &Tools) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let root = common::workspace_root();
    let mut files = lcm_files(&root.join("lcm_types/lcm"));
    files.extend(lcm_files(&root.join("tools/lcmgen/tests/fixtures")));
    tools.generate_python(&files, dir.path()).unwrap();
    dir
}

#[test]
fn fingerprints_equal_lcm_gen() {
    let tools = tools();
    let py = reference_python(&tools);
    let names: Vec<String> = lcm_types::registry().iter().map(|t| t.name.to_owned()).collect();
    assert_eq!(names.len(), 15, "every lookaround type is registered: {names:?}");
    let reference = tools.python_hashes(py.path(), &names).unwrap();
    for info in lcm_types::registry() {
        assert_eq!(
            Some(info.fingerprint),
            reference.get(info.name).map(|h| h.1),
            "{}",
            info.name
        );
        assert_eq!(lcm_types::fingerprint_of(info.name), Some(info.fingerprint));
        assert_eq!(
            lcm_types::type_of_fingerprint(info.fingerprint).map(|t| t.name),
            Some(info.name)
        );
        assert!(info.lcm_source.contains(info.name.rsplit('.').next().unwrap()));
        assert!(info.lcm_file.starts_with("lcm_types/lcm/"), "{}", info.lcm_file);
    }
    let fixtures: Vec<String> = common::fixture_types::FIXTURE_REGISTRY
        .iter()
        .map(|t| t.name.to_owned())
        .collect();
    let reference = tools.python_hashes(py.path(), &fixtures).unwrap();
    for info in common::fixture_types::FIXTURE_REGISTRY {
        assert_eq!(
            Some(info.fingerprint),
            reference.get(info.name).map(|h| h.1),
            "{}",
            info.name
        );
    }
    assert_eq!(lcm_types::fingerprint_of("lookaround.nope_t"), None);
}

#[test]
fn encodings_equal_lcm_gen_python() {
    let tools = tools();
    let py = reference_python(&tools);
    let cases_dir = tempfile::tempdir().unwrap();
    let cases: Vec<common::Case> = common::lookaround_cases()
        .into_iter()
        .chain(common::fixture_cases())
        .collect();
    for (i, c) in cases.iter().enumerate() {
        let stem = cases_dir.path().join(format!("{i:03}"));
        std::fs::write(stem.with_extension("type"), c.type_name).unwrap();
        std::fs::write(stem.with_extension("bin"), &c.bytes).unwrap();
        if let Some(json) = &c.json {
            std::fs::write(stem.with_extension("json"), json.to_string()).unwrap();
        }
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_encodings.py");
    let output = Command::new(&tools.python)
        .arg(&script)
        .arg(cases_dir.path())
        .env("PYTHONPATH", py.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(
        stdout.contains(&format!("checked {} examples, 0 mismatches", cases.len())),
        "{stdout}"
    );

    // What Python built decodes in Rust to the same message.
    for (i, c) in cases.iter().enumerate() {
        let built = cases_dir.path().join(format!("{i:03}.py.bin"));
        if c.json.is_some() {
            let bytes = std::fs::read(&built).unwrap();
            assert_eq!((c.reencode)(&bytes).unwrap(), c.bytes, "case {i} {}", c.type_name);
        }
    }
}

#[test]
fn rle_masks_decode_in_python_with_the_documented_one_liner() {
    use lcm_types::Message;
    use lcm_types::lookaround::MaskRle;
    let tools = tools();
    let py = reference_python(&tools);
    let dir = tempfile::tempdir().unwrap();
    // A ring with a hole, first pixel inside, and an all-outside mask.
    let (w, h) = (13, 7);
    let ring: Vec<bool> = (0..w * h)
        .map(|p| {
            let (x, y) = (p % w - 6, p / w - 3);
            x * x + y * y <= 16 && x * x + y * y > 2 || p == 0
        })
        .collect();
    for (name, mask) in [("ring", ring), ("empty", vec![false; 12])] {
        let rle = MaskRle::from_mask(
            5,
            9,
            if name == "ring" { w } else { 4 },
            if name == "ring" { h } else { 3 },
            &mask,
        )
        .unwrap();
        let mut back = vec![false; mask.len()];
        rle.decode_into(&mut back).unwrap();
        assert_eq!(back, mask);
        std::fs::write(dir.path().join(format!("{name}.bin")), rle.encode_to_vec()).unwrap();
        let bits: Vec<u8> = mask.iter().map(|&b| u8::from(b)).collect();
        std::fs::write(dir.path().join(format!("{name}.mask")), bits).unwrap();
    }
    let script = "import sys, pathlib, numpy\n\
        from lookaround import mask_rle_t\n\
        for name in ('ring', 'empty'):\n\
        \x20   d = pathlib.Path(sys.argv[1])\n\
        \x20   m = mask_rle_t.decode((d / (name + '.bin')).read_bytes())\n\
        \x20   runs = m.runs\n\
        \x20   got = numpy.repeat(numpy.arange(len(runs)) % 2, runs).astype(bool).reshape(m.height, m.width)\n\
        \x20   want = numpy.frombuffer((d / (name + '.mask')).read_bytes(), dtype=numpy.uint8).astype(bool)\n\
        \x20   assert (got.ravel() == want).all(), name\n\
        print('ok')\n";
    let output = Command::new(&tools.python)
        .arg("-c")
        .arg(script)
        .arg(dir.path())
        .env("PYTHONPATH", py.path())
        .output()
        .unwrap();
    assert_eq!(
        String::from_utf8_lossy(&output.stdout).trim(),
        "ok",
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}
