//! Byte accounting: what an allocation reserved, counted from its capacity. Every pool's `reserved_bytes`
//! destructures `let Self { .. } = self` and names each field, so a field added later is a compile error there
//! until it is counted (or marked as owning no heap).

/// Bytes reserved on the heap by a value that owns allocations.
pub(crate) trait HeapBytes {
    /// Bytes reserved (capacity, not length).
    fn heap_bytes(&self) -> usize;
}

impl<T> HeapBytes for Vec<T> {
    fn heap_bytes(&self) -> usize {
        self.capacity() * size_of::<T>()
    }
}
