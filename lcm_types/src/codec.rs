//! The contract between generated message types and the code that moves their bytes, and the codec core
//! the generated code calls.
//!
//! Wire format (LCM): a message is its 64-bit fingerprint, big-endian, then its members in declaration
//! order with no padding. Integers and floats are big-endian; `boolean` is one byte (0 or 1; any non-zero
//! byte decodes as true); `byte` is one unsigned byte; a `string` is an `int32` length that counts the
//! terminating NUL, the UTF-8 bytes, then the NUL. A nested struct is its members without a fingerprint. An
//! array is its elements, outermost dimension first; a variable dimension's length is an earlier member.
//!
//! Decoding never panics and never allocates more than the bytes at hand can hold: before reserving room
//! for `n` elements, [`Reader::count`] checks that `n` times the fewest bytes one element can take on the
//! wire fits in what is left (an element that can take zero bytes counts as one, so `n` never exceeds the
//! bytes left). Bytes after the last member are ignored, as the C, Java and Python decoders do.

use serde_json::Value;

/// Why a byte buffer is not a valid encoding of a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The first eight bytes name another type (or another version of this one).
    #[error("fingerprint mismatch for {type_name}: expected {expected:#018x}, got {found:#018x}")]
    Fingerprint {
        type_name: &'static str,
        expected: u64,
        found: u64,
    },
    /// The buffer ends before the field being read.
    #[error("truncated {type_name}: needed {needed} bytes at offset {offset}, {available} available")]
    Truncated {
        type_name: &'static str,
        offset: usize,
        needed: usize,
        available: usize,
    },
    /// A length or dimension field is negative or larger than the remaining bytes can hold.
    #[error("bad length {value} for {field} in {type_name}")]
    Length {
        type_name: &'static str,
        field: &'static str,
        value: i64,
    },
    /// A string is not NUL-terminated UTF-8.
    #[error("bad string in {field} of {type_name}")]
    String {
        type_name: &'static str,
        field: &'static str,
    },
    /// Structs nest deeper than [`MAX_NESTING`] (only recursive types can): refused before the stack runs out.
    #[error("{type_name} nests structs deeper than {limit} levels")]
    Depth { type_name: &'static str, limit: usize },
}

/// How deep structs may nest in one decoded message. Only a recursive type (one that holds itself through a
/// variable-length array) can reach it; the lookaround types nest three levels at most.
pub const MAX_NESTING: usize = 64;

/// Why a message value should not be sent as it is.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// A length member disagrees with the collection it sizes. `encode` would write `held` elements and
    /// `held` as the length (a well-formed message, but not the one the value describes).
    #[error("{type_name}.{field} is {declared} but the collections it sizes hold {held} elements")]
    Length {
        type_name: &'static str,
        field: &'static str,
        declared: i64,
        held: usize,
    },
}

/// An LCM message type: encoded as its 64-bit fingerprint (big-endian) followed by its fields.
pub trait Message: Sized {
    /// Full LCM type name, `package.type`, e.g. `lookaround.rgbd_frame_t`.
    const TYPE_NAME: &'static str;
    /// The fingerprint `lcm-gen` computes for this type (the recursive hash, rotated), as written on the wire.
    const FINGERPRINT: u64;

    /// Encoded size in bytes, fingerprint included.
    fn encoded_size(&self) -> usize;

    /// Appends the fingerprint and the fields to `out`. Always writes a well-formed message: where a length
    /// member disagrees with its collections, the shorter count is written (see [`Message::validate`]).
    fn encode(&self, out: &mut Vec<u8>);

    /// Decodes a whole message, fingerprint first. Never panics and never allocates more than `bytes` can hold.
    fn decode(bytes: &[u8]) -> Result<Self, DecodeError>;

    /// Convenience: a new buffer holding the encoding.
    fn encode_to_vec(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.encoded_size());
        self.encode(&mut out);
        out
    }

    /// Checks that every length member equals the length of the collections it sizes, in this message and
    /// every struct nested in it. A publisher that must not send a message other than the one it built calls
    /// this (or [`Message::try_encode_to_vec`]) first.
    fn validate(&self) -> Result<(), EncodeError> {
        Ok(())
    }

    /// [`Message::validate`], then [`Message::encode_to_vec`].
    fn try_encode_to_vec(&self) -> Result<Vec<u8>, EncodeError> {
        self.validate()?;
        Ok(self.encode_to_vec())
    }
}

