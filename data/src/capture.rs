//! Captures (FORMATS.md §2): one image file, PNG (8 or 16 bit), TIFF, BMP or
//! JPEG, decoded to a full-scale `u16` grey image, plus an optional JSON
//! sidecar `<stem>.json` with the capture's kind, calibration, light source,
//! frame order and ground truth.
//!
//! Colour is converted to grey with OpenCV's `cvtColor(RGB2GRAY)` weights and
//! its 14-bit fixed-point rounding, `Y = 0.299 R + 0.587 G + 0.114 B`, alpha
//! dropped; 8-bit samples are converted in 8 bits (so the result equals
//! OpenCV's) and widened ×257, 16-bit samples are kept at 16 bits.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use features::camera::{MAX_IMAGE_PIXELS, MAX_IMAGE_SIDE_PX, RigidTransform};
use features::image::GrayImage;
use image::{DynamicImage, ImageDecoder, ImageFormat, ImageReader};
use serde::{Deserialize, Serialize};

use crate::error::write_file;
use crate::{DataError, Result};

/// Extensions (lower case) of the image files weldsight reads.
pub const IMAGE_EXTENSIONS: [&str; 6] = ["png", "tif", "tiff", "bmp", "jpg", "jpeg"];

/// OpenCV's fixed-point grey weight of red (`0.299 · 2^14`).
const R2Y: u32 = 4899;
/// OpenCV's fixed-point grey weight of green (`0.587 · 2^14`).
const G2Y: u32 = 9617;
/// OpenCV's fixed-point grey weight of blue (`0.114 · 2^14`).
const B2Y: u32 = 1868;
/// Fixed-point shift of the grey weights.
const YUV_SHIFT: u32 = 14;

/// Most bytes the decoder may allocate for one image's pixels: the pixel
/// budget ([`MAX_IMAGE_PIXELS`]) at 8 bytes a pixel (16-bit RGBA), 512 MiB.
pub const MAX_DECODE_BYTES: u64 = MAX_IMAGE_PIXELS * 8;

/// The decoder's limits: checked against the header, before any pixel
/// buffer is allocated.
fn decode_limits() -> image::Limits {
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE_PX);
    limits.max_image_height = Some(MAX_IMAGE_SIDE_PX);
    limits.max_alloc = Some(MAX_DECODE_BYTES);
    limits
}

/// The sentence of a refused oversized image.
fn over_limit(what: &str) -> String {
    format!(
        "{what}; weldsight decodes at most {MAX_IMAGE_SIDE_PX} px a side (MAX_IMAGE_SIDE_PX), \
         {MAX_IMAGE_PIXELS} px in all (MAX_IMAGE_PIXELS) and {MAX_DECODE_BYTES} bytes of pixels (MAX_DECODE_BYTES)"
    )
}

fn decode_error(e: image::ImageError, origin: &Path) -> DataError {
    match e {
        image::ImageError::Limits(l) => DataError::decode(origin, over_limit(&l.to_string())),
        other => DataError::decode(origin, other.to_string()),
    }
}

/// What a capture shows, which decides the inspection method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// A laser stripe over a joint before welding.
    ButtJoint,
    /// A laser stripe over a finished bead.
    Bead,
    /// A resistance spot weld under diffuse light.
    Nugget,
    /// A frame of the narrow-butt sensor.
    NarrowButt,
    /// A frame of the multi-layer / multi-pass sensor.
    Multipass,
}

impl Kind {
    /// Every kind, in the order of FORMATS.md.
    pub const ALL: [Kind; 5] = [Kind::ButtJoint, Kind::Bead, Kind::Nugget, Kind::NarrowButt, Kind::Multipass];

    /// The name used in sidecars and on the command line, e.g. `butt-joint`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Kind::ButtJoint => "butt-joint",
            Kind::Bead => "bead",
            Kind::Nugget => "nugget",
            Kind::NarrowButt => "narrow-butt",
            Kind::Multipass => "multipass",
        }
    }
}

named_values!(Kind, "kind");

/// The JSON sidecar of a capture. Unknown keys are ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sidecar {
    /// What the capture shows.
    pub kind: Kind,
    /// Calibration file, relative to the sidecar's directory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<String>,
    /// Which light source lit the frame (`usls`, `laser`, `dls-left`, ...).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub light: Option<String>,
    /// Frame number in a stream.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sequence: Option<u64>,
    /// Frame time in microseconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timestamp_us: Option<u64>,
    /// The robot's (or the sensor mount's) `base_from_tool` when the frame
    /// was taken (FORMATS.md §2, §5); with the calibration's
    /// `tool_from_camera` it places the camera in the base frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_pose: Option<RigidTransform>,
    /// The stage's displacement `[lx, ly]` (mm, tool frame) when a
    /// narrow-butt frame was taken, as a stream's `stage.csv` row gives it
    /// (FORMATS.md §2): what places a station's groove point on the path.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stage_mm: Option<[f64; 2]>,
    /// Ground truth when known; keys by kind (FORMATS.md §2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<serde_json::Value>,
}

