//! What weldsight's fuzz targets share: grey images, 8-bit frame sets and
//! profiles made from the fuzz bytes, and calibrations for any image size
//! (the simulator's, scaled), so that each pipeline is fed images that match
//! its calibration. The byte layouts are documented in docs/fuzzing.md; the
//! seed maker (`examples/make_seeds.rs`) writes them with the encoders here.

use std::collections::VecDeque;
use std::path::Path;
use std::sync::{Arc, Mutex};

use features::camera::Calibration;
use features::image::GrayImage;
use features::section::StripeGeometry;

/// The bead / butt-joint simulator's calibration (640×480), shift 0, seed 1.
pub const STRIPE_CALIBRATION: &str = include_str!("../calib/stripe.toml");
/// The narrow-butt simulator's calibration (1600×1200, two planes).
pub const CROSS_CALIBRATION: &str = include_str!("../calib/narrow_butt.toml");
/// The multi-pass simulator's calibration (1600×1200).
pub const MULTIPASS_CALIBRATION: &str = include_str!("../calib/multipass.toml");

/// Bytes before the pixels of an image input: width and height selectors, flags.
pub const IMAGE_HEADER: usize = 3;
/// Most image columns a selector gives.
pub const MAX_WIDTH: usize = 8 * 24;
/// Most image rows a selector gives.
pub const MAX_HEIGHT: usize = 6 * 24;

/// Parses one of the calibrations above; they are fixed text, so a failure
/// is a broken harness, not a finding.
pub fn reference(text: &str) -> Calibration {
    match data::calib::parse_calibration(text, false, Path::new("fuzz/calib")) {
        Ok(c) => c,
        Err(e) => panic!("the fuzz harness's reference calibration does not load: {e}"),
    }
}

/// `cal` for images of `width × height`: the intrinsics scaled with the image
/// (pixel centres kept), distortion and planes unchanged.
pub fn scaled(cal: &Calibration, width: usize, height: usize) -> Calibration {
    let mut c = cal.clone();
    let sx = width as f64 / f64::from(cal.camera.width);
    let sy = height as f64 / f64::from(cal.camera.height);
    c.camera.width = width as u32;
    c.camera.height = height as u32;
    c.camera.fx *= sx;
    c.camera.fy *= sy;
    c.camera.cx = (cal.camera.cx + 0.5) * sx - 0.5;
    c.camera.cy = (cal.camera.cy + 0.5) * sy - 0.5;
    c
}

/// Image width of a selector byte: 8 to 192 columns in steps of 8.
pub fn width_of(sel: u8) -> usize {
    8 * (1 + usize::from(sel) % 24)
}

/// Image height of a selector byte: 6 to 144 rows in steps of 6 (4:3 with [`width_of`]).
pub fn height_of(sel: u8) -> usize {
    6 * (1 + usize::from(sel) % 24)
}

/// The selector byte of a size made by [`width_of`] / [`height_of`] (`step` 8 or 6).
pub fn selector(size: usize, step: usize) -> u8 {
    (size / step - 1) as u8
}

/// `count` bytes cycling over `src` (zeros when `src` is empty): a short
/// input still fills a whole image, repeating its pattern.
pub fn cycle8(src: &[u8], count: usize) -> Vec<u8> {
    if src.is_empty() {
        return vec![0; count];
    }
    src.iter().copied().cycle().take(count).collect()
}

/// `count` 16-bit samples cycling over `src`: little-endian pairs when
/// `wide`, else 8-bit samples widened ×257 as the decoder does.
pub fn cycle16(src: &[u8], count: usize, wide: bool) -> Vec<u16> {
    if wide {
        let pairs: Vec<u16> = src.chunks_exact(2).map(|p| u16::from_le_bytes([p[0], p[1]])).collect();
        if pairs.is_empty() {
            return vec![0; count];
        }
        pairs.iter().copied().cycle().take(count).collect()
    } else {
        cycle8(src, count).into_iter().map(|p| u16::from(p) * 257).collect()
    }
}

/// A grey image from fuzz bytes, with the header's flag byte and the bytes
/// after the header's `extra` target-specific bytes.
pub struct ImageInput<'a> {
    /// The image.
    pub image: GrayImage,
    /// Flags (bit 0: 16-bit samples; the other bits are the target's).
    pub flags: u8,
    /// The target's extra header bytes.
    pub extra: &'a [u8],
}

/// `[width sel, height sel, flags, extra..., pixels...]` → an image; `None`
/// when the input is shorter than the header.
pub fn image_input(data: &[u8], extra: usize) -> Option<ImageInput<'_>> {
    let (head, pixels) = data.split_at_checked(IMAGE_HEADER + extra)?;
    let (w, h) = (width_of(head[0]), height_of(head[1]));
    let flags = head[2];
    let px = cycle16(pixels, w * h, flags & 1 != 0);
    let image = match GrayImage::new(w, h, px) {
        Ok(i) => i,
        Err(e) => panic!("the fuzz harness made a bad image: {e}"),
    };
    Some(ImageInput { image, flags, extra: &head[IMAGE_HEADER..] })
}

/// The input bytes of an image made by [`image_input`] from a grey image
/// whose size is on the selectors' grid (8-bit samples).
pub fn encode_image(img: &GrayImage, flags: u8, extra: &[u8]) -> Vec<u8> {
    let mut out = vec![selector(img.width(), 8), selector(img.height(), 6), flags & !1];
    out.extend_from_slice(extra);
    out.extend(img.to_u8());
    out
}

