//! Drives the real `lcm-gen` (the reference implementation) so tests can compare against it.
//!
//! For: tests here and in `lcm_types` that check our fingerprints against lcm-gen's own output. Not for:
//! builds (the build never needs lcm-gen or Python).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The reference tools: `lcm-gen` and a Python that can import what it generates.
#[derive(Debug, Clone)]
pub struct Tools {
    pub lcm_gen: PathBuf,
    pub python: PathBuf,
}

impl Tools {
    /// `$LCM_GEN` / `$LCM_PYTHON`, else `.venv/bin/lcm-gen` and `.venv/bin/python` under `workspace_root`.
    /// Fails with a message saying how to get them.
    pub fn find(workspace_root: &Path) -> Result<Tools, String> {
        let pick = |var: &str, default: &str| {
            std::env::var_os(var)
                .map(PathBuf::from)
                .unwrap_or_else(|| workspace_root.join(".venv/bin").join(default))
        };
        let tools = Tools {
            lcm_gen: pick("LCM_GEN", "lcm-gen"),
            python: pick("LCM_PYTHON", "python"),
        };
        for (what, path) in [("lcm-gen", &tools.lcm_gen), ("python", &tools.python)] {
            if !path.is_file() {
                return Err(format!(
                    "the reference {what} is missing at {} (set LCM_GEN / LCM_PYTHON, or run tools/bootstrap.sh to \
                     create .venv with pip package lcm==1.5.3)",
                    path.display()
                ));
            }
        }
        Ok(tools)
    }

    /// Runs `lcm-gen --python` on each file (one run per file, so a file without a `package` directive is not
    /// given the previous file's package) into `out_dir`.
    pub fn generate_python(&self, files: &[PathBuf], out_dir: &Path) -> Result<(), String> {
        for f in files {
            let output = Command::new(&self.lcm_gen)
                .arg("--python")
                .arg("--ppath")
                .arg(out_dir)
                .arg(f)
                .output()
                .map_err(|e| format!("cannot run {}: {e}", self.lcm_gen.display()))?;
            if !output.status.success() {
                return Err(format!(
                    "lcm-gen failed on {}: {}{}",
                    f.display(),
                    String::from_utf8_lossy(&output.stdout),
                    String::from_utf8_lossy(&output.stderr)
                ));
            }
        }
        Ok(())
    }

    /// For each full type name, lcm-gen's base hash (read from the generated source) and the fingerprint the
    /// generated Python computes (`_get_hash_recursive([])`).
    pub fn python_hashes(
        &self,
        py_dir: &Path,
        names: &[String],
    ) -> Result<BTreeMap<String, (u64, u64)>, String> {
        const SCRIPT: &str = "import importlib, sys\n\
            for full in sys.argv[1:]:\n\
            \x20   pkg, _, name = full.rpartition('.')\n\
            \x20   mod = importlib.import_module((pkg + '.' if pkg else '') + name)\n\
            \x20   print(full, '%016x' % getattr(mod, name)._get_hash_recursive([]))\n";
        let output = Command::new(&self.python)
            .arg("-c")
            .arg(SCRIPT)
            .args(names)
            .env("PYTHONPATH", py_dir)
            .output()
            .map_err(|e| format!("cannot run {}: {e}", self.python.display()))?;
        if !output.status.success() {
            return Err(format!(
                "python failed: {}",
                String::from_utf8_lossy(&output.stderr)
            ));
        }
        let mut out = BTreeMap::new();
        for line in String::from_utf8_lossy(&output.stdout).lines() {
            let (full, hex) = line
                .split_once(' ')
                .ok_or_else(|| format!("odd python output line {line:?}"))?;
            let fp = u64::from_str_radix(hex, 16).map_err(|e| format!("bad hash {hex:?}: {e}"))?;
            let file = py_dir.join(format!("{}.py", full.replace('.', "/")));
            let text = std::fs::read_to_string(&file).map_err(|e| format!("{}: {e}", file.display()))?;
            let base = text
                .split("tmphash = (0x")
                .nth(1)
                .and_then(|rest| rest.split(|c: char| !c.is_ascii_hexdigit()).next())
                .and_then(|hex| u64::from_str_radix(hex, 16).ok())
                .ok_or_else(|| format!("no base hash in {}", file.display()))?;
            out.insert(full.to_owned(), (base, fp));
        }
        Ok(out)
    }
}