/// One generated type as the registry lists it (for `lookaround types`, `spy --json` and MCAP schemas).
#[derive(Debug, Clone, Copy)]
pub struct TypeInfo {
    /// Full LCM name, `package.type`.
    pub name: &'static str,
    /// The wire fingerprint.
    pub fingerprint: u64,
    /// The `.lcm` file it was declared in, relative to the workspace root.
    pub lcm_file: &'static str,
    /// The full text of that file.
    pub lcm_source: &'static str,
    /// Decodes one message (fingerprint first) to JSON, see [`Field::to_json`].
    pub decode_json: fn(&[u8]) -> Result<Value, DecodeError>,
}

/// A cursor over the bytes of one message. Every read checks bounds and returns [`DecodeError`].
#[derive(Debug)]
pub struct Reader<'a> {
    bytes: &'a [u8],
    offset: usize,
    type_name: &'static str,
    depth: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `bytes`; `type_name` names the message in errors.
    pub fn new(bytes: &'a [u8], type_name: &'static str) -> Self {
        Reader {
            bytes,
            offset: 0,
            type_name,
            depth: 0,
        }
    }

    /// Called by a struct's decoder before its members: one level deeper, refused past [`MAX_NESTING`].
    pub fn enter(&mut self) -> Result<(), DecodeError> {
        if self.depth >= MAX_NESTING {
            return Err(DecodeError::Depth {
                type_name: self.type_name,
                limit: MAX_NESTING,
            });
        }
        self.depth += 1;
        Ok(())
    }

    /// Called by a struct's decoder after its members.
    pub fn leave(&mut self) {
        self.depth = self.depth.saturating_sub(1);
    }

    /// Bytes not yet read.
    pub fn remaining(&self) -> usize {
        self.bytes.len() - self.offset
    }

    /// The next `n` bytes.
    pub fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if n > self.remaining() {
            return Err(DecodeError::Truncated {
                type_name: self.type_name,
                offset: self.offset,
                needed: n,
                available: self.remaining(),
            });
        }
        let out = &self.bytes[self.offset..self.offset + n];
        self.offset += n;
        Ok(out)
    }

    fn take_array<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let mut out = [0; N];
        out.copy_from_slice(self.take(N)?);
        Ok(out)
    }

    /// Reads the fingerprint and checks it is `expected`.
    pub fn fingerprint(&mut self, expected: u64) -> Result<(), DecodeError> {
        let found = u64::from_be_bytes(self.take_array()?);
        if found != expected {
            return Err(DecodeError::Fingerprint {
                type_name: self.type_name,
                expected,
                found,
            });
        }
        Ok(())
    }

    /// A dimension `value` read from the message for `field`, checked to be non-negative and small enough
    /// that `value` elements of at least `elem_min_bytes` bytes each (at least one) fit in what is left.
    pub fn count(
        &mut self,
        field: &'static str,
        value: i64,
        elem_min_bytes: usize,
    ) -> Result<usize, DecodeError> {
        let bad = DecodeError::Length {
            type_name: self.type_name,
            field,
            value,
        };
        let n = usize::try_from(value).map_err(|_| bad.clone())?;
        match n.checked_mul(elem_min_bytes.max(1)) {
            Some(need) if need <= self.remaining() => Ok(n),
            _ => Err(bad),
        }
    }

    fn string(&mut self, field: &'static str) -> Result<String, DecodeError> {
        let type_name = self.type_name;
        let bad = || DecodeError::String { type_name, field };
        let len = i32::from_be_bytes(self.take_array()?);
        let len = usize::try_from(len).ok().filter(|&l| l >= 1).ok_or_else(bad)?;
        let bytes = self.take(len)?;
        match bytes.split_last() {
            Some((0, text)) => String::from_utf8(text.to_vec()).map_err(|_| bad()),
            _ => Err(bad()),
        }
    }
}

/// Anything a member can hold: primitives, strings, generated structs, and fixed (`[T; N]`) or variable
/// (`Vec<T>`) arrays of them. Generated code is written against this trait; `dims` are the dimensions of
/// the member from this level inwards (empty for a scalar).
pub trait Field: Sized {
    /// The fewest bytes one value can take on the wire (a `Vec` can be empty: 0).
    const MIN_BYTES: usize;
    /// The size every value takes on the wire, for types where it is fixed.
    const FIXED_BYTES: Option<usize> = None;
    /// Whether this is an LCM struct (its arrays show in JSON up to [`JsonStyle::max_struct_array`]).
    const IS_STRUCT: bool = false;

