//! The parsed, resolved form of a set of `.lcm` files: what the fingerprint and the emitters read.

use std::fmt;

/// The primitive types of the LCM language. Unsigned types do not exist in LCM.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Primitive {
    Int8,
    Int16,
    Int32,
    Int64,
    Float,
    Double,
    String,
    Boolean,
    Byte,
}

impl Primitive {
    /// Every primitive, in the order lcm-gen lists them.
    pub const ALL: [Primitive; 9] = [
        Primitive::Int8,
        Primitive::Int16,
        Primitive::Int32,
        Primitive::Int64,
        Primitive::Byte,
        Primitive::Float,
        Primitive::Double,
        Primitive::String,
        Primitive::Boolean,
    ];

    /// The keyword in `.lcm` source, which is also what the fingerprint hashes.
    pub fn lcm_name(self) -> &'static str {
        match self {
            Primitive::Int8 => "int8_t",
            Primitive::Int16 => "int16_t",
            Primitive::Int32 => "int32_t",
            Primitive::Int64 => "int64_t",
            Primitive::Float => "float",
            Primitive::Double => "double",
            Primitive::String => "string",
            Primitive::Boolean => "boolean",
            Primitive::Byte => "byte",
        }
    }

    /// The primitive named `name` in `.lcm` source, if any.
    pub fn from_lcm_name(name: &str) -> Option<Primitive> {
        Primitive::ALL.into_iter().find(|p| p.lcm_name() == name)
    }

    /// Integer types may size a variable-length array.
    pub fn is_integer(self) -> bool {
        matches!(
            self,
            Primitive::Int8 | Primitive::Int16 | Primitive::Int32 | Primitive::Int64
        )
    }

    /// Types a `const` may have (lcm-gen: the integers, float and double).
    pub fn is_const_type(self) -> bool {
        self.is_integer() || matches!(self, Primitive::Float | Primitive::Double)
    }
}

impl fmt::Display for Primitive {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.lcm_name())
    }
}

/// A fully qualified struct name: `package.name` (the package may be empty).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TypeName {
    pub package: String,
    pub name: String,
}

impl TypeName {
    /// Splits `a.b.c_t` at the last dot; a name without a dot takes `default_package`.
    pub fn resolve(written: &str, default_package: &str) -> TypeName {
        match written.rsplit_once('.') {
            Some((package, name)) => TypeName {
                package: package.to_owned(),
                name: name.to_owned(),
            },
            None => TypeName {
                package: default_package.to_owned(),
                name: written.to_owned(),
            },
        }
    }
}

impl fmt::Display for TypeName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.package.is_empty() {
            f.write_str(&self.name)
        } else {
            write!(f, "{}.{}", self.package, self.name)
        }
    }
}

/// The type of a member: a primitive or another struct.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MemberType {
    Primitive(Primitive),
    Struct(TypeName),
}

/// One array dimension of a member.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Dim {
    /// A size fixed in the source. `text` is the size as lcm-gen hashes it: the literal as written, or the
    /// value text of the named `const` it refers to.
    Const { size: usize, text: String },
    /// A size read from an earlier integer member of the same struct.
    Var { member: String },
}

/// A position in a source file, 1-based.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Pos {
    pub line: usize,
    pub col: usize,
}

/// A data member of a struct.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Member {
    pub name: String,
    /// Where the member's name is written.
    pub pos: Pos,
    pub ty: MemberType,
    /// Outermost first, as written: `x[a][b]` has `[a, b]`.
    pub dims: Vec<Dim>,
    /// The comment written just above the member, if any.
    pub doc: Option<String>,
}

/// The value of a `const`, checked against its type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ConstValue {
    Int(i64),
    Float(f64),
}

/// A `const` member: part of the type's API, not of its encoding or fingerprint.
#[derive(Debug, Clone, PartialEq)]
pub struct Const {
    pub name: String,
    pub ty: Primitive,
    pub value: ConstValue,
    /// The value as written in the source.
    pub text: String,
    pub doc: Option<String>,
}

/// One `struct` declaration.
#[derive(Debug, Clone, PartialEq)]
pub struct Struct {
    pub name: TypeName,
    pub members: Vec<Member>,
    pub consts: Vec<Const>,
    pub doc: Option<String>,
    /// Index into [`Schema::files`] of the file that declared it.
    pub file: usize,
    /// Where the struct's name is written.
    pub pos: Pos,
}

impl Struct {
    /// The member named `name`, if any.
    pub fn member(&self, name: &str) -> Option<&Member> {
        self.members.iter().find(|m| m.name == name)
    }
}

/// A source file as it was read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SourceFile {
    /// The path as given to the generator (what error messages and generated headers show).
    pub path: String,
    pub text: String,
}

/// Every struct of a set of files, with all struct references resolved.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Schema {
    pub files: Vec<SourceFile>,
    pub structs: Vec<Struct>,
}

impl Schema {
    /// The struct with the full name `name`, if declared.
    pub fn get(&self, name: &TypeName) -> Option<&Struct> {
        self.structs.iter().find(|s| &s.name == name)
    }
}