pub use crate::truth::{
    BeadTruth, EllipseTruth, JointTruth, MultipassTruth, NarrowButtTruth, NuggetTruth, Truth, TruthObject,
};

impl Sidecar {
    /// A sidecar with only the kind set.
    pub fn new(kind: Kind) -> Self {
        Self {
            kind,
            calibration: None,
            light: None,
            sequence: None,
            timestamp_us: None,
            robot_pose: None,
            stage_mm: None,
            truth: None,
        }
    }

    /// The bead ground truth; `None` if absent or malformed. Prefer
    /// [`Sidecar::truth_as`], which tells the two apart.
    pub fn bead_truth(&self) -> Option<BeadTruth> {
        self.truth.as_ref().and_then(|t| BeadTruth::from_value(t).ok())
    }

    /// The butt-joint ground truth; `None` if absent or malformed. Prefer
    /// [`Sidecar::truth_as`], which tells the two apart.
    pub fn joint_truth(&self) -> Option<JointTruth> {
        self.truth.as_ref().and_then(|t| JointTruth::from_value(t).ok())
    }

    /// The typed ground truth: `Ok(None)` when the sidecar has none, an error
    /// naming `origin` (the sidecar) and the key when it is malformed, or when
    /// the sidecar's kind is not the truth's (a `bead` truth asked of a
    /// `butt-joint` capture).
    pub fn truth_as<T: Truth>(&self, origin: &Path) -> Result<Option<T>> {
        let Some(t) = self.truth.as_ref().filter(|t| !t.is_null()) else {
            return Ok(None);
        };
        if self.kind != T::KIND {
            return Err(DataError::sidecar(
                origin,
                format!("the capture is a `{}`; expected a `{}` capture with its truth", self.kind, T::KIND),
            ));
        }
        T::from_value(t).map(Some).map_err(|e| DataError::sidecar(origin, e))
    }
}

/// The typed ground truth of an image's capture: `Ok(None)` when it has no
/// sidecar or its sidecar no truth; an error naming the sidecar and the key
/// when the truth is malformed or of another kind ([`Sidecar::truth_as`]).
pub fn load_truth<T: Truth>(image: &Path) -> Result<Option<T>> {
    match load_sidecar(image)? {
        Some(s) => s.truth_as(&sidecar_path(image)),
        None => Ok(None),
    }
}

/// The sidecar of an image: `<dir>/<stem>.json`.
pub fn sidecar_path(image: &Path) -> PathBuf {
    image.with_extension("json")
}

/// Parses sidecar JSON; `origin` names the sidecar in errors. The kind is
/// checked first so that an unknown kind is reported by name; a value of the
/// wrong type is reported with its key, and so is a `truth` that does not
/// follow its kind's schema ([`crate::truth`]).
pub fn parse_sidecar(text: &str, origin: &Path) -> Result<Sidecar> {
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| DataError::parse(origin, e.to_string()))?;
    let serde_json::Value::Object(map) = value else {
        return Err(DataError::sidecar(origin, "expected a JSON object"));
    };
    let kind = match map.get("kind") {
        Some(serde_json::Value::String(s)) => s.parse::<Kind>().map_err(|e| DataError::sidecar(origin, e))?,
        Some(other) => {
            return Err(DataError::sidecar(origin, format!("`kind` must be a string, got {other}")));
        }
        None => {
            return Err(DataError::sidecar(
                origin,
                format!("missing `kind`; expected one of {}", Kind::ALL.map(|k| k.as_str()).join(", ")),
            ));
        }
    };
    fn field<T: serde::de::DeserializeOwned>(
        map: &serde_json::Map<String, serde_json::Value>,
        key: &str,
        origin: &Path,
    ) -> Result<Option<T>> {
        match map.get(key) {
            None | Some(serde_json::Value::Null) => Ok(None),
            Some(v) => T::deserialize(v).map(Some).map_err(|e| DataError::sidecar(origin, format!("key `{key}`: {e}"))),
        }
    }
    let robot_pose: Option<RigidTransform> = field(&map, "robot_pose", origin)?;
    if let Some(pose) = &robot_pose {
        pose.validate("robot_pose").map_err(|e| DataError::sidecar(origin, e.to_string()))?;
    }
    let truth = map.get("truth").filter(|v| !v.is_null()).cloned();
    if let Some(t) = &truth {
        crate::truth::check(kind, t).map_err(|e| DataError::sidecar(origin, e))?;
    }
    Ok(Sidecar {
        kind,
        calibration: field(&map, "calibration", origin)?,
        light: field(&map, "light", origin)?,
        sequence: field(&map, "sequence", origin)?,
        timestamp_us: field(&map, "timestamp_us", origin)?,
        robot_pose,
        stage_mm: field(&map, "stage_mm", origin)?,
        truth,
    })
}

