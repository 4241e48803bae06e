//! A capture's id: the lower-case hex SHA-256 of its image bytes followed by
//! its sidecar bytes (FORMATS.md §6). The same capture sent twice, or re-sent
//! after a crash, has the same id, which is how the store keeps it once.

use sha2::{Digest, Sha256};

/// The id of a capture: hex SHA-256 of `image` then `sidecar`.
pub fn capture_id(image: &[u8], sidecar: &[u8]) -> String {
    let mut h = Sha256::new();
    h.update(image);
    h.update(sidecar);
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_digests() {
        // SHA-256 of the empty input and of "abc" (FIPS 180-2 appendix B.1).
        assert_eq!(capture_id(b"", b""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
        assert_eq!(capture_id(b"ab", b"c"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
        assert_eq!(capture_id(b"a", b"bc"), capture_id(b"ab", b"c"));
        assert_ne!(capture_id(b"abc", b"{}"), capture_id(b"abd", b"{}"));
    }
}
