//! A minimal animated-GIF (GIF89a) encoder for the rendered cross-sections: a fixed
//! 256-colour palette (3 bits red, 3 green, 2 blue), LZW-compressed frames, looping forever.

use crate::io::atomic::write_atomic;
use crate::io::OutputError;
use std::collections::HashMap;
use std::path::Path;

/// The palette index of an RGB colour (3-3-2 bits, rounded to the nearest level).
fn index_of(r: u8, g: u8, b: u8) -> u8 {
    let q = |x: u8, levels: u32| ((x as u32 * (levels - 1) + 127) / 255) as u8;
    (q(r, 8) << 5) | (q(g, 8) << 2) | q(b, 4)
}

/// The RGB colour of palette index `i`.
fn colour_of(i: u8) -> [u8; 3] {
    let up = |x: u8, levels: u32| ((x as u32 * 255 + (levels - 1) / 2) / (levels - 1)) as u8;
    [up(i >> 5, 8), up((i >> 2) & 7, 8), up(i & 3, 4)]
}

/// Packs variable-width codes least-significant bit first.
struct Bits {
    out: Vec<u8>,
    acc: u32,
    n: u32,
}

impl Bits {
    fn put(&mut self, code: u16, size: u32) {
        self.acc |= (code as u32) << self.n;
        self.n += size;
        while self.n >= 8 {
            self.out.push(self.acc as u8);
            self.acc >>= 8;
            self.n -= 8;
        }
    }
    fn finish(mut self) -> Vec<u8> {
        if self.n > 0 {
            self.out.push(self.acc as u8);
        }
        self.out
    }
}

/// GIF's LZW of 8-bit indices (minimum code size 8): clear code 256, end code 257, codes up
/// to 12 bits, a clear when the table is full.
pub(crate) fn lzw(indices: &[u8]) -> Vec<u8> {
    const CLEAR: u16 = 256;
    const END: u16 = 257;
    let mut bits = Bits {
        out: Vec::new(),
        acc: 0,
        n: 0,
    };
    let mut table: HashMap<(u16, u8), u16> = HashMap::new();
    let mut size = 9;
    let mut next: u16 = 258;
    bits.put(CLEAR, size);
    let Some((&first, rest)) = indices.split_first() else {
        bits.put(END, size);
        return bits.finish();
    };
    let mut w = first as u16;
    for &k in rest {
        if let Some(&c) = table.get(&(w, k)) {
            w = c;
            continue;
        }
        bits.put(w, size);
        if next == 4096 {
            bits.put(CLEAR, size);
            table.clear();
            size = 9;
            next = 258;
        } else {
            table.insert((w, k), next);
            next += 1;
            if next as u32 > (1 << size) && size < 12 {
                size += 1;
            }
        }
        w = k as u16;
    }
    bits.put(w, size);
    if next < 4096 && (next as u32 + 1) > (1 << size) && size < 12 {
        size += 1;
    }
    bits.put(END, size);
    bits.finish()
}