    /// The value a new message starts with: zero, empty, or all elements defaulted.
    fn default_value() -> Self;

    /// Bytes [`Field::encode_dims`] writes.
    fn size_dims(&self, dims: &[usize]) -> usize;

    /// Appends the encoding; a `Vec` level writes its first `dims[0]` elements (never more than it holds).
    fn encode_dims(&self, dims: &[usize], out: &mut Vec<u8>);

    /// Decodes one value whose dimensions (from this level inwards) are `dims`, as read from the message.
    fn decode_dims(r: &mut Reader<'_>, field: &'static str, dims: &[i64]) -> Result<Self, DecodeError>;

    /// The fewest bytes a value with dimensions `dims` can take (saturating).
    fn min_bytes_dims(dims: &[i64]) -> usize {
        let _ = dims;
        Self::MIN_BYTES
    }

    /// The length of the shortest collection `depth` levels down (0: this one), or `None` if there is none.
    fn min_len_at(&self, depth: usize) -> Option<usize> {
        let _ = depth;
        None
    }

    /// Length members inside this value agree with their collections (structs; arrays check each element).
    fn check_lengths(&self) -> Result<(), EncodeError> {
        Ok(())
    }

    /// The value as `lookaround spy --json` prints it: [`JsonStyle::SPY`].
    fn to_json(&self) -> Value {
        self.to_json_with(&JsonStyle::SPY)
    }

    /// The value as JSON: numbers, booleans and strings as themselves (non-finite floats as `null`), structs
    /// as objects with every member by name, arrays of up to `style.max_array` elements as their values and
    /// longer ones as `{"len": N, "crc32": "xxxxxxxx"}`, the CRC-32 (IEEE) of the encoded bytes of their
    /// elements, in lower-case hex.
    fn to_json_with(&self, style: &JsonStyle) -> Value;

    /// Appends every element of `values` (all of each, whatever its dimensions).
    fn encode_many(values: &[Self], out: &mut Vec<u8>) {
        for v in values {
            v.encode_all(out);
        }
    }

    /// Appends all of this value, whatever its dimensions.
    fn encode_all(&self, out: &mut Vec<u8>) {
        self.encode_dims(&[], out);
    }

    /// Decodes `count` scalars (already checked against the bytes left by [`Reader::count`]).
    fn decode_many(r: &mut Reader<'_>, field: &'static str, count: usize) -> Result<Vec<Self>, DecodeError> {
        let mut out = Vec::with_capacity(count);
        for _ in 0..count {
            out.push(Self::decode_dims(r, field, &[])?);
        }
        Ok(out)
    }
}

/// How [`Field::to_json_with`] writes a value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JsonStyle {
    /// Arrays of numbers, bytes and strings up to this many elements appear as their values; longer ones
    /// as length and checksum.
    pub max_array: usize,
    /// The same for arrays of structs (STATUS's counters, DISAGREEMENT's objects: what a person reads).
    pub max_struct_array: usize,
    /// `float`s as the exact value of the `f32` (0.1f32 is 0.10000000149011612) rather than its shortest
    /// decimal form (0.1), so that a reader that rounds to `f32` gets the same bits back.
    pub exact_floats: bool,
}

impl JsonStyle {
    /// `lookaround spy --json`: arrays of up to 16 numbers and of up to 1,024 structs, shortest decimal
    /// floats.
    pub const SPY: JsonStyle = JsonStyle {
        max_array: 16,
        max_struct_array: 1024,
        exact_floats: false,
    };
    /// Everything, exactly: for tests that rebuild a message from its JSON.
    pub const FULL: JsonStyle = JsonStyle {
        max_array: usize::MAX,
        max_struct_array: usize::MAX,
        exact_floats: true,
    };
}

