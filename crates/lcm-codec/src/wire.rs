//! Big-endian wire primitives used by generated message code.
//!
//! Writing appends to a `Vec<u8>`; reading goes through a [`Reader`] that checks every length
//! against the bytes that are left before it allocates anything.

use crate::{DecodeError, EncodeError};

mod sealed {
    pub trait Sealed {}
}

/// A fixed-size LCM primitive: `int8_t` .. `int64_t`, `float`, `double`, `byte`, `boolean`.
///
/// The slice methods convert whole arrays at once (the compiler vectorises the byte swaps),
/// which is what makes big point clouds cheap to encode and decode.
pub trait Primitive: Copy + Default + sealed::Sealed {
    /// Size on the wire, in bytes.
    const SIZE: usize;
    /// Appends the big-endian encoding of `self`.
    fn put(self, out: &mut Vec<u8>);
    /// Appends the big-endian encoding of every element of `values`.
    fn put_slice(values: &[Self], out: &mut Vec<u8>);
    /// Decodes one value from the first [`Self::SIZE`] bytes of `bytes` (default if too short;
    /// callers pass exactly `SIZE` bytes).
    fn get(bytes: &[u8]) -> Self;
    /// Decodes `dst.len()` values from `bytes` (which holds `dst.len() * SIZE` bytes).
    fn get_slice(bytes: &[u8], dst: &mut [Self]);
    /// Decodes every whole element in `bytes`.
    fn get_vec(bytes: &[u8]) -> Vec<Self>;
}

/// Block size (elements) of the bulk conversions: small enough for the buffer to stay in L1.
const BLOCK: usize = 1024;

macro_rules! impl_primitive {
    // `$bits`: the unsigned integer of the same size; `$wide`: whether to pack several values
    // into one u128 (for 2-, 4- and 8-byte types).
    ($t:ty, $n:literal, $bits:ty, $wide:tt) => {
        impl sealed::Sealed for $t {}
        impl Primitive for $t {
            const SIZE: usize = $n;
            #[inline]
            fn put(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_be_bytes());
            }
            #[inline]
            fn put_slice(values: &[Self], out: &mut Vec<u8>) {
                out.reserve(values.len() * $n);
                impl_primitive!(@put $wide, $t, $n, $bits, values, out);
            }
            #[inline]
            fn get(bytes: &[u8]) -> Self {
                bytes.first_chunk::<$n>().map_or(<$t>::default(), |c| <$t>::from_be_bytes(*c))
            }
            #[inline]
            fn get_slice(bytes: &[u8], dst: &mut [Self]) {
                let (chunks, _) = bytes.as_chunks::<$n>();
                for (d, c) in dst.iter_mut().zip(chunks) {
                    *d = <$t>::from_be_bytes(*c);
                }
            }
            #[inline]
            fn get_vec(bytes: &[u8]) -> Vec<Self> {
                let (chunks, _) = bytes.as_chunks::<$n>();
                chunks.iter().map(|c| <$t>::from_be_bytes(*c)).collect()
            }
        }
    };
    // Convert a block into an L1-resident buffer, then append it: the output is written once
    // (no zero-fill). Packing 16 / N values into a u128 and swapping that makes LLVM emit
    // scalar 64-bit byte swaps, which beat its SSE2 shuffle sequence for `to_be_bytes`.
    (@put wide, $t:ty, $n:literal, $bits:ty, $values:ident, $out:ident) => {
        const K: usize = 16 / $n;
        let mut buf = [[0u8; 16]; BLOCK / K];
        for block in $values.chunks(BLOCK) {
            let (groups, rest) = block.as_chunks::<K>();
            for (c, g) in buf.iter_mut().zip(groups) {
                let mut w: u128 = 0;
                for v in g {
                    w = (w << ($n * 8)) | u128::from(<$bits>::from_ne_bytes(v.to_ne_bytes()));
                }
                *c = w.to_be_bytes();
            }
            $out.extend_from_slice(buf[..groups.len()].as_flattened());
            for v in rest {
                $out.extend_from_slice(&v.to_be_bytes());
            }
        }
    };
    (@put narrow, $t:ty, $n:literal, $bits:ty, $values:ident, $out:ident) => {
        let mut buf = [[0u8; $n]; BLOCK];
        for block in $values.chunks(BLOCK) {
            for (c, v) in buf.iter_mut().zip(block) {
                *c = v.to_be_bytes();
            }
            $out.extend_from_slice(buf[..block.len()].as_flattened());
        }
    };
}

