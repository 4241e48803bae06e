//! A capture whose header claims a huge image is refused before its pixel
//! buffer is allocated: dhat's heap profiler, in testing mode, measures the
//! largest heap the decoder reached. One test in this file: the profiler's
//! figures are process-wide.

use std::io::Cursor;
use std::path::Path;

use weldsight_data::capture::decode_image_bytes;

#[global_allocator]
static ALLOCATOR: dhat::Alloc = dhat::Alloc;

type TestResult = Result<(), Box<dyn std::error::Error>>;

/// CRC-32 of PNG chunks (ISO 3309), bit by bit.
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

/// A valid 8-bit grey PNG whose IHDR is rewritten to claim `w`x`h` pixels
/// (CRC recomputed); its pixel data is a 4x4 image's.
fn png_claiming(w: u32, h: u32) -> image::ImageResult<Vec<u8>> {
    let small = image::GrayImage::from_pixel(4, 4, image::Luma([7]));
    let mut out = Cursor::new(Vec::new());
    image::DynamicImage::ImageLuma8(small).write_to(&mut out, image::ImageFormat::Png)?;
    let mut png = out.into_inner();
    png.splice(16..24, w.to_be_bytes().into_iter().chain(h.to_be_bytes()));
    let crc = crc32(png.get(12..29).unwrap_or_default());
    png.splice(29..33, crc.to_be_bytes());
    Ok(png)
}

#[test]
fn a_20000_square_png_header_is_refused_without_allocating_its_pixels() -> TestResult {
    let _profiler = dhat::Profiler::builder().testing().build();
    assert_eq!(crc32(b"123456789"), 0xCBF4_3926, "the published CRC-32 check value");
    let png = png_claiming(20_000, 20_000)?;
    let before = dhat::HeapStats::get();
    let r = decode_image_bytes(&png, Path::new("huge.png"));
    let after = dhat::HeapStats::get();
    let e = r.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("huge.png") && e.contains("MAX_IMAGE_SIDE_PX"), "{e}");
    // The 400 MB buffer of 20000² grey pixels was once allocated first.
    let peak = after.max_bytes.saturating_sub(before.curr_bytes);
    assert!(peak < 16 << 20, "decoding the header reached {peak} bytes of heap");
    Ok(())
}