macro_rules! numeric_field {
    ($t:ty, $size:expr, $json:expr) => {
        impl Field for $t {
            const MIN_BYTES: usize = $size;
            const FIXED_BYTES: Option<usize> = Some($size);
            fn default_value() -> Self {
                Self::default()
            }
            fn size_dims(&self, _dims: &[usize]) -> usize {
                $size
            }
            fn encode_dims(&self, _dims: &[usize], out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_be_bytes());
            }
            fn decode_dims(
                r: &mut Reader<'_>,
                _field: &'static str,
                _dims: &[i64],
            ) -> Result<Self, DecodeError> {
                Ok(<$t>::from_be_bytes(r.take_array()?))
            }
            fn to_json_with(&self, style: &JsonStyle) -> Value {
                let f: fn(&$t, &JsonStyle) -> Value = $json;
                f(self, style)
            }
            fn encode_many(values: &[Self], out: &mut Vec<u8>) {
                out.reserve(values.len() * $size);
                for v in values {
                    out.extend_from_slice(&v.to_be_bytes());
                }
            }
            fn decode_many(
                r: &mut Reader<'_>,
                _field: &'static str,
                count: usize,
            ) -> Result<Vec<Self>, DecodeError> {
                let bytes = r.take(count.saturating_mul($size))?;
                Ok(bytes
                    .chunks_exact($size)
                    .map(|c| {
                        let mut b = [0; $size];
                        b.copy_from_slice(c);
                        <$t>::from_be_bytes(b)
                    })
                    .collect())
            }
        }
    };
}

numeric_field!(i8, 1, |v, _| Value::from(*v));
numeric_field!(i16, 2, |v, _| Value::from(*v));
numeric_field!(i32, 4, |v, _| Value::from(*v));
numeric_field!(i64, 8, |v, _| Value::from(*v));
numeric_field!(f32, 4, |v, style| {
    let wide = if style.exact_floats {
        Some(f64::from(*v))
    } else {
        v.to_string().parse::<f64>().ok()
    };
    wide.and_then(serde_json::Number::from_f64)
        .map_or(Value::Null, Value::Number)
});
numeric_field!(f64, 8, |v, _| serde_json::Number::from_f64(*v)
    .map_or(Value::Null, Value::Number));

impl Field for u8 {
    const MIN_BYTES: usize = 1;
    const FIXED_BYTES: Option<usize> = Some(1);
    fn default_value() -> Self {
        0
    }
    fn size_dims(&self, _dims: &[usize]) -> usize {
        1
    }
    fn encode_dims(&self, _dims: &[usize], out: &mut Vec<u8>) {
        out.push(*self);
    }
    fn decode_dims(r: &mut Reader<'_>, _field: &'static str, _dims: &[i64]) -> Result<Self, DecodeError> {
        Ok(r.take_array::<1>()?[0])
    }
    fn to_json_with(&self, _style: &JsonStyle) -> Value {
        Value::from(*self)
    }
    fn encode_many(values: &[Self], out: &mut Vec<u8>) {
        out.extend_from_slice(values);
    }
    fn decode_many(r: &mut Reader<'_>, _field: &'static str, count: usize) -> Result<Vec<Self>, DecodeError> {
        Ok(r.take(count)?.to_vec())
    }
}

impl Field for bool {
    const MIN_BYTES: usize = 1;
    const FIXED_BYTES: Option<usize> = Some(1);
    fn default_value() -> Self {
        false
    }
    fn size_dims(&self, _dims: &[usize]) -> usize {
        1
    }
    fn encode_dims(&self, _dims: &[usize], out: &mut Vec<u8>) {
        out.push(u8::from(*self));
    }
    fn decode_dims(r: &mut Reader<'_>, _field: &'static str, _dims: &[i64]) -> Result<Self, DecodeError> {
        Ok(r.take_array::<1>()?[0] != 0)
    }
    fn to_json_with(&self, _style: &JsonStyle) -> Value {
        Value::Bool(*self)
    }
}

impl Field for String {
    /// The `int32` length and the NUL.
    const MIN_BYTES: usize = 5;
    fn default_value() -> Self {
        String::new()
    }
    fn size_dims(&self, _dims: &[usize]) -> usize {
        4 + self.len() + 1
    }
    fn encode_dims(&self, _dims: &[usize], out: &mut Vec<u8>) {
        // Python's lcm writes the length as uint32; for any string that fits in a message it is the same.
        let len = u32::try_from(self.len() + 1).unwrap_or(u32::MAX);
        out.extend_from_slice(&len.to_be_bytes());
        out.extend_from_slice(self.as_bytes());
        out.push(0);
    }
    fn decode_dims(r: &mut Reader<'_>, field: &'static str, _dims: &[i64]) -> Result<Self, DecodeError> {
        r.string(field)
    }
    fn to_json_with(&self, _style: &JsonStyle) -> Value {
        Value::String(self.clone())
    }
}