impl_primitive!(i8, 1, u8, narrow);
impl_primitive!(i16, 2, u16, wide);
impl_primitive!(i32, 4, u32, wide);
impl_primitive!(i64, 8, u64, wide);
impl_primitive!(u8, 1, u8, narrow);
impl_primitive!(f32, 4, u32, wide);
impl_primitive!(f64, 8, u64, wide);

impl sealed::Sealed for bool {}
/// `boolean` is one byte, 0 or 1. Like LCM's Java and Python code, any non-zero byte decodes as
/// `true`.
impl Primitive for bool {
    const SIZE: usize = 1;
    #[inline]
    fn put(self, out: &mut Vec<u8>) {
        out.push(u8::from(self));
    }
    #[inline]
    fn put_slice(values: &[Self], out: &mut Vec<u8>) {
        out.extend(values.iter().map(|&b| u8::from(b)));
    }
    #[inline]
    fn get(bytes: &[u8]) -> Self {
        bytes.first().is_some_and(|&b| b != 0)
    }
    #[inline]
    fn get_slice(bytes: &[u8], dst: &mut [Self]) {
        for (d, &b) in dst.iter_mut().zip(bytes) {
            *d = b != 0;
        }
    }
    #[inline]
    fn get_vec(bytes: &[u8]) -> Vec<Self> {
        bytes.iter().map(|&b| b != 0).collect()
    }
}

/// Appends one primitive.
#[inline]
pub fn put<T: Primitive>(out: &mut Vec<u8>, value: T) {
    value.put(out);
}

/// Appends a whole array of primitives (bulk conversion).
#[inline]
pub fn put_slice<T: Primitive>(out: &mut Vec<u8>, values: &[T]) {
    T::put_slice(values, out);
}

/// Appends an LCM `string`: int32 length counting the terminating NUL, the bytes, the NUL.
///
/// # Errors
/// [`EncodeError::Invalid`] when the string contains a NUL (C readers would cut it there) or is
/// longer than an `int32_t` length can describe.
pub fn put_string(out: &mut Vec<u8>, value: &str, field: &'static str) -> Result<(), EncodeError> {
    if value.as_bytes().contains(&0) {
        return Err(EncodeError::Invalid {
            field,
            reason: "string contains a NUL byte",
        });
    }
    let len = i32::try_from(value.len() + 1).map_err(|_| EncodeError::Invalid {
        field,
        reason: "string longer than i32::MAX bytes",
    })?;
    out.extend_from_slice(&len.to_be_bytes());
    out.extend_from_slice(value.as_bytes());
    out.push(0);
    Ok(())
}

/// Checks that a variable-length array holds as many elements as its length member says.
///
/// # Errors
/// [`EncodeError::LengthMismatch`] otherwise (also when the length member is negative).
#[inline]
pub fn check_len(
    field: &'static str,
    length_field: &'static str,
    declared: i64,
    actual: usize,
) -> Result<(), EncodeError> {
    if usize::try_from(declared).ok() == Some(actual) {
        Ok(())
    } else {
        Err(EncodeError::LengthMismatch {
            field,
            length_field,
            declared,
            actual,
        })
    }
}

/// Converts a decoded length member into an element count.
///
/// # Errors
/// [`DecodeError::InvalidLength`] when it is negative (or does not fit `usize`).
#[inline]
pub fn to_len(value: i64, field: &'static str) -> Result<usize, DecodeError> {
    usize::try_from(value).map_err(|_| DecodeError::InvalidLength {
        field,
        length: value,
    })
}

/// The most elements a decoder accepts in an array whose elements occupy no bytes on the wire.
pub const MAX_EMPTY_ELEMENTS: usize = 1 << 16;

