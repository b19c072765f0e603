//! The one byte codec of pdsph: little-endian numbers, length-prefixed strings and slices,
//! and the FNV-1a 64 checksum. Checkpoint files ([`crate::io::checkpoint`]), the messages of
//! a distributed run ([`crate::dist`]) and its particle records all go through it.
//!
//! Integers travel as integers (each at its own width), real numbers as `f64` (exact for both
//! precisions, so a value comes back bit for bit). Reads are bounds-checked: a short or
//! damaged buffer gives a [`DecodeError`] naming what was being read and where, never a panic.

use crate::linalg::Vector;
use crate::real::Real;

/// FNV-1a 64 of `bytes` (the checkpoint checksum and the case fingerprint).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

/// A buffer could not be decoded: it ended early or held a value out of range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The buffer ended before the value.
    #[error("truncated (needs {needed} bytes at offset {at}, has {len})")]
    Truncated {
        /// Bytes the value needs.
        needed: usize,
        /// Where the value starts.
        at: usize,
        /// Length of the buffer.
        len: usize,
    },
    /// A value that no writer produces (e.g. an unknown particle kind, invalid UTF-8).
    #[error("{what} at offset {at}")]
    Invalid {
        /// What is wrong.
        what: String,
        /// Where the value starts.
        at: usize,
    },
}

/// Appends little-endian values to a byte buffer.
#[derive(Clone, Debug, Default)]
pub struct Writer {
    /// The bytes written so far.
    pub bytes: Vec<u8>,
}

impl Writer {
    /// An empty writer.
    pub fn new() -> Self {
        Writer::default()
    }

    /// A writer appending to `bytes` (its contents kept).
    pub fn to(bytes: Vec<u8>) -> Self {
        Writer { bytes }
    }

    /// The bytes written.
    pub fn into_bytes(self) -> Vec<u8> {
        self.bytes
    }

    /// Raw bytes, no length.
    pub fn raw(&mut self, b: &[u8]) {
        self.bytes.extend_from_slice(b);
    }
    /// One byte.
    pub fn u8(&mut self, x: u8) {
        self.bytes.push(x);
    }
    /// A `u16`.
    pub fn u16(&mut self, x: u16) {
        self.raw(&x.to_le_bytes());
    }
    /// A `u32`.
    pub fn u32(&mut self, x: u32) {
        self.raw(&x.to_le_bytes());
    }
    /// An `i32`.
    pub fn i32(&mut self, x: i32) {
        self.raw(&x.to_le_bytes());
    }
    /// A `u64`.
    pub fn u64(&mut self, x: u64) {
        self.raw(&x.to_le_bytes());
    }
    /// An `f32`.
    pub fn f32(&mut self, x: f32) {
        self.raw(&x.to_le_bytes());
    }
    /// An `f64`.
    pub fn f64(&mut self, x: f64) {
        self.raw(&x.to_le_bytes());
    }
    /// A flag as one byte (0 or 1).
    pub fn bool(&mut self, x: bool) {
        self.u8(x as u8);
    }
    /// A real number of either precision, as `f64` (exact).
    pub fn real<T: Real>(&mut self, x: T) {
        self.f64(x.to_f64());
    }
    /// The `D` components of a vector, as `f64`.
    pub fn vector<T: Real, const D: usize>(&mut self, x: &Vector<T, D>) {
        for k in 0..D {
            self.real(x[k]);
        }
    }
    /// A string: its length (`u64`) and its UTF-8 bytes.
    pub fn str(&mut self, s: &str) {
        self.u64(s.len() as u64);
        self.raw(s.as_bytes());
    }
    /// The values of `x` as `f64`, without a length.
    pub fn f64s(&mut self, x: &[f64]) {
        self.bytes.reserve(8 * x.len());
        for &v in x {
            self.f64(v);
        }
    }
    /// The values of `x` as `f64`, without a length.
    pub fn reals<T: Real>(&mut self, x: &[T]) {
        self.bytes.reserve(8 * x.len());
        for &v in x {
            self.real(v);
        }
    }
    /// The vectors of `x`, component by component, without a length.
    pub fn vectors<T: Real, const D: usize>(&mut self, x: &[Vector<T, D>]) {
        self.bytes.reserve(8 * D * x.len());
        for v in x {
            self.vector(v);
        }
    }
    /// Flags packed eight to a byte (bit k of byte b is flag 8 b + k), without a length.
    pub fn bits(&mut self, x: &[bool]) {
        for chunk in x.chunks(8) {
            let mut byte = 0u8;
            for (k, &b) in chunk.iter().enumerate() {
                byte |= (b as u8) << k;
            }
            self.u8(byte);
        }
    }
}