/// Loads the sidecar of an image; `Ok(None)` when there is no sidecar file.
pub fn load_sidecar(image: &Path) -> Result<Option<Sidecar>> {
    let path = sidecar_path(image);
    match std::fs::read_to_string(&path) {
        Ok(text) => parse_sidecar(&text, &path).map(Some),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(DataError::io(&path, e)),
    }
}

/// Writes the sidecar of an image as pretty JSON, creating missing parent
/// directories.
pub fn save_sidecar(image: &Path, s: &Sidecar) -> Result<()> {
    let path = sidecar_path(image);
    let mut text = serde_json::to_string_pretty(s).map_err(|e| DataError::parse(&path, e.to_string()))?;
    text.push('\n');
    write_file(&path, text.as_bytes())
}

/// The sidecar's calibration file, resolved relative to the sidecar's
/// directory; `None` when the sidecar names none.
pub fn calibration_path(image: &Path, s: &Sidecar) -> Option<PathBuf> {
    let name = s.calibration.as_deref()?;
    let sidecar = sidecar_path(image);
    Some(match sidecar.parent() {
        Some(dir) => dir.join(name),
        None => PathBuf::from(name),
    })
}

/// Reads and decodes an image file to grey (see the module doc).
pub fn decode_image(path: &Path) -> Result<GrayImage> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    decode_image_bytes(&bytes, path)
}

/// Decodes an encoded image (format guessed from its content) to grey;
/// `origin` names the file in errors. The size in the header is checked
/// against [`MAX_IMAGE_SIDE_PX`], [`MAX_IMAGE_PIXELS`] and
/// [`MAX_DECODE_BYTES`] before any pixel buffer is allocated.
pub fn decode_image_bytes(bytes: &[u8], origin: &Path) -> Result<GrayImage> {
    if bytes.is_empty() {
        return Err(DataError::decode(origin, "the file is empty"));
    }
    let reader = || {
        ImageReader::new(Cursor::new(bytes)).with_guessed_format().map_err(|e| DataError::decode(origin, e.to_string()))
    };
    let mut probe = reader()?;
    if probe.format().is_none() {
        return Err(DataError::decode(origin, "unknown image format; expected PNG, TIFF, BMP or JPEG"));
    }
    // The size from the header alone, so that the error can state it; the
    // decoder's own limits below refuse it again.
    let mut header_only = image::Limits::default();
    header_only.max_alloc = Some(MAX_DECODE_BYTES);
    probe.limits(header_only);
    let (w, h) = probe.into_dimensions().map_err(|e| decode_error(e, origin))?;
    if w > MAX_IMAGE_SIDE_PX || h > MAX_IMAGE_SIDE_PX || u64::from(w) * u64::from(h) > MAX_IMAGE_PIXELS {
        return Err(DataError::decode(origin, over_limit(&format!("the image is {w}x{h} px"))));
    }
    let mut reader = reader()?;
    reader.limits(decode_limits());
    let decoder = reader.into_decoder().map_err(|e| decode_error(e, origin))?;
    let (w, h) = decoder.dimensions();
    let pixels = u64::from(w) * u64::from(h);
    if w > MAX_IMAGE_SIDE_PX || h > MAX_IMAGE_SIDE_PX || pixels > MAX_IMAGE_PIXELS {
        return Err(DataError::decode(origin, over_limit(&format!("the image is {w}x{h} px"))));
    }
    if decoder.total_bytes() > MAX_DECODE_BYTES {
        let what = format!("the image is {w}x{h} px of {} bytes", decoder.total_bytes());
        return Err(DataError::decode(origin, over_limit(&what)));
    }
    let img = DynamicImage::from_decoder(decoder).map_err(|e| decode_error(e, origin))?;
    to_gray(img, origin)
}

/// OpenCV's RGB → grey on integer samples, with rounding.
fn rgb_to_gray(r: u16, g: u16, b: u16) -> u16 {
    let y = (R2Y * u32::from(r) + G2Y * u32::from(g) + B2Y * u32::from(b) + (1 << (YUV_SHIFT - 1))) >> YUV_SHIFT;
    u16::try_from(y).unwrap_or(u16::MAX)
}

