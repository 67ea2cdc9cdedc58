//! `lcmgen`: reads `.lcm` type definitions, computes their fingerprints exactly as the real `lcm-gen` does,
//! and emits Rust encode/decode for them.
//!
//! For: the build script of `lcm_types` (and anyone who needs LCM types in Rust). The pipeline is
//! [`parse`] (text to structs) → [`model`] (a resolved [`Schema`]) → [`fingerprint`] → [`emit_rust`].
//! Not for: moving bytes (that is `runtime/lcm`), or the codec core the generated code calls (that is
//! `lcm_types::codec`, so generated code and hand-written code share one implementation).

pub mod emit_rust;
pub mod fingerprint;
pub mod model;
pub mod parse;
pub mod reference;

use std::path::Path;

pub use emit_rust::{RustOptions, generate_rust};
pub use model::{Schema, SourceFile};

/// Why a set of `.lcm` files cannot be turned into code.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    /// Text that is not valid `.lcm`, or a declaration lcm-gen would reject.
    #[error("{path}:{line}:{col}: {message}")]
    Syntax {
        path: String,
        line: usize,
        col: usize,
        message: String,
    },
    /// Valid files whose combination is not: an unknown or duplicate type, a name Rust cannot use.
    #[error("{path}:{line}:{col}: {message}")]
    Semantic {
        path: String,
        line: usize,
        col: usize,
        message: String,
    },
}

/// Reads `.lcm` files from disk. `display` turns a path into the name shown in errors and in generated
/// headers (for example a path relative to the workspace).
pub fn read_files(paths: &[&Path], display: impl Fn(&Path) -> String) -> Result<Vec<SourceFile>, Error> {
    paths
        .iter()
        .map(|p| {
            let path = display(p);
            match std::fs::read_to_string(p) {
                Ok(text) => Ok(SourceFile { path, text }),
                Err(source) => Err(Error::Io { path, source }),
            }
        })
        .collect()
}

/// Parses every file and resolves the result: every struct reference must name a declared type, no type is
/// declared twice, and no struct contains itself except through a variable-length array.
pub fn load(files: Vec<SourceFile>) -> Result<Schema, Error> {
    let mut schema = Schema {
        files,
        structs: Vec::new(),
    };
    for (index, file) in schema.files.iter().enumerate() {
        for s in parse::parse_file(file, index)? {
            if let Some(prior) = schema.get(&s.name) {
                return Err(Error::Semantic {
                    path: file.path.clone(),
                    line: s.pos.line,
                    col: s.pos.col,
                    message: format!(
                        "duplicate type {} (first declared in {})",
                        s.name, schema.files[prior.file].path
                    ),
                });
            }
            schema.structs.push(s);
        }
    }
    for s in &schema.structs {
        for m in &s.members {
            if let model::MemberType::Struct(t) = &m.ty
                && schema.get(t).is_none()
            {
                return Err(semantic(
                    &schema,
                    s,
                    m.pos,
                    format!("unknown type {t} for member '{}'", m.name),
                ));
            }
        }
        if let Some(m) = contains_itself(&schema, s) {
            return Err(semantic(
                &schema,
                s,
                m.pos,
                format!(
                    "{} contains itself through '{}' without a variable-length array",
                    s.name, m.name
                ),
            ));
        }
    }
    Ok(schema)
}

fn semantic(schema: &Schema, s: &model::Struct, pos: model::Pos, message: String) -> Error {
    Error::Semantic {
        path: schema.files[s.file].path.clone(),
        line: pos.line,
        col: pos.col,
        message,
    }
}

/// The first member of `root` through which `root` reaches itself by fixed-size containment only.
fn contains_itself<'a>(schema: &'a Schema, root: &'a model::Struct) -> Option<&'a model::Member> {
    fn fixed_children(s: &model::Struct) -> impl Iterator<Item = (&model::Member, &model::TypeName)> {
        s.members.iter().filter_map(|m| match &m.ty {
            model::MemberType::Struct(t) if m.dims.iter().all(|d| matches!(d, model::Dim::Const { .. })) => {
                Some((m, t))
            }
            _ => None,
        })
    }
    for (member, first) in fixed_children(root) {
        let mut seen = vec![first];
        let mut stack = vec![first];
        while let Some(t) = stack.pop() {
            if t == &root.name {
                return Some(member);
            }
            if let Some(s) = schema.get(t) {
                for (_, child) in fixed_children(s) {
                    if !seen.contains(&child) {
                        seen.push(child);
                        stack.push(child);
                    }
                }
            }
        }
    }
    None
}
