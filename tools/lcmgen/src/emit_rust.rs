//! The Rust emitter: one struct per LCM type, implementing the codec traits of `lcm_types::codec`.
//!
//! Mapping: `int8_t`..`int64_t` → `i8`..`i64`, `float` → `f32`, `double` → `f64`, `string` → `String`,
//! `boolean` → `bool`, `byte` → `u8`; a fixed dimension is `[T; N]`, a variable one `Vec<T>` (outermost
//! dimension first). Each package becomes a module (`a.b` → `a_b`); a type `foo_bar_t` becomes `FooBar` (the
//! `_t` suffix dropped, camel case); members keep their names (Rust keywords as raw identifiers); `const`s
//! become associated consts.
//!
//! Length members: `encode` writes, for each length member, the *effective* length — the member's value,
//! clamped at zero and at the length of every collection it sizes — and exactly that many elements of each.
//! A consistent message is written as is; an inconsistent one is still a well-formed message (never the
//! member's count followed by too few elements), and `validate()` reports the inconsistency so a publisher
//! can refuse to send it. The Python `lcm-gen` output truncates the same way (`x[:self.n]`).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::Error;
use crate::fingerprint;
use crate::model::{ConstValue, Dim, Member, MemberType, Primitive, Schema, Struct, TypeName};

/// What the emitted code refers to.
#[derive(Debug, Clone)]
pub struct RustOptions {
    /// Path of the codec module the generated code uses (`Field`, `Reader`, `Message`, `TypeInfo`, ...):
    /// `crate::codec` inside `lcm_types`, `lcm_types::codec` elsewhere.
    pub codec_path: String,
    /// If set, also emit `pub static <name>: &[TypeInfo]` listing every type with its source text.
    pub registry: Option<String>,
}

impl Default for RustOptions {
    fn default() -> Self {
        RustOptions {
            codec_path: "lcm_types::codec".into(),
            registry: None,
        }
    }
}

const RUST_KEYWORDS: &[&str] = &[
    "as", "async", "await", "break", "const", "continue", "dyn", "else", "enum", "extern", "false", "fn",
    "for", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return",
    "static", "struct", "trait", "true", "type", "unsafe", "use", "where", "while", "abstract", "become",
    "box", "do", "final", "macro", "override", "priv", "typeof", "unsized", "virtual", "yield", "try", "gen",
];
const RUST_RESERVED: &[&str] = &["self", "Self", "super", "crate", "_"];

/// `expr`, the value of integer member `member` of `s`, as an `i64` expression.
fn widen(s: &Struct, member: &str, expr: &str) -> String {
    match s.member(member).map(|m| &m.ty) {
        Some(MemberType::Primitive(Primitive::Int64)) => expr.to_owned(),
        _ => format!("i64::from({expr})"),
    }
}

/// `foo_bar_t` → `FooBar`.
pub fn rust_type_name(lcm_name: &str) -> String {
    let base = lcm_name
        .strip_suffix("_t")
        .filter(|b| !b.is_empty())
        .unwrap_or(lcm_name);
    base.split('_')
        .filter(|part| !part.is_empty())
        .map(|part| {
            let mut chars = part.chars();
            chars
                .next()
                .map(|c| c.to_ascii_uppercase().to_string() + chars.as_str())
                .unwrap_or_default()
        })
        .collect()
}

/// `a.b` → `a_b`; the empty package has no module.
pub fn rust_module_name(package: &str) -> String {
    package.replace('.', "_")
}

fn field_ident(name: &str) -> String {
    if RUST_KEYWORDS.contains(&name) {
        format!("r#{name}")
    } else {
        name.to_owned()
    }
}

fn primitive_rust(p: Primitive) -> &'static str {
    match p {
        Primitive::Int8 => "i8",
        Primitive::Int16 => "i16",
        Primitive::Int32 => "i32",
        Primitive::Int64 => "i64",
        Primitive::Float => "f32",
        Primitive::Double => "f64",
        Primitive::String => "String",
        Primitive::Boolean => "bool",
        Primitive::Byte => "u8",
    }
}

struct Emitter<'a> {
    schema: &'a Schema,
    opts: &'a RustOptions,
    out: String,
}