/// Reads little-endian values from a byte slice, checking every length.
#[derive(Clone, Debug)]
pub struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `bytes`.
    pub fn new(bytes: &'a [u8]) -> Self {
        Reader { bytes, at: 0 }
    }

    /// A reader at offset `at` of `bytes`.
    pub fn at(bytes: &'a [u8], at: usize) -> Self {
        Reader { bytes, at }
    }

    /// The offset of the next value.
    pub fn offset(&self) -> usize {
        self.at
    }

    /// Bytes left.
    pub fn remaining(&self) -> usize {
        self.bytes.len() - self.at
    }

    /// `true` when every byte has been read.
    pub fn is_done(&self) -> bool {
        self.at == self.bytes.len()
    }

    /// An [`DecodeError::Invalid`] at the current offset.
    pub fn invalid(&self, what: impl Into<String>) -> DecodeError {
        DecodeError::Invalid {
            what: what.into(),
            at: self.at,
        }
    }

    /// The next `n` raw bytes.
    pub fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if n > self.remaining() {
            return Err(DecodeError::Truncated {
                needed: n,
                at: self.at,
                len: self.bytes.len(),
            });
        }
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        Ok(self.take(N)?.try_into().expect("N bytes"))
    }

    /// One byte.
    pub fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.array::<1>()?[0])
    }
    /// A `u16`.
    pub fn u16(&mut self) -> Result<u16, DecodeError> {
        Ok(u16::from_le_bytes(self.array()?))
    }
    /// A `u32`.
    pub fn u32(&mut self) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(self.array()?))
    }
    /// An `i32`.
    pub fn i32(&mut self) -> Result<i32, DecodeError> {
        Ok(i32::from_le_bytes(self.array()?))
    }
    /// A `u64`.
    pub fn u64(&mut self) -> Result<u64, DecodeError> {
        Ok(u64::from_le_bytes(self.array()?))
    }
    /// A `u64` that must fit in the integer type `I` (the error names `what`).
    pub fn u64_as<I: TryFrom<u64>>(&mut self, what: &str) -> Result<I, DecodeError> {
        let at = self.at;
        let v = self.u64()?;
        I::try_from(v).map_err(|_| DecodeError::Invalid {
            what: format!("{what} {v} out of range"),
            at,
        })
    }
    /// An `f32`.
    pub fn f32(&mut self) -> Result<f32, DecodeError> {
        Ok(f32::from_le_bytes(self.array()?))
    }
    /// An `f64`.
    pub fn f64(&mut self) -> Result<f64, DecodeError> {
        Ok(f64::from_le_bytes(self.array()?))
    }
    /// A flag written by [`Writer::bool`] (a byte other than 0 or 1 is an error).
    pub fn bool(&mut self) -> Result<bool, DecodeError> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(DecodeError::Invalid {
                what: format!("flag byte {b}"),
                at: self.at - 1,
            }),
        }
    }
    /// A real number written by [`Writer::real`].
    pub fn real<T: Real>(&mut self) -> Result<T, DecodeError> {
        Ok(T::lit(self.f64()?))
    }
    /// A vector written by [`Writer::vector`].
    pub fn vector<T: Real, const D: usize>(&mut self) -> Result<Vector<T, D>, DecodeError> {
        let mut v = Vector::<T, D>::zeros();
        for k in 0..D {
            v[k] = self.real()?;
        }
        Ok(v)
    }
    /// A string written by [`Writer::str`].
    pub fn str(&mut self) -> Result<String, DecodeError> {
        let at = self.at;
        let n = self.u64()?;
        if n > self.remaining() as u64 {
            return Err(DecodeError::Invalid {
                what: format!("string length {n} beyond the end"),
                at,
            });
        }
        String::from_utf8(self.take(n as usize)?.to_vec()).map_err(|_| DecodeError::Invalid {
            what: "invalid UTF-8 string".into(),
            at,
        })
    }
    /// Fills `x` with values written by [`Writer::f64s`].
    pub fn f64s(&mut self, x: &mut [f64]) -> Result<(), DecodeError> {
        for v in x.iter_mut() {
            *v = self.f64()?;
        }
        Ok(())
    }
    /// Fills `x` with values written by [`Writer::reals`].
    pub fn reals<T: Real>(&mut self, x: &mut [T]) -> Result<(), DecodeError> {
        for v in x.iter_mut() {
            *v = self.real()?;
        }
        Ok(())
    }
    /// Fills `x` with vectors written by [`Writer::vectors`].
    pub fn vectors<T: Real, const D: usize>(
        &mut self,
        x: &mut [Vector<T, D>],
    ) -> Result<(), DecodeError> {
        for v in x.iter_mut() {
            *v = self.vector()?;
        }
        Ok(())
    }
    /// Fills `x` with flags written by [`Writer::bits`].
    pub fn bits(&mut self, x: &mut [bool]) -> Result<(), DecodeError> {
        let packed = self.take(x.len().div_ceil(8))?;
        for (b, flag) in x.iter_mut().enumerate() {
            *flag = packed[b / 8] >> (b % 8) & 1 == 1;
        }
        Ok(())
    }
}