fn array_json<T: Field>(values: &[T], style: &JsonStyle) -> Value {
    let limit = if T::IS_STRUCT {
        style.max_struct_array
    } else {
        style.max_array
    };
    if values.len() <= limit {
        Value::Array(values.iter().map(|v| v.to_json_with(style)).collect())
    } else {
        let mut bytes = Vec::new();
        T::encode_many(values, &mut bytes);
        let mut map = serde_json::Map::new();
        map.insert("len".into(), Value::from(values.len()));
        map.insert(
            "crc32".into(),
            Value::String(format!("{:08x}", crc32fast::hash(&bytes))),
        );
        Value::Object(map)
    }
}

fn encode_prefix<T: Field>(values: &[T], dims: &[usize], out: &mut Vec<u8>) {
    let Some((&n, rest)) = dims.split_first() else {
        return;
    };
    let values = &values[..n.min(values.len())];
    if rest.is_empty() || T::FIXED_BYTES.is_some() {
        T::encode_many(values, out);
    } else {
        for v in values {
            v.encode_dims(rest, out);
        }
    }
}

fn size_prefix<T: Field>(values: &[T], dims: &[usize]) -> usize {
    let Some((&n, rest)) = dims.split_first() else {
        return 0;
    };
    let values = &values[..n.min(values.len())];
    // A type of fixed size has only fixed dimensions, so `rest` cannot change its size.
    match T::FIXED_BYTES {
        Some(each) => each * values.len(),
        _ => values.iter().map(|v| v.size_dims(rest)).sum(),
    }
}

fn decode_elements<T: Field>(
    r: &mut Reader<'_>,
    field: &'static str,
    n: i64,
    rest: &[i64],
) -> Result<Vec<T>, DecodeError> {
    let count = r.count(field, n, T::min_bytes_dims(rest))?;
    if rest.is_empty() {
        return T::decode_many(r, field, count);
    }
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        out.push(T::decode_dims(r, field, rest)?);
    }
    Ok(out)
}

fn min_len_below<'a, T: Field + 'a>(
    values: impl Iterator<Item = &'a T>,
    len: usize,
    depth: usize,
) -> Option<usize> {
    match depth.checked_sub(1) {
        None => Some(len),
        Some(below) => values.filter_map(|v| v.min_len_at(below)).min(),
    }
}

fn bad_dims(r: &Reader<'_>, field: &'static str) -> DecodeError {
    DecodeError::Length {
        type_name: r.type_name,
        field,
        value: -1,
    }
}

impl<T: Field> Field for Vec<T> {
    const MIN_BYTES: usize = 0;
    fn default_value() -> Self {
        Vec::new()
    }
    fn size_dims(&self, dims: &[usize]) -> usize {
        size_prefix(self, dims)
    }
    fn encode_dims(&self, dims: &[usize], out: &mut Vec<u8>) {
        encode_prefix(self, dims, out);
    }
    fn encode_all(&self, out: &mut Vec<u8>) {
        T::encode_many(self, out);
    }
    fn decode_dims(r: &mut Reader<'_>, field: &'static str, dims: &[i64]) -> Result<Self, DecodeError> {
        let Some((&n, rest)) = dims.split_first() else {
            return Err(bad_dims(r, field));
        };
        decode_elements(r, field, n, rest)
    }
    fn min_bytes_dims(dims: &[i64]) -> usize {
        let Some((&n, rest)) = dims.split_first() else {
            return 0;
        };
        usize::try_from(n)
            .unwrap_or(0)
            .saturating_mul(T::min_bytes_dims(rest))
    }
    fn min_len_at(&self, depth: usize) -> Option<usize> {
        min_len_below(self.iter(), self.len(), depth)
    }
    fn check_lengths(&self) -> Result<(), EncodeError> {
        self.iter().try_for_each(Field::check_lengths)
    }
    fn to_json_with(&self, style: &JsonStyle) -> Value {
        array_json(self, style)
    }
}

