//! The type fingerprint, computed exactly as lcm-gen does.
//!
//! The *base hash* of a struct (lcm-gen's `lcm_struct_hash`) starts at `0x12345678` and folds in, for each
//! member in order: its name; its type name, only when the type is primitive (so renaming a nested struct
//! does not change the hash, its contents do); the number of dimensions; and for each dimension its mode
//! (0 constant, 1 variable) and its size text. Every step is `v = ((v << 8) ^ (v >> 55)) + c` on a signed
//! 64-bit value (arithmetic shift), where a string contributes its length and then each byte, as C `char`s
//! (signed). The struct's own name and its `const`s are not hashed.
//!
//! The *fingerprint* written on the wire is the recursive hash: the base hash plus the recursive hash of every
//! struct-typed member (each member counts, repeats included), where a type already on the path from the
//! root contributes 0, and the sum is then rotated left by one bit.

use crate::model::{Dim, MemberType, Schema, Struct, TypeName};

fn hash_update(v: i64, c: i8) -> i64 {
    ((v << 8) ^ (v >> 55)).wrapping_add(i64::from(c))
}

/// C's `char` from a byte: signed, so bytes above 127 are negative.
fn c_char(byte: u8) -> i8 {
    i8::from_ne_bytes([byte])
}

fn hash_string_update(v: i64, s: &str) -> i64 {
    // lcm-gen passes strlen() as a char: only the low byte counts.
    let len_byte = s.len().to_le_bytes()[0];
    s.bytes()
        .fold(hash_update(v, c_char(len_byte)), |v, b| hash_update(v, c_char(b)))
}

/// lcm-gen's `lcm_struct_hash`: the non-recursive hash of one struct, as the unsigned bit pattern.
pub fn base_hash(s: &Struct) -> u64 {
    let mut v: i64 = 0x1234_5678;
    for m in &s.members {
        v = hash_string_update(v, &m.name);
        if let MemberType::Primitive(p) = m.ty {
            v = hash_string_update(v, p.lcm_name());
        }
        v = hash_update(v, c_char(m.dims.len().to_le_bytes()[0]));
        for d in &m.dims {
            let (mode, text) = match d {
                Dim::Const { text, .. } => (0, text.as_str()),
                Dim::Var { member } => (1, member.as_str()),
            };
            v = hash_update(v, mode);
            v = hash_string_update(v, text);
        }
    }
    u64::from_ne_bytes(v.to_ne_bytes())
}

/// The fingerprint of `name` as written on the wire, or `None` if `name` (or a type it uses) is not in
/// `schema`.
pub fn fingerprint(schema: &Schema, name: &TypeName) -> Option<u64> {
    recursive_hash(schema, name, &mut Vec::new())
}

fn recursive_hash<'a>(
    schema: &'a Schema,
    name: &'a TypeName,
    parents: &mut Vec<&'a TypeName>,
) -> Option<u64> {
    if parents.contains(&name) {
        return Some(0);
    }
    let s = schema.get(name)?;
    parents.push(name);
    let mut sum = base_hash(s);
    for m in &s.members {
        if let MemberType::Struct(child) = &m.ty {
            sum = sum.wrapping_add(recursive_hash(schema, child, parents)?);
        }
    }
    parents.pop();
    Some(sum.rotate_left(1))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests fail loudly on purpose

    use crate::model::SourceFile;

    #[test]
    fn known_fingerprint_from_lcm_gen() {
        // lcm-gen 1.5.3 --python writes base hash 0x761cd1f75ab35714 for this struct (checked by hand once;
        // tests/lcm_gen_golden.rs compares every fixture against the tool itself).
        let schema = crate::load(vec![SourceFile {
            path: "a.lcm".into(),
            text: "package p; struct a_t { const int32_t N = 3; int32_t n; double x[N]; int8_t k[n][2]; }"
                .into(),
        }])
        .unwrap();
        assert_eq!(super::base_hash(&schema.structs[0]), 0x761c_d1f7_5ab3_5714);
        let fp = super::fingerprint(&schema, &schema.structs[0].name).unwrap();
        assert_eq!(fp, 0x761c_d1f7_5ab3_5714_u64.rotate_left(1));
    }
}