/// A cursor over received bytes that never reads past the end and never trusts a length.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `data`.
    pub fn new(data: &'a [u8]) -> Self {
        Self { data, pos: 0 }
    }

    /// Offset of the next byte to read.
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Bytes not yet read.
    pub fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    /// Takes the next `n` bytes.
    ///
    /// # Errors
    /// [`DecodeError::ShortBuffer`] when fewer are left.
    #[inline]
    pub fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        let available = self.remaining();
        if n > available {
            return Err(DecodeError::ShortBuffer {
                offset: self.pos,
                needed: n,
                available,
            });
        }
        let bytes = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(bytes)
    }

    /// Reads one primitive.
    ///
    /// # Errors
    /// [`DecodeError::ShortBuffer`] at the end of the input.
    #[inline]
    pub fn read<T: Primitive>(&mut self) -> Result<T, DecodeError> {
        self.take(T::SIZE).map(T::get)
    }

    /// Checks, before anything is allocated, that `count` elements of `elem_size` bytes each
    /// fit in the remaining input. Elements that occupy no bytes at all (rows of a
    /// `[rows][cols]` array with `cols = 0`, structs made only of empty arrays) are allowed up to
    /// [`MAX_EMPTY_ELEMENTS`], so a tiny message cannot make the decoder build a huge array of
    /// empty elements.
    ///
    /// # Errors
    /// [`DecodeError::InvalidLength`] when they cannot.
    #[inline]
    pub fn check_count(
        &self,
        count: usize,
        elem_size: usize,
        field: &'static str,
    ) -> Result<(), DecodeError> {
        let fits = if elem_size == 0 {
            count <= MAX_EMPTY_ELEMENTS
        } else {
            count
                .checked_mul(elem_size)
                .is_some_and(|bytes| bytes <= self.remaining())
        };
        if fits {
            Ok(())
        } else {
            Err(DecodeError::InvalidLength {
                field,
                length: i64::try_from(count).unwrap_or(i64::MAX),
            })
        }
    }

    /// Reads a variable-length array of `count` primitives (bulk conversion), after checking
    /// that the input holds them.
    ///
    /// # Errors
    /// [`DecodeError::InvalidLength`] when the input is shorter than `count` elements.
    #[inline]
    pub fn read_vec<T: Primitive>(
        &mut self,
        count: usize,
        field: &'static str,
    ) -> Result<Vec<T>, DecodeError> {
        self.check_count(count, T::SIZE, field)?;
        let bytes = self.take(count * T::SIZE)?;
        Ok(T::get_vec(bytes))
    }

    /// Reads a fixed-size array of primitives (bulk conversion).
    ///
    /// # Errors
    /// [`DecodeError::ShortBuffer`] when the input is too short.
    #[inline]
    pub fn read_array<T: Primitive, const N: usize>(&mut self) -> Result<[T; N], DecodeError> {
        let bytes = self.take(N * T::SIZE)?;
        let mut out = [T::default(); N];
        T::get_slice(bytes, &mut out);
        Ok(out)
    }

    /// Reads an LCM `string`.
    ///
    /// # Errors
    /// [`DecodeError::InvalidLength`] for a length below 1 or beyond the input,
    /// [`DecodeError::InvalidString`] without the terminating NUL, with a NUL inside, or when
    /// the bytes are not UTF-8.
    pub fn read_string(&mut self, field: &'static str) -> Result<String, DecodeError> {
        let len: i32 = self.read()?;
        let n = usize::try_from(len)
            .ok()
            .filter(|&n| n >= 1 && n <= self.remaining())
            .ok_or(DecodeError::InvalidLength {
                field,
                length: i64::from(len),
            })?;
        let bytes = self.take(n)?;
        let (last, text) = bytes.split_last().ok_or(DecodeError::InvalidLength {
            field,
            length: i64::from(len),
        })?;
        if *last != 0 {
            return Err(DecodeError::InvalidString {
                field,
                reason: "not NUL-terminated",
            });
        }
        if text.contains(&0) {
            return Err(DecodeError::InvalidString {
                field,
                reason: "NUL byte inside the string",
            });
        }
        match std::str::from_utf8(text) {
            Ok(s) => Ok(s.to_owned()),
            Err(_) => Err(DecodeError::InvalidString {
                field,
                reason: "not valid UTF-8",
            }),
        }
    }

    /// Succeeds when every byte has been read.
    ///
    /// # Errors
    /// [`DecodeError::TrailingBytes`] otherwise.
    pub fn finish(&self) -> Result<(), DecodeError> {
        match self.remaining() {
            0 => Ok(()),
            count => Err(DecodeError::TrailingBytes { count }),
        }
    }
}