/// Emits Rust for every struct of `schema`. The output is one file: a module per package, then the registry.
pub fn generate_rust(schema: &Schema, opts: &RustOptions) -> Result<String, Error> {
    check_names(schema)?;
    let mut e = Emitter {
        schema,
        opts,
        out: String::new(),
    };
    e.header();
    let mut packages: BTreeMap<&str, Vec<&Struct>> = BTreeMap::new();
    for s in &schema.structs {
        packages.entry(s.name.package.as_str()).or_default().push(s);
    }
    for (package, structs) in &packages {
        e.module(package, structs)?;
    }
    if let Some(name) = &opts.registry {
        e.registry(name)?;
    }
    Ok(e.out)
}

/// Rejects what would not compile: two types with the same Rust name in one module, reserved member names.
fn check_names(schema: &Schema) -> Result<(), Error> {
    let err = |s: &Struct, pos: crate::model::Pos, message: String| Error::Semantic {
        path: schema.files[s.file].path.clone(),
        line: pos.line,
        col: pos.col,
        message,
    };
    for (i, s) in schema.structs.iter().enumerate() {
        let rust = rust_type_name(&s.name.name);
        if let Some(other) = schema.structs[..i]
            .iter()
            .find(|o| o.name.package == s.name.package && rust_type_name(&o.name.name) == rust)
        {
            return Err(err(
                s,
                s.pos,
                format!("{} and {} both become Rust type {rust}", other.name, s.name),
            ));
        }
        for m in &s.members {
            if RUST_RESERVED.contains(&m.name.as_str()) {
                return Err(err(
                    s,
                    m.pos,
                    format!("member name '{}' cannot be used in Rust", m.name),
                ));
            }
        }
    }
    Ok(())
}

