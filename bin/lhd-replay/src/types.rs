//! What the log tools know about message bytes.

/// The 8-byte fingerprint a message starts with, when it is long enough.
pub fn fingerprint(data: &[u8]) -> Option<u64> {
    let b: [u8; 8] = data.get(..8)?.try_into().ok()?;
    Some(u64::from_be_bytes(b))
}