/// Writes `frames` (each `width × height` RGB bytes, row by row) as a looping animated GIF
/// showing each frame for `delay_cs` hundredths of a second. Written atomically.
pub fn write_gif(
    path: &Path,
    width: u32,
    height: u32,
    frames: &[Vec<u8>],
    delay_cs: u16,
) -> Result<(), OutputError> {
    let bad = |m: String| OutputError::format("write", path, m);
    if width == 0 || height == 0 || width > 65535 || height > 65535 {
        return Err(bad(format!("a GIF cannot be {width} × {height} pixels")));
    }
    let n = width as usize * height as usize * 3;
    if let Some(f) = frames.iter().find(|f| f.len() != n) {
        return Err(bad(format!(
            "a frame has {} bytes, {width} × {height} RGB needs {n}",
            f.len()
        )));
    }
    let mut bytes = Vec::new();
    bytes.extend_from_slice(b"GIF89a");
    bytes.extend_from_slice(&(width as u16).to_le_bytes());
    bytes.extend_from_slice(&(height as u16).to_le_bytes());
    bytes.extend_from_slice(&[0xF7, 0, 0]); // global table of 256 colours
    for i in 0..=255u8 {
        bytes.extend_from_slice(&colour_of(i));
    }
    // loop forever (the NETSCAPE2.0 application extension)
    bytes.extend_from_slice(b"\x21\xFF\x0BNETSCAPE2.0\x03\x01\x00\x00\x00");
    for f in frames {
        bytes.extend_from_slice(&[0x21, 0xF9, 4, 0]);
        bytes.extend_from_slice(&delay_cs.to_le_bytes());
        bytes.extend_from_slice(&[0, 0]);
        bytes.push(0x2C);
        bytes.extend_from_slice(&[0, 0, 0, 0]);
        bytes.extend_from_slice(&(width as u16).to_le_bytes());
        bytes.extend_from_slice(&(height as u16).to_le_bytes());
        bytes.push(0);
        bytes.push(8); // LZW minimum code size
        let idx: Vec<u8> = f.chunks(3).map(|c| index_of(c[0], c[1], c[2])).collect();
        for block in lzw(&idx).chunks(255) {
            bytes.push(block.len() as u8);
            bytes.extend_from_slice(block);
        }
        bytes.push(0);
    }
    bytes.push(0x3B);
    write_atomic(path, |w| w.write_all(&bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A GIF LZW decoder written from the specification (the reader's side, with its own
    /// code-width rule), to check the encoder against.
    fn unlzw(data: &[u8]) -> Vec<u8> {
        let mut pos = 0usize; // bit position
        let read = |pos: &mut usize, size: usize| -> u16 {
            let mut v = 0u32;
            for b in 0..size {
                let bit = (data[(*pos + b) / 8] >> ((*pos + b) % 8)) & 1;
                v |= (bit as u32) << b;
            }
            *pos += size;
            v as u16
        };
        let mut dict: Vec<Vec<u8>> = Vec::new();
        let reset = |d: &mut Vec<Vec<u8>>| {
            d.clear();
            for i in 0..=255u8 {
                d.push(vec![i]);
            }
            d.push(Vec::new());
            d.push(Vec::new());
        };
        reset(&mut dict);
        let mut size = 9;
        let mut out = Vec::new();
        let mut prev: Option<Vec<u8>> = None;
        loop {
            let c = read(&mut pos, size) as usize;
            if c == 256 {
                reset(&mut dict);
                size = 9;
                prev = None;
                continue;
            }
            if c == 257 {
                return out;
            }
            let entry = if c < dict.len() {
                dict[c].clone()
            } else {
                let p = prev.clone().unwrap();
                let mut e = p.clone();
                e.push(p[0]);
                e
            };
            out.extend_from_slice(&entry);
            if let Some(p) = prev {
                if dict.len() < 4096 {
                    let mut e = p;
                    e.push(entry[0]);
                    dict.push(e);
                }
            }
            if dict.len() == (1 << size) && size < 12 {
                size += 1;
            }
            prev = Some(entry);
        }
    }

    #[test]
    fn lzw_round_trips_through_a_decoder_including_table_resets() {
        // runs, a ramp and pseudo-random noise: long enough to fill the 4096-code table
        let mut x: u32 = 12345;
        let mut data: Vec<u8> = (0..40_000)
            .map(|_| {
                x = x.wrapping_mul(1103515245).wrapping_add(12345);
                (x >> 24) as u8
            })
            .collect();
        data.extend(std::iter::repeat_n(7u8, 5000));
        data.extend((0..3000).map(|i| (i % 256) as u8));
        assert_eq!(unlzw(&lzw(&data)), data);
        for n in [0usize, 1, 2, 255, 256, 257, 511, 512, 513] {
            let d: Vec<u8> = (0..n).map(|i| (i * 7 % 5) as u8).collect();
            assert_eq!(unlzw(&lzw(&d)), d, "{n} bytes");
        }
    }

    #[test]
    fn the_palette_maps_its_own_colours_to_themselves() {
        for i in 0..=255u8 {
            let [r, g, b] = colour_of(i);
            assert_eq!(index_of(r, g, b), i);
        }
        assert_eq!(colour_of(index_of(255, 255, 255)), [255, 255, 255]);
        assert_eq!(colour_of(index_of(0, 0, 0)), [0, 0, 0]);
    }
}
