//! The HTML reports people read: self-contained pages (inline SVG, images
//! as data URIs, no scripts, no external files) of the alignment CNN's
//! evaluation ([`align`]), the spot-weld evaluation ([`spot`]), the
//! measurement evaluation against truth ([`measure`]) and the camera and
//! laser calibrations ([`calibration`]). They live in `infer`
//! so that a build of the binary without the training stack still writes
//! them; `train` only adds what needs its training data.

pub mod align;
pub mod calibration;
pub mod measure;
pub mod plot;
pub mod spot;

/// `s` escaped for HTML text and attribute values.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// A fraction as a percentage with `decimals` decimals, "–" when not finite.
pub fn pct(x: f64, decimals: usize) -> String {
    if x.is_finite() { format!("{:.*} %", decimals, 100.0 * x) } else { "–".into() }
}

/// Standard base64 (RFC 4648) of `bytes`, for data URIs. Written here
/// rather than taken from a crate: twenty lines, tested against the RFC's
/// vectors.
pub fn base64(bytes: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let b = [c.first().copied().unwrap_or(0), c.get(1).copied().unwrap_or(0), c.get(2).copied().unwrap_or(0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= c.len() {
                out.push(char::from(T[((n >> (18 - 6 * k)) & 63) as usize]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foob"), "Zm9vYg==");
        assert_eq!(base64(b"fooba"), "Zm9vYmE=");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
    }

    #[test]
    fn escaping_and_percentages() {
        assert_eq!(esc("a<b & \"c\">"), "a&lt;b &amp; &quot;c&quot;&gt;");
        assert_eq!(pct(0.98765, 2), "98.77 %");
        assert_eq!(pct(f64::NAN, 1), "–");
    }
}
