//! A plain reference encoder driven by the parsed `.lcm` schema, independent of the generated code: it writes
//! random *valid* encodings (consistent lengths, valid UTF-8) and remembers where it put each length member,
//! so tests can round-trip them through the generated decoders and corrupt the lengths on purpose.

use std::collections::HashMap;

use lcmgen::model::{Dim, MemberType, Primitive, Schema, TypeName};

/// splitmix64: small, seedable, good enough to pick test values.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n.max(1)
    }
}

/// Where a length member was written.
#[derive(Debug, Clone, Copy)]
pub struct LengthSlot {
    pub offset: usize,
    pub bytes: usize,
}

/// Characters strings are drawn from: ASCII, Latin, CJK and an astral-plane emoji.
const CHARS: &[char] = &['a', 'Z', '0', ' ', '_', 'é', 'ø', '相', '机', '📷', '\u{7f}'];

pub struct Encoder<'a> {
    pub schema: &'a Schema,
    pub rng: Rng,
    pub out: Vec<u8>,
    pub lengths: Vec<LengthSlot>,
    /// Longest variable dimension drawn.
    pub max_len: u64,
}

impl<'a> Encoder<'a> {
    pub fn new(schema: &'a Schema, seed: u64, max_len: u64) -> Self {
        Encoder {
            schema,
            rng: Rng::new(seed),
            out: Vec::new(),
            lengths: Vec::new(),
            max_len,
        }
    }

    /// Fingerprint then a random value of `name`.
    pub fn message(&mut self, name: &TypeName, fingerprint: u64) -> Vec<u8> {
        self.out.clear();
        self.lengths.clear();
        self.out.extend_from_slice(&fingerprint.to_be_bytes());
        self.structure(name, 0);
        std::mem::take(&mut self.out)
    }

    fn structure(&mut self, name: &TypeName, depth: usize) {
        let s = self
            .schema
            .get(name)
            .unwrap_or_else(|| panic!("{name} not in schema"));
        let used_as_length: Vec<&str> = s
            .members
            .iter()
            .flat_map(|m| m.dims.iter())
            .filter_map(|d| match d {
                Dim::Var { member } => Some(member.as_str()),
                Dim::Const { .. } => None,
            })
            .collect();
        let mut lengths: HashMap<&str, u64> = HashMap::new();
        for m in &s.members {
            if used_as_length.contains(&m.name.as_str()) {
                // Recursive types stop growing after a few levels.
                let len = if depth > 2 {
                    0
                } else {
                    self.rng.below(self.max_len + 1)
                };
                lengths.insert(m.name.as_str(), len);
                let MemberType::Primitive(p) = m.ty else {
                    unreachable!("lengths are integers")
                };
                let bytes = primitive_size(p);
                self.lengths.push(LengthSlot {
                    offset: self.out.len(),
                    bytes,
                });
                self.out.extend_from_slice(&len.to_be_bytes()[8 - bytes..]);
                continue;
            }
            let dims: Vec<u64> = m
                .dims
                .iter()
                .map(|d| match d {
                    Dim::Const { size, .. } => *size as u64,
                    Dim::Var { member } => lengths[member.as_str()],
                })
                .collect();
            self.array(&m.ty, &dims, depth);
        }
    }

    fn array(&mut self, ty: &MemberType, dims: &[u64], depth: usize) {
        match dims.split_first() {
            Some((&n, rest)) => {
                for _ in 0..n {
                    self.array(ty, rest, depth);
                }
            }
            None => match ty {
                MemberType::Primitive(p) => self.primitive(*p),
                MemberType::Struct(t) => self.structure(t, depth + 1),
            },
        }
    }

    fn primitive(&mut self, p: Primitive) {
        match p {
            Primitive::Boolean => {
                let b = (self.rng.next_u64() & 1) as u8;
                self.out.push(b);
            }
            Primitive::String => {
                let len = self.rng.below(6);
                let text: String = (0..len)
                    .map(|_| CHARS[self.rng.below(CHARS.len() as u64) as usize])
                    .collect();
                self.out.extend_from_slice(&(text.len() as i32 + 1).to_be_bytes());
                self.out.extend_from_slice(text.as_bytes());
                self.out.push(0);
            }
            _ => {
                let bytes = primitive_size(p);
                let v = self.rng.next_u64();
                self.out.extend_from_slice(&v.to_be_bytes()[8 - bytes..]);
            }
        }
    }
}

pub fn primitive_size(p: Primitive) -> usize {
    match p {
        Primitive::Int8 | Primitive::Byte | Primitive::Boolean => 1,
        Primitive::Int16 => 2,
        Primitive::Int32 | Primitive::Float => 4,
        Primitive::Int64 | Primitive::Double => 8,
        Primitive::String => 0,
    }
}
