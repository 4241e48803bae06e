//! The capture decoder (`data::capture::decode_image_bytes`) on arbitrary
//! bytes: PNG, TIFF, BMP or JPEG guessed from the content. It must return a
//! grey image or an error naming the file, never panic or run out of memory.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    if let Ok(img) = data::capture::decode_image_bytes(bytes, Path::new("fuzz.png")) {
        assert!(img.width() > 0 && img.height() > 0, "an image of {}x{} was accepted", img.width(), img.height());
        assert_eq!(img.data().len(), img.width() * img.height(), "pixel count differs from the size");
    }
});