/// A grey image reduced by an integer factor (mean of each block), for seeds.
pub fn reduce(img: &GrayImage, k: usize) -> GrayImage {
    reduce_by(img, k, false)
}

/// A grey image reduced by an integer factor, each block's mean or (`max`)
/// its brightest pixel: thin laser lines stay bright where a mean would fade them.
pub fn reduce_by(img: &GrayImage, k: usize, max: bool) -> GrayImage {
    let (w, h) = (img.width() / k, img.height() / k);
    let mut px = Vec::with_capacity(w * h);
    for v in 0..h {
        for u in 0..w {
            let (mut s, mut m) = (0u64, 0u16);
            for dv in 0..k {
                for du in 0..k {
                    let p = img.get(u * k + du, v * k + dv).unwrap_or(0);
                    s += u64::from(p);
                    m = m.max(p);
                }
            }
            px.push(if max { m } else { (s / (k * k) as u64) as u16 });
        }
    }
    match GrayImage::new(w, h, px) {
        Ok(i) => i,
        Err(e) => panic!("reduce made a bad image: {e}"),
    }
}

/// A small cache of values built per image size (ray tables, detectors):
/// the `N` most recently used sizes are kept.
pub struct SizeCache<K, T> {
    entries: VecDeque<(K, T)>,
    capacity: usize,
}

impl<K: PartialEq, T> SizeCache<K, T> {
    /// An empty cache of `capacity` entries.
    pub const fn new(capacity: usize) -> Self {
        Self { entries: VecDeque::new(), capacity }
    }

    /// The value of `key`, built by `make` when absent.
    pub fn get_or(&mut self, key: K, make: impl FnOnce() -> T) -> &mut T {
        let at = match self.entries.iter().position(|(k, _)| *k == key) {
            Some(i) => i,
            None => {
                if self.entries.len() >= self.capacity {
                    self.entries.pop_front();
                }
                self.entries.push_back((key, make()));
                self.entries.len() - 1
            }
        };
        &mut self.entries[at].1
    }
}

/// The stripe geometry of [`STRIPE_CALIBRATION`] scaled to `width × height`
/// (built once per size, the 64 most recent kept): what the bead and
/// butt-joint targets measure with; `None` where the scaled calibration
/// gives no geometry.
pub fn stripe_geometry(width: usize, height: usize) -> Option<Arc<StripeGeometry>> {
    type Geometries = SizeCache<(usize, usize), Result<Arc<StripeGeometry>, String>>;
    static GEOMETRY: Mutex<Geometries> = Mutex::new(SizeCache::new(64));
    let mut cache = GEOMETRY.lock().unwrap_or_else(|e| e.into_inner());
    let geo = cache.get_or((width, height), || {
        StripeGeometry::new(&scaled(&reference(STRIPE_CALIBRATION), width, height))
            .map(Arc::new)
            .map_err(|e| e.to_string())
    });
    geo.as_ref().ok().cloned()
}

/// Runs `pass` twice (the second on the scratch the first left warm) and
/// returns the first result; a second result that differs is a finding.
pub fn twice<T: std::fmt::Debug, E: std::fmt::Display>(mut pass: impl FnMut() -> Result<T, E>) -> Result<T, E> {
    let first = pass();
    let second = pass();
    assert_eq!(outcome(&first), outcome(&second), "a second pass on the warm scratch gave another result");
    first
}

/// Bytes per profile point: a tag and two 8-byte values.
pub const POINT_BYTES: usize = 17;

/// Profile points from fuzz bytes, [`POINT_BYTES`] each: tag 0 is a missing
/// point, an odd tag reads the two values as raw `f64` bits (NaN, ∞ and
/// subnormals included), an even tag as two `i32` hundredths of a mm
/// (profiles a sensor could give).
pub fn profile_points(data: &[u8]) -> Vec<Option<[f64; 2]>> {
    data.chunks_exact(POINT_BYTES)
        .map(|c| {
            let a: [u8; 8] = [c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8]];
            let b: [u8; 8] = [c[9], c[10], c[11], c[12], c[13], c[14], c[15], c[16]];
            match c[0] {
                0 => None,
                t if t % 2 == 1 => Some([f64::from_le_bytes(a), f64::from_le_bytes(b)]),
                _ => {
                    let x = i32::from_le_bytes([a[0], a[1], a[2], a[3]]);
                    let z = i32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                    Some([f64::from(x) / 100.0, f64::from(z) / 100.0])
                }
            }
        })
        .collect()
}

/// The input bytes of a profile for [`profile_points`] (hundredths of a mm).
pub fn encode_profile(points: &[Option<[f64; 2]>]) -> Vec<u8> {
    let mut out = Vec::with_capacity(points.len() * POINT_BYTES);
    for p in points {
        match p {
            None => out.extend([0u8; POINT_BYTES]),
            Some([x, z]) => {
                out.push(2);
                for v in [x, z] {
                    out.extend(((v * 100.0).round() as i32).to_le_bytes());
                    out.extend([0u8; 4]);
                }
            }
        }
    }
    out
}

/// The outcome of a pipeline call in a form two runs can be compared by:
/// `Debug` prints every `f64` exactly and NaN alike.
pub fn outcome<T: std::fmt::Debug, E: std::fmt::Display>(r: &Result<T, E>) -> String {
    match r {
        Ok(v) => format!("ok {v:?}"),
        Err(e) => format!("error {e}"),
    }
}