impl Emitter<'_> {
    fn line(&mut self, indent: usize, text: &str) {
        for _ in 0..indent {
            self.out.push_str("    ");
        }
        self.out.push_str(text);
        self.out.push('\n');
    }

    fn doc(&mut self, indent: usize, doc: Option<&str>) {
        if let Some(doc) = doc {
            for l in doc.lines() {
                let text = if l.is_empty() {
                    "///".to_owned()
                } else {
                    format!("/// {l}")
                };
                self.line(indent, &text);
            }
        }
    }

    fn header(&mut self) {
        let files: Vec<&str> = self.schema.files.iter().map(|f| f.path.as_str()).collect();
        self.line(
            0,
            "// Generated by tools/lcmgen: do not edit; change the .lcm files and rebuild.",
        );
        self.line(0, &format!("// Sources: {}", files.join(", ")));
        self.line(0, "");
    }

    /// The Rust path of `t` as seen from a module of `from_package`.
    fn type_path(&self, t: &TypeName, from_package: &str) -> String {
        let name = rust_type_name(&t.name);
        if t.package == from_package {
            name
        } else {
            let up = if from_package.is_empty() { "" } else { "super::" };
            if t.package.is_empty() {
                format!("{up}{name}")
            } else {
                format!("{up}{}::{name}", rust_module_name(&t.package))
            }
        }
    }

    fn leaf_type(&self, m: &Member, package: &str) -> String {
        match &m.ty {
            MemberType::Primitive(p) => primitive_rust(*p).to_owned(),
            MemberType::Struct(t) => self.type_path(t, package),
        }
    }

    fn member_type(&self, m: &Member, package: &str) -> String {
        let mut ty = self.leaf_type(m, package);
        for d in m.dims.iter().rev() {
            ty = match d {
                Dim::Const { size, .. } => format!("[{ty}; {size}]"),
                Dim::Var { .. } => format!("Vec<{ty}>"),
            };
        }
        ty
    }

    fn module(&mut self, package: &str, structs: &[&Struct]) -> Result<(), Error> {
        let codec = self.opts.codec_path.clone();
        let indent = usize::from(!package.is_empty());
        if !package.is_empty() {
            self.line(0, &format!("/// LCM package `{package}`."));
            self.line(0, &format!("pub mod {} {{", rust_module_name(package)));
            self.line(
                1,
                &format!("use {codec}::{{DecodeError, EncodeError, Field, Message, Reader}};"),
            );
            self.line(0, "");
        } else {
            self.line(
                0,
                &format!("use {codec}::{{DecodeError, EncodeError, Field, Message, Reader}};"),
            );
        }
        for s in structs {
            self.structure(indent, s)?;
        }
        if !package.is_empty() {
            self.line(0, "}");
            self.line(0, "");
        }
        Ok(())
    }

    /// Length members of `s`, each with the members whose dimensions it sizes (member, depth).
    fn length_members(s: &Struct) -> Vec<(&Member, Vec<(&Member, usize)>)> {
        s.members
            .iter()
            .filter_map(|len| {
                let uses: Vec<(&Member, usize)> = s
                    .members
                    .iter()
                    .flat_map(|m| {
                        m.dims.iter().enumerate().filter_map(move |(depth, d)| match d {
                            Dim::Var { member } if member == &len.name => Some((m, depth)),
                            _ => None,
                        })
                    })
                    .collect();
                (!uses.is_empty()).then_some((len, uses))
            })
            .collect()
    }

    fn structure(&mut self, ind: usize, s: &Struct) -> Result<(), Error> {
        let package = s.name.package.as_str();
        let name = rust_type_name(&s.name.name);
        let fp = fingerprint::fingerprint(self.schema, &s.name).ok_or_else(|| Error::Semantic {
            path: self.schema.files[s.file].path.clone(),
            line: s.pos.line,
            col: s.pos.col,
            message: format!("{} uses an undeclared type", s.name),
        })?;
        let lengths = Self::length_members(s);

        // The struct.
        self.doc(ind, s.doc.as_deref());
        if s.doc.is_some() {
            self.line(ind, "///");
        }
        self.line(
            ind,
            &format!("/// LCM type `{}`, fingerprint `{fp:#018x}`.", s.name),
        );
        self.line(
            ind,
            "#[allow(non_snake_case, reason = \"member names as written in the .lcm file\")]",
        );
        self.line(ind, "#[derive(Debug, Clone, PartialEq)]");
        self.line(ind, &format!("pub struct {name} {{"));
        for m in &s.members {
            self.doc(ind + 1, m.doc.as_deref());
            let ty = self.member_type(m, package);
            self.line(ind + 1, &format!("pub {}: {ty},", field_ident(&m.name)));
        }
        self.line(ind, "}");
        self.line(ind, "");

        // Consts and effective lengths.
        self.line(ind, "#[allow(non_upper_case_globals, clippy::approx_constant, reason = \"names and values as written in the .lcm file\")]");
        self.line(ind, &format!("impl {name} {{"));
        for c in &s.consts {
            self.doc(ind + 1, c.doc.as_deref());
            let value = match c.value {
                ConstValue::Int(v) => v.to_string(),
                ConstValue::Float(v) => format!("{v:?}"),
            };
            self.line(
                ind + 1,
                &format!("pub const {}: {} = {value};", c.name, primitive_rust(c.ty)),
            );
        }
        for (len, uses) in &lengths {
            let f = field_ident(&len.name);
            self.line(
                ind + 1,
                &format!("/// `{}` as encode writes it: its value, but no more than any collection it sizes holds.", len.name),
            );
            self.line(ind + 1, &format!("fn len_{}(&self) -> usize {{", len.name));
            self.line(
                ind + 2,
                &format!("let mut len = usize::try_from(self.{f}).unwrap_or(0);"),
            );
            for (m, depth) in uses {
                self.line(
                    ind + 2,
                    &format!(
                        "if let Some(held) = self.{}.min_len_at({depth}) {{ len = len.min(held); }}",
                        field_ident(&m.name)
                    ),
                );
            }
            self.line(ind + 2, "len");
            self.line(ind + 1, "}");
        }
        self.line(ind, "}");
        self.line(ind, "");

        // Default.
        self.line(
            ind,
            "#[allow(clippy::derivable_impls, reason = \"generated for every type alike\")]",
        );
        self.line(ind, &format!("impl Default for {name} {{"));
        self.line(ind + 1, "fn default() -> Self {");
        self.line(ind + 2, "Self {");
        for m in &s.members {
            self.line(
                ind + 3,
                &format!("{}: Field::default_value(),", field_ident(&m.name)),
            );
        }
        self.line(ind + 2, "}");
        self.line(ind + 1, "}");
        self.line(ind, "}");
        self.line(ind, "");

        self.field_impl(ind, s, &name, &lengths);
        self.message_impl(ind, s, &name, fp);
        Ok(())
    }

    fn encode_dims(m: &Member) -> String {
        let dims: Vec<String> = m
            .dims
            .iter()
            .map(|d| match d {
                Dim::Const { size, .. } => size.to_string(),
                Dim::Var { member } => format!("len_{member}"),
            })
            .collect();
        format!("&[{}]", dims.join(", "))
    }

    fn field_impl(
        &mut self,
        ind: usize,
        s: &Struct,
        name: &str,
        lengths: &[(&Member, Vec<(&Member, usize)>)],
    ) {
        let package = s.name.package.as_str();
        let codec = self.opts.codec_path.clone();
        let is_length = |m: &Member| lengths.iter().any(|(l, _)| l.name == m.name);
        let lets: Vec<String> = lengths
            .iter()
            .map(|(l, _)| format!("let len_{0} = self.len_{0}();", l.name))
            .collect();

        self.line(ind, &format!("impl Field for {name} {{"));
        let min: Vec<String> = s
            .members
            .iter()
            .map(|m| format!("<{} as Field>::MIN_BYTES", self.member_type(m, package)))
            .collect();
        let min = if min.is_empty() {
            "0".to_owned()
        } else {
            min.join(" + ")
        };
        self.line(ind + 1, &format!("const MIN_BYTES: usize = {min};"));
        self.line(ind + 1, "const IS_STRUCT: bool = true;");
        self.line(ind + 1, "fn default_value() -> Self {");
        self.line(ind + 2, "Self::default()");
        self.line(ind + 1, "}");

        // size
        self.line(ind + 1, "fn size_dims(&self, _dims: &[usize]) -> usize {");
        for l in &lets {
            self.line(ind + 2, l);
        }
        let terms: Vec<String> = s
            .members
            .iter()
            .map(|m| {
                let dims = if is_length(m) {
                    "&[]".to_owned()
                } else {
                    Self::encode_dims(m)
                };
                format!("self.{}.size_dims({dims})", field_ident(&m.name))
            })
            .collect();
        if terms.is_empty() {
            self.line(ind + 2, "0");
        } else {
            self.line(ind + 2, &terms.join("\n            + "));
        }
        self.line(ind + 1, "}");

        // encode
        let out = if s.members.is_empty() { "_out" } else { "out" };
        self.line(
            ind + 1,
            &format!("fn encode_dims(&self, _dims: &[usize], {out}: &mut Vec<u8>) {{"),
        );
        for l in &lets {
            self.line(ind + 2, l);
        }
        for m in &s.members {
            let f = field_ident(&m.name);
            if is_length(m) {
                let ty = self.leaf_type(m, package);
                self.line(
                    ind + 2,
                    &format!(
                        "{ty}::try_from(len_{}).unwrap_or(self.{f}).encode_dims(&[], out);",
                        m.name
                    ),
                );
            } else {
                self.line(
                    ind + 2,
                    &format!("self.{f}.encode_dims({}, out);", Self::encode_dims(m)),
                );
            }
        }
        self.line(ind + 1, "}");

        // decode
        self.line(
            ind + 1,
            "fn decode_dims(r: &mut Reader<'_>, _field: &'static str, _dims: &[i64]) -> Result<Self, DecodeError> {",
        );
        self.line(ind + 2, "r.enter()?;");
        for m in &s.members {
            let dims: Vec<String> = m
                .dims
                .iter()
                .map(|d| match d {
                    Dim::Const { size, .. } => format!("{size}_i64"),
                    Dim::Var { member } => widen(s, member, &format!("m_{member}")),
                })
                .collect();
            self.line(
                ind + 2,
                &format!(
                    "let m_{} = <{} as Field>::decode_dims(r, {:?}, &[{}])?;",
                    m.name,
                    self.member_type(m, package),
                    m.name,
                    dims.join(", ")
                ),
            );
        }
        let fields: Vec<String> = s
            .members
            .iter()
            .map(|m| format!("{}: m_{}", field_ident(&m.name), m.name))
            .collect();
        self.line(ind + 2, "r.leave();");
        self.line(ind + 2, &format!("Ok(Self {{ {} }})", fields.join(", ")));
        self.line(ind + 1, "}");

        // lengths check
        self.line(ind + 1, "fn check_lengths(&self) -> Result<(), EncodeError> {");
        for (l, _) in lengths {
            let declared = widen(s, &l.name, &format!("self.{}", field_ident(&l.name)));
            self.line(
                ind + 2,
                &format!(
                    "if i64::try_from(self.len_{}()).ok() != Some({declared}) {{",
                    l.name
                ),
            );
            self.line(
                ind + 3,
                &format!(
                    "return Err(EncodeError::Length {{ type_name: {:?}, field: {:?}, declared: {declared}, held: self.len_{}() }});",
                    s.name.to_string(),
                    l.name,
                    l.name
                ),
            );
            self.line(ind + 2, "}");
        }
        for m in s.members.iter().filter(|m| matches!(m.ty, MemberType::Struct(_))) {
            self.line(
                ind + 2,
                &format!("self.{}.check_lengths()?;", field_ident(&m.name)),
            );
        }
        self.line(ind + 2, "Ok(())");
        self.line(ind + 1, "}");

        // json
        let style = if s.members.is_empty() { "_style" } else { "style" };
        self.line(
            ind + 1,
            &format!("fn to_json_with(&self, {style}: &{codec}::JsonStyle) -> serde_json::Value {{"),
        );
        let map_mut = if s.members.is_empty() { "" } else { "mut " };
        self.line(ind + 2, &format!("let {map_mut}map = serde_json::Map::new();"));
        for m in &s.members {
            self.line(
                ind + 2,
                &format!(
                    "map.insert({:?}.to_owned(), self.{}.to_json_with(style));",
                    m.name,
                    field_ident(&m.name)
                ),
            );
        }
        self.line(ind + 2, "serde_json::Value::Object(map)");
        self.line(ind + 1, "}");
        self.line(ind, "}");
        self.line(ind, "");
    }

    fn message_impl(&mut self, ind: usize, s: &Struct, name: &str, fp: u64) {
        self.line(ind, &format!("impl Message for {name} {{"));
        self.line(
            ind + 1,
            &format!("const TYPE_NAME: &'static str = {:?};", s.name.to_string()),
        );
        self.line(ind + 1, &format!("const FINGERPRINT: u64 = {fp:#018x};"));
        self.line(ind + 1, "fn encoded_size(&self) -> usize {");
        self.line(ind + 2, "8 + self.size_dims(&[])");
        self.line(ind + 1, "}");
        self.line(ind + 1, "fn encode(&self, out: &mut Vec<u8>) {");
        self.line(
            ind + 2,
            "out.extend_from_slice(&<Self as Message>::FINGERPRINT.to_be_bytes());",
        );
        self.line(ind + 2, "self.encode_dims(&[], out);");
        self.line(ind + 1, "}");
        self.line(ind + 1, "fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {");
        self.line(
            ind + 2,
            "let mut r = Reader::new(bytes, <Self as Message>::TYPE_NAME);",
        );
        self.line(ind + 2, "r.fingerprint(<Self as Message>::FINGERPRINT)?;");
        self.line(ind + 2, "<Self as Field>::decode_dims(&mut r, \"\", &[])");
        self.line(ind + 1, "}");
        self.line(ind + 1, "fn validate(&self) -> Result<(), EncodeError> {");
        self.line(ind + 2, "self.check_lengths()");
        self.line(ind + 1, "}");
        self.line(ind, "}");
        self.line(ind, "");
    }

    fn registry(&mut self, static_name: &str) -> Result<(), Error> {
        let codec = self.opts.codec_path.clone();
        for (i, file) in self.schema.files.iter().enumerate() {
            self.line(0, &format!("/// The text of `{}`.", file.path));
            self.line(0, &format!("const LCM_SOURCE_{i}: &str = {:?};", file.text));
        }
        self.line(0, "/// Every generated type with its fingerprint and the `.lcm` text it came from, in declaration order.");
        self.line(0, "#[allow(unused_qualifications)]");
        self.line(0, &format!("pub static {static_name}: &[{codec}::TypeInfo] = &["));
        for s in &self.schema.structs {
            let fp = fingerprint::fingerprint(self.schema, &s.name).unwrap_or_default();
            let path = self.type_path(&s.name, "");
            let file = &self.schema.files[s.file];
            let mut entry = String::new();
            let _ = write!(
                entry,
                "{codec}::TypeInfo {{ name: {:?}, fingerprint: {fp:#018x}, lcm_file: {:?}, lcm_source: LCM_SOURCE_{}, \
                 decode_json: |bytes| Ok(<{path} as {codec}::Field>::to_json(&<{path} as {codec}::Message>::decode(bytes)?)) }},",
                s.name.to_string(),
                file.path,
                s.file,
            );
            self.line(1, &entry);
        }
        self.line(0, "];");
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn rust_names() {
        assert_eq!(super::rust_type_name("rgbd_frame_t"), "RgbdFrame");
        assert_eq!(super::rust_type_name("odom"), "Odom");
        assert_eq!(super::rust_type_name("_t"), "T");
        assert_eq!(super::rust_module_name("a.b"), "a_b");
    }
}