/// The bytes of a slice of f64 (a message of numbers).
pub fn f64s_to_bytes(x: &[f64]) -> Vec<u8> {
    let mut w = Writer::new();
    w.f64s(x);
    w.into_bytes()
}

/// The f64 of the bytes of [`f64s_to_bytes`] (an error when the length is not a multiple
/// of 8).
pub fn bytes_to_f64s(b: &[u8]) -> Result<Vec<f64>, DecodeError> {
    if b.len() % 8 != 0 {
        return Err(DecodeError::Invalid {
            what: format!("{} bytes are not a whole number of f64", b.len()),
            at: 0,
        });
    }
    let mut v = vec![0.0; b.len() / 8];
    Reader::new(b).f64s(&mut v)?;
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_value_round_trips_bitwise_and_short_reads_are_errors() {
        let mut w = Writer::new();
        w.u8(7);
        w.u16(0xBEEF);
        w.u32(u32::MAX - 1);
        w.i32(-5);
        w.u64(u64::MAX);
        w.f32(-0.0);
        w.f64(f64::MIN_POSITIVE / 3.0);
        w.bool(true);
        w.str("σ = −p");
        w.bits(&[true, false, true, true, false, false, false, false, true]);
        w.vector(&Vector::<f32, 2>::new(0.1, -3.5e-30));
        let b = w.into_bytes();
        let mut r = Reader::new(&b);
        assert_eq!(r.u8().unwrap(), 7);
        assert_eq!(r.u16().unwrap(), 0xBEEF);
        assert_eq!(r.u32().unwrap(), u32::MAX - 1);
        assert_eq!(r.i32().unwrap(), -5);
        assert_eq!(r.u64().unwrap(), u64::MAX);
        assert_eq!(r.f32().unwrap().to_bits(), (-0.0f32).to_bits());
        assert_eq!(
            r.f64().unwrap().to_bits(),
            (f64::MIN_POSITIVE / 3.0).to_bits()
        );
        assert!(r.bool().unwrap());
        assert_eq!(r.str().unwrap(), "σ = −p");
        let mut flags = [false; 9];
        r.bits(&mut flags).unwrap();
        assert_eq!(
            flags,
            [true, false, true, true, false, false, false, false, true]
        );
        let v: Vector<f32, 2> = r.vector().unwrap();
        assert_eq!(v, Vector::<f32, 2>::new(0.1, -3.5e-30));
        assert!(r.is_done());
        // every prefix fails somewhere with a truncation, never panics
        for cut in 0..b.len() {
            let mut r = Reader::new(&b[..cut]);
            let e = (|| -> Result<(), DecodeError> {
                r.u8()?;
                r.u16()?;
                r.u32()?;
                r.i32()?;
                r.u64()?;
                r.f32()?;
                r.f64()?;
                r.bool()?;
                r.str()?;
                r.bits(&mut [false; 9])?;
                r.vector::<f32, 2>()?;
                Ok(())
            })();
            assert!(e.is_err(), "prefix of {cut} bytes decoded");
        }
        let e = Reader::new(&[2]).bool().unwrap_err();
        assert_eq!(e.to_string(), "flag byte 2 at offset 0");
        let e = Reader::new(&[0; 3]).u32().unwrap_err();
        assert_eq!(
            e.to_string(),
            "truncated (needs 4 bytes at offset 0, has 3)"
        );
        let e = Reader::new(&300u64.to_le_bytes())
            .u64_as::<u8>("kind")
            .unwrap_err();
        assert_eq!(e.to_string(), "kind 300 out of range at offset 0");
        assert!(bytes_to_f64s(&[0; 12]).is_err());
        assert_eq!(
            bytes_to_f64s(&f64s_to_bytes(&[1.5, -2.0])).unwrap(),
            vec![1.5, -2.0]
        );
    }

    #[test]
    fn fnv1a_matches_the_published_test_vectors() {
        // from the FNV reference (Fowler, Noll, Vo): "" and "a"
        assert_eq!(fnv1a(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x85944171f73967e8);
    }
}