fn to_gray(img: DynamicImage, origin: &Path) -> Result<GrayImage> {
    let (width, height) = (img.width() as usize, img.height() as usize);
    if width == 0 || height == 0 {
        return Err(DataError::decode(origin, "image has no pixels"));
    }
    let widen = |p: u16| p * 257;
    let data: Vec<u16> = match img {
        DynamicImage::ImageLuma8(b) => b.as_raw().iter().map(|&p| widen(u16::from(p))).collect(),
        DynamicImage::ImageLumaA8(b) => b.pixels().map(|p| widen(u16::from(p.0[0]))).collect(),
        DynamicImage::ImageRgb8(b) => b
            .pixels()
            .map(|p| {
                let [r, g, bl] = p.0.map(u16::from);
                widen(rgb_to_gray(r, g, bl))
            })
            .collect(),
        DynamicImage::ImageRgba8(b) => b
            .pixels()
            .map(|p| {
                let [r, g, bl, _] = p.0.map(u16::from);
                widen(rgb_to_gray(r, g, bl))
            })
            .collect(),
        DynamicImage::ImageLuma16(b) => b.into_raw(),
        DynamicImage::ImageLumaA16(b) => b.pixels().map(|p| p.0[0]).collect(),
        other => other
            .to_rgb16()
            .pixels()
            .map(|p| {
                let [r, g, bl] = p.0;
                rgb_to_gray(r, g, bl)
            })
            .collect(),
    };
    GrayImage::new(width, height, data).map_err(|e| DataError::decode(origin, e.to_string()))
}

/// A decoded capture with its sidecar.
#[derive(Debug, Clone, PartialEq)]
pub struct Capture {
    /// The image file.
    pub path: PathBuf,
    /// The image, grey at full 16-bit scale.
    pub image: GrayImage,
    /// The sidecar, when the capture has one.
    pub sidecar: Option<Sidecar>,
}

/// Decodes an image file and loads its sidecar, if any.
pub fn load_capture(path: &Path) -> Result<Capture> {
    let image = decode_image(path)?;
    let sidecar = load_sidecar(path)?;
    Ok(Capture { path: path.to_path_buf(), image, sidecar })
}

fn dims(img: &GrayImage, path: &Path) -> Result<(u32, u32)> {
    match (u32::try_from(img.width()), u32::try_from(img.height())) {
        (Ok(w), Ok(h)) => Ok((w, h)),
        _ => Err(DataError::encode(path, format!("image {}x{} is too large to encode", img.width(), img.height()))),
    }
}

fn encode_buffer<P, C>(buf: &image::ImageBuffer<P, C>, format: ImageFormat, path: &Path) -> Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    let mut out = Cursor::new(Vec::new());
    buf.write_to(&mut out, format).map_err(|e| DataError::encode(path, e.to_string()))?;
    write_file(path, out.get_ref())
}

/// Writes an 8-bit grey PNG (pixels narrowed with rounding), creating missing
/// parent directories.
pub fn save_png8(img: &GrayImage, path: &Path) -> Result<()> {
    let (w, h) = dims(img, path)?;
    let buf = image::GrayImage::from_raw(w, h, img.to_u8())
        .ok_or_else(|| DataError::encode(path, "pixel count does not match the size"))?;
    encode_buffer(&buf, ImageFormat::Png, path)
}

/// Writes a 16-bit grey PNG, creating missing parent directories.
pub fn save_png16(img: &GrayImage, path: &Path) -> Result<()> {
    let (w, h) = dims(img, path)?;
    let buf = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(w, h, img.data().to_vec())
        .ok_or_else(|| DataError::encode(path, "pixel count does not match the size"))?;
    encode_buffer(&buf, ImageFormat::Png, path)
}

/// Writes an 8-bit grey baseline JPEG; `quality` is clamped to 1..=100.
/// Creates missing parent directories.
pub fn save_jpeg(img: &GrayImage, path: &Path, quality: u8) -> Result<()> {
    let (w, h) = dims(img, path)?;
    let pixels = img.to_u8();
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality.clamp(1, 100))
        .encode(&pixels, w, h, image::ExtendedColorType::L8)
        .map_err(|e| DataError::encode(path, e.to_string()))?;
    write_file(path, &out)
}

/// Whether a path has an image extension weldsight reads (case-insensitive).
pub fn is_image_path(p: &Path) -> bool {
    p.extension().and_then(|e| e.to_str()).is_some_and(|e| IMAGE_EXTENSIONS.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

/// Image files of a directory (non-recursive), sorted by name.
pub(crate) fn images_in_dir(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))?;
    let mut files = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| DataError::io(dir, e))?.path();
        if is_image_path(&path) && path.is_file() {
            files.push(path);
        }
    }
    files.sort_by(|a, b| a.file_name().cmp(&b.file_name()));
    Ok(files)
}