impl<T: Field, const N: usize> Field for [T; N] {
    const MIN_BYTES: usize = N.saturating_mul(T::MIN_BYTES);
    const FIXED_BYTES: Option<usize> = match T::FIXED_BYTES {
        Some(each) => Some(N * each),
        None => None,
    };
    fn default_value() -> Self {
        std::array::from_fn(|_| T::default_value())
    }
    fn size_dims(&self, dims: &[usize]) -> usize {
        size_prefix(self, dims)
    }
    fn encode_dims(&self, dims: &[usize], out: &mut Vec<u8>) {
        encode_prefix(self, dims, out);
    }
    fn encode_all(&self, out: &mut Vec<u8>) {
        T::encode_many(self, out);
    }
    fn decode_dims(r: &mut Reader<'_>, field: &'static str, dims: &[i64]) -> Result<Self, DecodeError> {
        let Some((_, rest)) = dims.split_first() else {
            return Err(bad_dims(r, field));
        };
        let n = i64::try_from(N).map_err(|_| bad_dims(r, field))?;
        r.count(field, n, T::min_bytes_dims(rest))?;
        // Built in place (no Vec per array); the first error wins and ends the decode.
        let mut failed = None;
        let values = std::array::from_fn(|_| {
            if failed.is_some() {
                return T::default_value();
            }
            T::decode_dims(r, field, rest).unwrap_or_else(|e| {
                failed = Some(e);
                T::default_value()
            })
        });
        match failed {
            Some(e) => Err(e),
            None => Ok(values),
        }
    }
    fn min_bytes_dims(dims: &[i64]) -> usize {
        N.saturating_mul(T::min_bytes_dims(dims.get(1..).unwrap_or(&[])))
    }
    fn min_len_at(&self, depth: usize) -> Option<usize> {
        min_len_below(self.iter(), N, depth)
    }
    fn check_lengths(&self) -> Result<(), EncodeError> {
        self.iter().try_for_each(Field::check_lengths)
    }
    fn to_json_with(&self, style: &JsonStyle) -> Value {
        array_json(self, style)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests fail loudly on purpose

    use super::*;

    #[test]
    fn strings_need_nul_and_utf8() {
        let mut ok = Vec::new();
        "hé".to_owned().encode_dims(&[], &mut ok);
        assert_eq!(ok, [0, 0, 0, 4, b'h', 0xc3, 0xa9, 0]);
        assert_eq!(
            String::decode_dims(&mut Reader::new(&ok, "t"), "s", &[]).unwrap(),
            "hé"
        );
        for bad in [
            &[0, 0, 0, 0][..],
            &[0, 0, 0, 2, b'a', b'b'],
            &[0, 0, 0, 2, 0xff, 0],
            &[0xff, 0xff, 0xff, 0xff],
        ] {
            let e = String::decode_dims(&mut Reader::new(bad, "t"), "s", &[]).unwrap_err();
            assert_eq!(
                e,
                DecodeError::String {
                    type_name: "t",
                    field: "s"
                }
            );
        }
        let e = String::decode_dims(&mut Reader::new(&[0, 0, 0, 9, b'a'], "t"), "s", &[]).unwrap_err();
        assert!(
            matches!(
                e,
                DecodeError::Truncated {
                    needed: 9,
                    available: 1,
                    ..
                }
            ),
            "{e:?}"
        );
    }

    #[test]
    fn count_refuses_what_cannot_fit() {
        let bytes = [0u8; 16];
        let mut r = Reader::new(&bytes, "t");
        assert_eq!(r.count("n", 4, 4), Ok(4));
        assert!(r.count("n", 5, 4).is_err());
        assert!(r.count("n", -1, 4).is_err());
        assert!(r.count("n", i64::MAX, 8).is_err());
        assert!(
            r.count("n", 17, 0).is_err(),
            "zero-size elements count as one byte"
        );
    }

    #[test]
    fn arrays_encode_prefix_and_json_summarises_long_ones() {
        let v: Vec<i16> = (0..20).collect();
        let mut out = Vec::new();
        v.encode_dims(&[2], &mut out);
        assert_eq!(out, [0, 0, 0, 1]);
        assert_eq!(v.size_dims(&[2]), 4);
        assert_eq!(v.size_dims(&[50]), 40, "never more than held");
        let j = v.to_json();
        assert_eq!(j["len"], 20);
        let mut all = Vec::new();
        i16::encode_many(&v, &mut all);
        assert_eq!(j["crc32"], format!("{:08x}", crc32fast::hash(&all)));
        assert_eq!([1.5f32, 0.1].to_json(), serde_json::json!([1.5, 0.1]));
        assert_eq!(f64::NAN.to_json(), Value::Null);
    }
}
