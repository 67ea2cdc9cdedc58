//! The contract between generated message types and the code that moves their bytes.

/// Why a byte buffer is not a valid encoding of a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The first eight bytes name another type (or another version of this one).
    #[error("fingerprint mismatch for {type_name}: expected {expected:#018x}, got {found:#018x}")]
    Fingerprint { type_name: &'static str, expected: u64, found: u64 },
    /// The buffer ends before the field being read.
    #[error("truncated {type_name}: needed {needed} bytes at offset {offset}, {available} available")]
    Truncated { type_name: &'static str, offset: usize, needed: usize, available: usize },
    /// A length or dimension field is negative or larger than the remaining bytes can hold.
    #[error("bad length {value} for {field} in {type_name}")]
    Length { type_name: &'static str, field: &'static str, value: i64 },
    /// A string is not NUL-terminated UTF-8.
    #[error("bad string in {field} of {type_name}")]
    String { type_name: &'static str, field: &'static str },
}

/// An LCM message type: encoded as its 64-bit fingerprint (big-endian) followed by its fields.
pub trait Message: Sized {
    /// Full LCM type name, `package.type`, e.g. `lookaround.rgbd_frame_t`.
    const TYPE_NAME: &'static str;
    /// The fingerprint `lcm-gen` computes for this type (the recursive hash, rotated), as written on the wire.
    const FINGERPRINT: u64;

    /// Encoded size in bytes, fingerprint included.
    fn encoded_size(&self) -> usize;

    /// Appends the fingerprint and the fields to `out`.
    fn encode(&self, out: &mut Vec<u8>);

    /// Decodes a whole message, fingerprint first. Never panics and never allocates more than `bytes` can hold.
    fn decode(bytes: &[u8]) -> Result<Self, DecodeError>;

    /// Convenience: a new buffer holding the encoding.
    fn encode_to_vec(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.encoded_size());
        self.encode(&mut out);
        out
    }
}