/// Expands command-line inputs to capture files: files are kept as given, in
/// order; a directory expands to its image files (non-recursive, sorted by
/// name). A path that does not exist is an `Io` error; a directory without
/// images is a `Dataset` error.
pub fn collect_captures(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for input in inputs {
        let meta = std::fs::metadata(input).map_err(|e| DataError::io(input, e))?;
        if meta.is_dir() {
            let files = images_in_dir(input)?;
            if files.is_empty() {
                return Err(DataError::dataset(
                    input,
                    format!("directory has no image files; expected files ending in .{}", IMAGE_EXTENSIONS.join(", .")),
                ));
            }
            out.extend(files);
        } else {
            out.push(input.clone());
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    type TestResult = std::result::Result<(), Box<dyn std::error::Error>>;

    fn temp_dir(tag: &str) -> std::io::Result<PathBuf> {
        crate::test_util::temp_dir(&format!("capture-{tag}"))
    }

    fn gradient8(w: u32, h: u32) -> image::GrayImage {
        image::GrayImage::from_fn(w, h, |x, y| image::Luma([((x * 7 + y * 13) % 256) as u8]))
    }

    fn bytes_of(img: DynamicImage, format: ImageFormat) -> image::ImageResult<Vec<u8>> {
        let mut out = Cursor::new(Vec::new());
        img.write_to(&mut out, format)?;
        Ok(out.into_inner())
    }

    #[test]
    fn capture_decodes_8_and_16_bit_png() -> TestResult {
        let src = gradient8(9, 5);
        let bytes = bytes_of(DynamicImage::ImageLuma8(src.clone()), ImageFormat::Png)?;
        let img = decode_image_bytes(&bytes, Path::new("a.png"))?;
        assert_eq!((img.width(), img.height()), (9, 5));
        let want: Vec<u16> = src.as_raw().iter().map(|&p| u16::from(p) * 257).collect();
        assert_eq!(img.data(), want.as_slice());
        assert_eq!(img.to_u8(), src.as_raw().clone());

        let src16 = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(7, 3, |x, y| {
            image::Luma([(x * 9001 + y * 123 + 1) as u16])
        });
        let bytes = bytes_of(DynamicImage::ImageLuma16(src16.clone()), ImageFormat::Png)?;
        let img = decode_image_bytes(&bytes, Path::new("b.png"))?;
        assert_eq!(img.data(), src16.as_raw().as_slice());
        Ok(())
    }

    #[test]
    fn capture_converts_colour_with_opencv_weights() -> TestResult {
        // 0.299·200 + 0.587·100 + 0.114·50 = 124.2 → 124; pure channels 76, 150, 29.
        let colours = [[200u8, 100, 50], [255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255]];
        let want8 = [124u16, 76, 150, 29, 255];
        let rgb =
            image::RgbImage::from_fn(5, 1, |x, _| image::Rgb(colours.get(x as usize).copied().unwrap_or_default()));
        let bytes = bytes_of(DynamicImage::ImageRgb8(rgb.clone()), ImageFormat::Png)?;
        let img = decode_image_bytes(&bytes, Path::new("rgb.png"))?;
        let want: Vec<u16> = want8.iter().map(|v| v * 257).collect();
        assert_eq!(img.data(), want.as_slice());

        let rgba = DynamicImage::ImageRgb8(rgb).to_rgba8();
        let mut rgba = rgba;
        for p in rgba.pixels_mut() {
            p.0[3] = 10; // alpha is dropped, not composited
        }
        let bytes = bytes_of(DynamicImage::ImageRgba8(rgba), ImageFormat::Png)?;
        let img = decode_image_bytes(&bytes, Path::new("rgba.png"))?;
        assert_eq!(img.data(), want.as_slice());

        let rgb16 =
            image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::from_pixel(2, 2, image::Rgb([51400, 25700, 12850]));
        let bytes = bytes_of(DynamicImage::ImageRgb16(rgb16), ImageFormat::Png)?;
        let img = decode_image_bytes(&bytes, Path::new("rgb16.png"))?;
        let y = 0.299 * 51400.0 + 0.587 * 25700.0 + 0.114 * 12850.0;
        assert!(img.data().iter().all(|&p| (f64::from(p) - y).abs() <= 1.0), "{:?}", img.data());
        Ok(())
    }

    #[test]
    fn capture_decodes_bmp_jpeg_tiff() -> TestResult {
        let src = gradient8(16, 8);
        let rgb = DynamicImage::ImageLuma8(src.clone()).to_rgb8();
        let bmp = bytes_of(DynamicImage::ImageRgb8(rgb), ImageFormat::Bmp)?;
        let img = decode_image_bytes(&bmp, Path::new("a.bmp"))?;
        assert_eq!(img.to_u8(), src.as_raw().clone());

        let tiff = bytes_of(DynamicImage::ImageLuma8(src.clone()), ImageFormat::Tiff)?;
        let img = decode_image_bytes(&tiff, Path::new("a.tif"))?;
        assert_eq!(img.to_u8(), src.as_raw().clone());

        let flat = image::GrayImage::from_pixel(16, 16, image::Luma([100]));
        let jpeg = bytes_of(DynamicImage::ImageLuma8(flat), ImageFormat::Jpeg)?;
        let img = decode_image_bytes(&jpeg, Path::new("a.jpg"))?;
        assert_eq!((img.width(), img.height()), (16, 16));
        assert!(img.to_u8().iter().all(|&p| p.abs_diff(100) <= 2));
        Ok(())
    }

    #[test]
    fn capture_bad_files_give_decode_errors_naming_the_path() -> TestResult {
        let dir = temp_dir("bad")?;
        let png = bytes_of(DynamicImage::ImageLuma8(gradient8(64, 64)), ImageFormat::Png)?;
        let truncated = dir.join("truncated.png");
        std::fs::write(&truncated, png.get(..png.len() / 2).unwrap_or_default())?;
        let empty = dir.join("empty.png");
        std::fs::write(&empty, b"")?;
        let junk = dir.join("junk.png");
        std::fs::write(&junk, b"this is not an image at all")?;
        for path in [&truncated, &empty, &junk] {
            match decode_image(path) {
                Err(e @ DataError::Decode { .. }) => {
                    assert!(e.to_string().contains(&path.display().to_string()), "{e}");
                }
                other => {
                    return Err(format!("{}: expected Decode, got {other:?}", path.display()).into());
                }
            }
        }
        assert!(matches!(decode_image(&dir.join("none.png")), Err(DataError::Io { .. })));
        let e = to_gray(DynamicImage::new_luma8(0, 0), Path::new("zero.png")).err().map(|e| e.to_string());
        assert_eq!(e.as_deref(), Some("cannot decode image zero.png: image has no pixels"));
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    /// A PNG of `w`x`h` 8-bit grey pixels: a real one's bytes with the size
    /// in its IHDR replaced (and the chunk's CRC recomputed), so the header is
    /// valid and the pixel data far too short.
    pub(crate) fn png_claiming(w: u32, h: u32) -> image::ImageResult<Vec<u8>> {
        let mut png = bytes_of(DynamicImage::ImageLuma8(gradient8(4, 4)), ImageFormat::Png)?;
        // Signature (8), IHDR length (4) and type (4), then width and height.
        png.splice(16..24, w.to_be_bytes().into_iter().chain(h.to_be_bytes()));
        let crc = crc32(png.get(12..29).unwrap_or_default());
        png.splice(29..33, crc.to_be_bytes());
        Ok(png)
    }

    /// CRC-32 (ISO 3309, as in PNG), bit by bit.
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = u32::MAX;
        for &b in bytes {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 == 1 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            }
        }
        !c
    }

    #[test]
    fn capture_png_crc_matches_the_published_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn capture_oversized_headers_are_refused_naming_the_limit() -> TestResult {
        for (w, h) in [(20_000, 20_000), (16_385, 1), (16_384, 8_192)] {
            let e = decode_image_bytes(&png_claiming(w, h)?, Path::new("big.png")).err().map(|e| e.to_string());
            let e = e.unwrap_or_default();
            assert!(e.starts_with("cannot decode image big.png: "), "{e}");
            assert!(e.contains("MAX_IMAGE_SIDE_PX") && e.contains("16384"), "{w}x{h}: {e}");
            assert!(e.contains(&format!("the image is {w}x{h} px")), "{e}");
        }
        // Within the limits, the short pixel data is the error.
        let e = decode_image_bytes(&png_claiming(64, 64)?, Path::new("short.png")).err().map(|e| e.to_string());
        assert!(e.as_deref().is_some_and(|e| e.contains("short.png") && !e.contains("MAX_IMAGE")), "{e:?}");
        Ok(())
    }

    #[test]
    fn capture_save_round_trips() -> TestResult {
        let dir = temp_dir("save")?;
        let data: Vec<u16> = (0..60u16).map(|i| i * 1000 + 7).collect();
        let img = GrayImage::new(10, 6, data)?;
        let p16 = dir.join("deep/x16.png");
        save_png16(&img, &p16)?;
        assert_eq!(decode_image(&p16)?, img);
        let p8 = dir.join("x8.PNG");
        save_png8(&img, &p8)?;
        assert_eq!(decode_image(&p8)?.to_u8(), img.to_u8());
        let flat = GrayImage::new(8, 8, vec![30000; 64])?;
        let pj = dir.join("x.jpeg");
        save_jpeg(&flat, &pj, 95)?;
        let back = decode_image(&pj)?;
        assert!(back.to_u8().iter().zip(flat.to_u8()).all(|(a, b)| a.abs_diff(b) <= 2));
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    #[test]
    fn capture_sidecar_kinds_and_unknown_keys() -> TestResult {
        for k in Kind::ALL {
            assert_eq!(k.as_str().parse::<Kind>(), Ok(k));
            assert_eq!(serde_json::to_string(&k)?, format!("\"{}\"", k.as_str()));
        }
        let origin = Path::new("dir/c.json");
        let e = parse_sidecar(r#"{"kind": "foo"}"#, origin).err().map(|e| e.to_string());
        assert_eq!(
            e.as_deref(),
            Some(
                "sidecar dir/c.json: unknown kind `foo`; expected one of butt-joint, bead, \
                 nugget, narrow-butt, multipass"
            )
        );
        let e = parse_sidecar(r#"{"light": "laser"}"#, origin).err().map(|e| e.to_string());
        assert!(e.as_deref().unwrap_or_default().contains("missing `kind`"), "{e:?}");
        let e = parse_sidecar(r#"{"kind": "bead", "sequence": "x"}"#, origin).err().map(|e| e.to_string());
        assert!(e.as_deref().unwrap_or_default().contains("`sequence`"), "{e:?}");
        let e = parse_sidecar(r#"{"kind": "narrow-butt", "stage_mm": [1.5]}"#, origin).err().map(|e| e.to_string());
        assert!(e.as_deref().unwrap_or_default().contains("`stage_mm`"), "{e:?}");
        let s = parse_sidecar(r#"{"kind": "narrow-butt", "stage_mm": [1.5, -0.25]}"#, origin)?;
        assert_eq!(s.stage_mm, Some([1.5, -0.25]));
        assert!(matches!(parse_sidecar("{", origin), Err(DataError::Parse { .. })));

        let s = parse_sidecar(
            r#"{"kind": "bead", "calibration": "calib.toml", "light": "laser", "sequence": 17,
                "timestamp_us": 1700000000000000, "future": {"x": 1}, "calibration_v2": 3,
                "truth": {"width_mm": 8.02, "height_mm": 0.97, "toe_px": [1, 2]}}"#,
            origin,
        )?;
        assert_eq!(s.kind, Kind::Bead);
        assert_eq!(s.sequence, Some(17));
        assert_eq!(s.timestamp_us, Some(1_700_000_000_000_000));
        assert_eq!(s.bead_truth(), Some(BeadTruth { width_mm: 8.02, height_mm: 0.97 }));
        assert_eq!(s.joint_truth(), None);
        let image = Path::new("dir/c.png");
        assert_eq!(calibration_path(image, &s), Some(PathBuf::from("dir/calib.toml")));
        assert_eq!(calibration_path(Path::new("c.png"), &s), Some(PathBuf::from("calib.toml")));
        assert_eq!(calibration_path(image, &Sidecar::new(Kind::Bead)), None);
        Ok(())
    }

    #[test]
    fn capture_sidecar_truth_of_the_wrong_type_is_an_error_naming_file_and_key() -> TestResult {
        let origin = Path::new("dir/c.json");
        for (text, key) in [
            (r#"{"kind": "bead", "truth": [1, 2]}"#, "`truth` must be a JSON object"),
            (r#"{"kind": "bead", "truth": {"width_mm": [1, 2], "height_mm": 1}}"#, "`truth.width_mm`"),
            (r#"{"kind": "bead", "truth": {"width_mm": 8.0}}"#, "`truth.height_mm` is missing"),
            (
                r#"{"kind": "butt-joint", "truth": {"misalignment_mm": "1", "gap_mm": 0, "label": "aligned"}}"#,
                "`truth.misalignment_mm`",
            ),
            (r#"{"kind": "nugget", "truth": {"failure_mode": 3}}"#, "`truth.failure_mode`"),
            (
                r#"{"kind": "narrow-butt", "truth": {"surface_normal": "up", "surface_d_mm": 1}}"#,
                "`truth.surface_normal`",
            ),
            (r#"{"kind": "multipass", "truth": {"borders_u_px": {}, "borders_mm": []}}"#, "`truth.borders_u_px`"),
        ] {
            let e = parse_sidecar(text, origin).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.starts_with("sidecar dir/c.json: ") && e.contains(key), "{text}: {e}");
        }
        // Absent, null and unknown keys are fine.
        assert_eq!(parse_sidecar(r#"{"kind": "bead", "truth": null}"#, origin)?.truth_as::<BeadTruth>(origin)?, None);
        let s = parse_sidecar(r#"{"kind": "nugget", "truth": {"failure_mode": "crack", "new": [1]}}"#, origin)?;
        let t = s.truth_as::<NuggetTruth>(origin)?.ok_or("no nugget truth")?;
        assert_eq!((t.failure_mode.as_str(), t.outer), ("crack", None));
        // A truth set in code is checked when read; a kind mismatch is named.
        let forged = Sidecar { truth: Some(serde_json::json!({"width_mm": "8"})), ..Sidecar::new(Kind::Bead) };
        let e = forged.truth_as::<BeadTruth>(origin).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("dir/c.json") && e.contains("`truth.width_mm`"), "{e}");
        let e = s.truth_as::<BeadTruth>(origin).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("the capture is a `nugget`; expected a `bead`"), "{e}");
        Ok(())
    }

    #[test]
    fn capture_load_truth_tells_absent_from_malformed() -> TestResult {
        let dir = temp_dir("truth")?;
        let image = dir.join("a.png");
        save_png8(&GrayImage::zeros(2, 2)?, &image)?;
        assert_eq!(load_truth::<BeadTruth>(&image)?, None);
        std::fs::write(sidecar_path(&image), r#"{"kind": "bead", "truth": {"width_mm": 8.5, "height_mm": 1}}"#)?;
        assert_eq!(load_truth::<BeadTruth>(&image)?, Some(BeadTruth { width_mm: 8.5, height_mm: 1.0 }));
        std::fs::write(sidecar_path(&image), r#"{"kind": "bead", "truth": [1, 2]}"#)?;
        let e = load_truth::<BeadTruth>(&image).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains(&sidecar_path(&image).display().to_string()) && e.contains("`truth`"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    #[test]
    fn capture_sidecar_save_load_and_capture() -> TestResult {
        let dir = temp_dir("sidecar")?;
        let image = dir.join("frame.001.png");
        save_png8(&GrayImage::new(3, 2, vec![0, 1000, 2000, 3000, 4000, 65535])?, &image)?;
        assert_eq!(load_sidecar(&image)?, None);
        assert_eq!(load_capture(&image)?.sidecar, None);
        assert_eq!(sidecar_path(&image), dir.join("frame.001.json"));
        let s = Sidecar {
            truth: Some(serde_json::json!({"misalignment_mm": -1.5, "gap_mm": 0.4, "label": "misaligned"})),
            sequence: Some(3),
            ..Sidecar::new(Kind::ButtJoint)
        };
        save_sidecar(&image, &s)?;
        let text = std::fs::read_to_string(sidecar_path(&image))?;
        assert!(text.contains("\"kind\": \"butt-joint\"") && !text.contains("light"), "{text}");
        let cap = load_capture(&image)?;
        assert_eq!(cap.sidecar.as_ref(), Some(&s));
        assert_eq!(cap.image.width(), 3);
        let truth = s.joint_truth().ok_or("no joint truth")?;
        assert_eq!(truth.label, "misaligned");
        assert_eq!(truth.misalignment_mm, -1.5);
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }

    #[test]
    fn capture_collects_inputs() -> TestResult {
        let dir = temp_dir("collect")?;
        let img = GrayImage::zeros(2, 2)?;
        for name in ["b.png", "a.JPG", "c.tiff"] {
            std::fs::write(dir.join(name), b"x")?;
        }
        save_png8(&img, &dir.join("d.bmp.png"))?;
        std::fs::write(dir.join("notes.txt"), b"x")?;
        std::fs::write(dir.join("a.json"), b"{}")?;
        std::fs::create_dir_all(dir.join("sub.png"))?;
        let extra = dir.join("notes.txt");
        let got = collect_captures(&[extra.clone(), dir.clone()])?;
        let want: Vec<PathBuf> =
            [extra, dir.join("a.JPG"), dir.join("b.png"), dir.join("c.tiff"), dir.join("d.bmp.png")]
                .into_iter()
                .collect();
        assert_eq!(got, want);
        assert!(is_image_path(Path::new("x.TIF")) && !is_image_path(Path::new("x.gif")));
        assert!(!is_image_path(Path::new("png")));

        let empty = dir.join("empty");
        std::fs::create_dir_all(&empty)?;
        assert!(matches!(collect_captures(&[empty]), Err(DataError::Dataset { .. })));
        let missing = dir.join("missing.png");
        match collect_captures(std::slice::from_ref(&missing)) {
            Err(e @ DataError::Io { .. }) => {
                assert!(e.to_string().contains(&missing.display().to_string()));
            }
            other => return Err(format!("expected Io, got {other:?}").into()),
        }
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    }
}