/// The body of an LCM struct: what a message holds after its fingerprint, and what a nested
/// struct member is encoded as (nested structs carry no fingerprint). Generated code implements
/// it for every type.
pub trait Body: Sized {
    /// The smallest number of bytes any value of this type occupies on the wire.
    const MIN_SIZE: usize;
    /// The exact number of bytes [`Body::encode_body`] appends (when the lengths agree).
    fn body_size(&self) -> usize;
    /// Appends the body.
    ///
    /// # Errors
    /// When a length member disagrees with its array, or a string cannot be encoded.
    fn encode_body(&self, out: &mut Vec<u8>) -> Result<(), EncodeError>;
    /// Reads a body.
    ///
    /// # Errors
    /// Any [`DecodeError`]; never panics.
    fn decode_body(reader: &mut Reader<'_>) -> Result<Self, DecodeError>;
}

/// Encodes a top-level message: the fingerprint, then the body. Generated `Message::encode`
/// implementations call this.
///
/// # Errors
/// See [`Body::encode_body`].
pub fn encode_message<T: Body>(msg: &T, fingerprint: u64) -> Result<Vec<u8>, EncodeError> {
    let mut out = Vec::with_capacity(8 + msg.body_size());
    out.extend_from_slice(&fingerprint.to_be_bytes());
    msg.encode_body(&mut out)?;
    Ok(out)
}

/// Decodes a top-level message: checks the fingerprint, reads the body, and rejects trailing
/// bytes. Generated `Message::decode` implementations call this.
///
/// # Errors
/// [`DecodeError::WrongFingerprint`], [`DecodeError::TrailingBytes`] or whatever the body's
/// decoder reports.
pub fn decode_message<T: Body>(
    data: &[u8],
    fingerprint: u64,
    type_name: &'static str,
) -> Result<T, DecodeError> {
    let mut reader = Reader::new(data);
    let got: u64 = reader.read::<i64>()?.cast_unsigned();
    if got != fingerprint {
        return Err(DecodeError::WrongFingerprint {
            type_name,
            expected: fingerprint,
            got,
        });
    }
    let msg = T::decode_body(&mut reader)?;
    reader.finish()?;
    Ok(msg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_round_trip_in_bulk() {
        let values = [0.0f32, -1.5, f32::MAX, f32::MIN_POSITIVE, 1e-40];
        let mut out = Vec::new();
        put_slice(&mut out, &values);
        assert_eq!(&out[4..8], &(-1.5f32).to_be_bytes());
        let mut r = Reader::new(&out);
        let back: Vec<f32> = r.read_vec(values.len(), "x").unwrap();
        assert_eq!(back, values);
        r.finish().unwrap();
    }

    #[test]
    fn huge_count_is_rejected_before_allocation() {
        let data = [0u8; 16];
        let mut r = Reader::new(&data);
        let err = r.read_vec::<f64>(usize::MAX / 2, "x").unwrap_err();
        assert!(matches!(err, DecodeError::InvalidLength { field: "x", .. }));
        assert!(matches!(
            r.read_vec::<f64>(3, "x"),
            Err(DecodeError::InvalidLength { .. })
        ));
        assert_eq!(r.read_vec::<f64>(2, "x").unwrap().len(), 2);
    }

    #[test]
    fn strings_need_their_nul() {
        let mut out = Vec::new();
        put_string(&mut out, "lidar", "frame").unwrap();
        assert_eq!(out, b"\0\0\0\x06lidar\0");
        assert_eq!(Reader::new(&out).read_string("frame").unwrap(), "lidar");
        let mut bad = out.clone();
        *bad.last_mut().unwrap() = b'!';
        assert!(matches!(
            Reader::new(&bad).read_string("frame"),
            Err(DecodeError::InvalidString { .. })
        ));
        let zero_len = [0u8, 0, 0, 0];
        assert!(matches!(
            Reader::new(&zero_len).read_string("frame"),
            Err(DecodeError::InvalidLength { length: 0, .. })
        ));
        let negative = (-5i32).to_be_bytes();
        assert!(matches!(
            Reader::new(&negative).read_string("frame"),
            Err(DecodeError::InvalidLength { length: -5, .. })
        ));
        assert!(put_string(&mut Vec::new(), "a\0b", "frame").is_err());
    }

    #[test]
    fn length_mismatch_is_reported() {
        assert!(check_len("x", "n", 3, 3).is_ok());
        assert_eq!(
            check_len("x", "n", -1, 0),
            Err(EncodeError::LengthMismatch {
                field: "x",
                length_field: "n",
                declared: -1,
                actual: 0
            })
        );
        assert!(to_len(-1, "x").is_err());
    }
}
