//! A minimal PNG encoder (8-bit RGB, one zlib-compressed IDAT chunk) and the atomic write
//! of a canvas as a PNG file.

use super::canvas::Canvas;
use crate::io::atomic::write_atomic;
use crate::io::OutputError;
use std::io::{self, Write};
use std::path::Path;

pub(super) fn crc32(chunks: &[&[u8]]) -> u32 {
    pub(super) static TABLE: std::sync::OnceLock<[u32; 256]> = std::sync::OnceLock::new();
    let table = TABLE.get_or_init(|| {
        let mut t = [0u32; 256];
        for (n, e) in t.iter_mut().enumerate() {
            let mut c = n as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xedb8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
            *e = c;
        }
        t
    });
    let mut c = 0xffff_ffffu32;
    for chunk in chunks {
        for &b in *chunk {
            c = table[((c ^ b as u32) & 0xff) as usize] ^ (c >> 8);
        }
    }
    c ^ 0xffff_ffff
}

pub(super) fn write_chunk(w: &mut dyn Write, kind: &[u8; 4], data: &[u8]) -> io::Result<()> {
    w.write_all(&(data.len() as u32).to_be_bytes())?;
    w.write_all(kind)?;
    w.write_all(data)?;
    w.write_all(&crc32(&[kind, data]).to_be_bytes())
}

/// Encodes an 8-bit RGB image as PNG.
pub(super) fn encode_png(w: &mut dyn Write, width: u32, height: u32, rgb: &[u8]) -> io::Result<()> {
    w.write_all(b"\x89PNG\r\n\x1a\n")?;
    let mut ihdr = Vec::with_capacity(13);
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]); // 8 bit, truecolour, deflate, no filter, no interlace
    write_chunk(w, b"IHDR", &ihdr)?;
    let stride = width as usize * 3;
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    for row in rgb.chunks_exact(stride) {
        z.write_all(&[0])?; // filter type "None"
        z.write_all(row)?;
    }
    write_chunk(w, b"IDAT", &z.finish()?)?;
    write_chunk(w, b"IEND", &[])
}

pub(super) fn save(path: &Path, canvas: &Canvas) -> Result<(), OutputError> {
    write_atomic(path, |w| {
        encode_png(w, canvas.w as u32, canvas.h as u32, &canvas.px)
    })
}
