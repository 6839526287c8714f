//! A minimal protobuf (proto3) wire encoder/decoder and `FileDescriptorSet` builder.
//!
//! The MCAP file needs only a handful of fixed message types (Foxglove's `FrameTransforms` and
//! `SceneUpdate`, and our `Step`/`Episode`), so a ~300-line codec replaces `prost` +
//! `prost-types` or the `foxglove` crate (69 crates). Encoding rules that keep files
//! byte-identical and lossless:
//! - fields are written in ascending field-number order;
//! - scalar fields are always written, zero or not, so `-0.0` survives a round trip;
//! - repeated scalars are packed (the proto3 default).

use std::fmt;

/// Malformed protobuf bytes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProtoError {
    #[error("message ends inside a field (at byte {0})")]
    Truncated(usize),
    #[error("varint longer than 10 bytes at byte {0}")]
    VarintOverflow(usize),
    #[error("unsupported wire type {wire} for field {field}")]
    WireType { field: u32, wire: u8 },
    #[error("field {field} ({name}): {detail}")]
    Field {
        field: u32,
        name: &'static str,
        detail: String,
    },
}

/// Protobuf wire types.
const VARINT: u8 = 0;
const I64: u8 = 1;
const LEN: u8 = 2;
const I32: u8 = 5;

/// Appends protobuf fields to a byte buffer.
#[derive(Default)]
pub struct Enc {
    pub buf: Vec<u8>,
}

impl Enc {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    fn varint(&mut self, mut v: u64) {
        while v >= 0x80 {
            self.buf.push((v as u8) | 0x80);
            v >>= 7;
        }
        self.buf.push(v as u8);
    }

    fn tag(&mut self, field: u32, wire: u8) {
        self.varint((u64::from(field) << 3) | u64::from(wire));
    }

    pub fn uint64(&mut self, field: u32, v: u64) {
        self.tag(field, VARINT);
        self.varint(v);
    }

    /// `int32`/`int64`/enum: negative values are sign-extended to 10 bytes, as protobuf does.
    pub fn int64(&mut self, field: u32, v: i64) {
        self.uint64(field, v as u64);
    }

    pub fn bool(&mut self, field: u32, v: bool) {
        self.uint64(field, u64::from(v));
    }

    pub fn double(&mut self, field: u32, v: f64) {
        self.tag(field, I64);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn bytes(&mut self, field: u32, v: &[u8]) {
        self.tag(field, LEN);
        self.varint(v.len() as u64);
        self.buf.extend_from_slice(v);
    }

    pub fn string(&mut self, field: u32, v: &str) {
        self.bytes(field, v.as_bytes());
    }

    /// A nested message written by `f`, in place: the length is reserved as one byte and
    /// widened afterwards only if the message is 128 bytes or longer (saves an allocation per
    /// nested message; a dataset has hundreds of thousands).
    pub fn message(&mut self, field: u32, f: impl FnOnce(&mut Enc)) {
        self.tag(field, LEN);
        let start = self.buf.len();
        self.buf.push(0);
        f(self);
        let len = self.buf.len() - start - 1;
        if len < 0x80 {
            self.buf[start] = len as u8;
        } else {
            let mut prefix = Enc::new();
            prefix.varint(len as u64);
            self.buf.splice(start..start + 1, prefix.buf);
        }
    }

    /// `repeated float`, packed, from consecutive slices (e.g. proprio then keypoints).
    pub fn packed_floats(&mut self, field: u32, parts: &[&[f32]]) {
        let n: usize = parts.iter().map(|p| p.len()).sum();
        self.tag(field, LEN);
        self.varint(4 * n as u64);
        for x in parts.iter().flat_map(|p| p.iter()) {
            self.buf.extend_from_slice(&x.to_le_bytes());
        }
    }

    /// `repeated uint32`, packed.
    pub fn packed_varints(&mut self, field: u32, v: impl Iterator<Item = u64>) {
        let mut inner = Enc::new();
        for x in v {
            inner.varint(x);
        }
        self.bytes(field, &inner.buf);
    }
}

/// One decoded field value.
#[derive(Debug, Clone, Copy)]
pub enum Value<'a> {
    Varint(u64),
    I64(u64),
    Len(&'a [u8]),
    I32(u32),
}

impl<'a> Value<'a> {
    fn mismatch(&self, field: u32, name: &'static str, want: &str) -> ProtoError {
        ProtoError::Field {
            field,
            name,
            detail: format!("expected {want}, found wire value {self:?}"),
        }
    }

    pub fn as_u64(&self, field: u32, name: &'static str) -> Result<u64, ProtoError> {
        match *self {
            Value::Varint(v) => Ok(v),
            _ => Err(self.mismatch(field, name, "varint")),
        }
    }

    pub fn as_u32(&self, field: u32, name: &'static str) -> Result<u32, ProtoError> {
        let v = self.as_u64(field, name)?;
        u32::try_from(v).map_err(|_| ProtoError::Field {
            field,
            name,
            detail: format!("{v} does not fit in 32 bits"),
        })
    }

    pub fn as_bool(&self, field: u32, name: &'static str) -> Result<bool, ProtoError> {
        Ok(self.as_u64(field, name)? != 0)
    }

    pub fn as_f64(&self, field: u32, name: &'static str) -> Result<f64, ProtoError> {
        match *self {
            Value::I64(v) => Ok(f64::from_bits(v)),
            _ => Err(self.mismatch(field, name, "double")),
        }
    }

    pub fn as_bytes(&self, field: u32, name: &'static str) -> Result<&'a [u8], ProtoError> {
        match *self {
            Value::Len(v) => Ok(v),
            _ => Err(self.mismatch(field, name, "length-delimited")),
        }
    }

    pub fn as_str(&self, field: u32, name: &'static str) -> Result<&'a str, ProtoError> {
        std::str::from_utf8(self.as_bytes(field, name)?).map_err(|e| ProtoError::Field {
            field,
            name,
            detail: format!("invalid UTF-8: {e}"),
        })
    }

    /// Packed `repeated float` (a single unpacked float is accepted too).
    pub fn push_floats(
        &self,
        field: u32,
        name: &'static str,
        out: &mut Vec<f32>,
    ) -> Result<(), ProtoError> {
        match *self {
            Value::I32(v) => out.push(f32::from_bits(v)),
            Value::Len(b) => {
                if b.len() % 4 != 0 {
                    return Err(ProtoError::Field {
                        field,
                        name,
                        detail: format!("packed floats of {} bytes", b.len()),
                    });
                }
                out.extend(
                    b.chunks_exact(4)
                        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
                );
            }
            _ => return Err(self.mismatch(field, name, "float")),
        }
        Ok(())
    }

    /// Packed `repeated uint32/uint64` (a single unpacked varint is accepted too).
    pub fn push_varints(
        &self,
        field: u32,
        name: &'static str,
        out: &mut Vec<u64>,
    ) -> Result<(), ProtoError> {
        match *self {
            Value::Varint(v) => out.push(v),
            Value::Len(b) => {
                let mut d = Dec::new(b);
                while d.pos < b.len() {
                    out.push(d.varint()?);
                }
            }
            _ => return Err(self.mismatch(field, name, "varint")),
        }
        Ok(())
    }
}

/// Iterates over the fields of one message.
pub struct Dec<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Dec<'a> {
    pub fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    fn varint(&mut self) -> Result<u64, ProtoError> {
        let start = self.pos;
        let mut v: u64 = 0;
        for i in 0..10 {
            let b = *self.buf.get(self.pos).ok_or(ProtoError::Truncated(start))?;
            self.pos += 1;
            v |= u64::from(b & 0x7f) << (7 * i);
            if b < 0x80 {
                return Ok(v);
            }
        }
        Err(ProtoError::VarintOverflow(start))
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], ProtoError> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.buf.len())
            .ok_or(ProtoError::Truncated(self.pos))?;
        let s = &self.buf[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    /// The next `(field number, value)`, or `None` at the end of the message.
    pub fn next_field(&mut self) -> Result<Option<(u32, Value<'a>)>, ProtoError> {
        if self.pos >= self.buf.len() {
            return Ok(None);
        }
        let key = self.varint()?;
        let field = u32::try_from(key >> 3).unwrap_or(u32::MAX);
        let wire = (key & 7) as u8;
        let value = match wire {
            VARINT => Value::Varint(self.varint()?),
            I64 => {
                let b = self.take(8)?;
                let mut a = [0u8; 8];
                a.copy_from_slice(b);
                Value::I64(u64::from_le_bytes(a))
            }
            LEN => {
                let n = self.varint()?;
                let n = usize::try_from(n).map_err(|_| ProtoError::Truncated(self.pos))?;
                Value::Len(self.take(n)?)
            }
            I32 => {
                let b = self.take(4)?;
                Value::I32(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            }
            _ => return Err(ProtoError::WireType { field, wire }),
        };
        Ok(Some((field, value)))
    }
}

// ---------------------------------------------------------------------------------------------
// FileDescriptorSet: the schema bytes MCAP readers (Foxglove, `mcap cat`) decode messages with.
// ---------------------------------------------------------------------------------------------

/// Field types used by the schemas here (values are `FieldDescriptorProto.Type`).
#[derive(Clone, Copy, Debug)]
pub enum Kind {
    Double,
    Float,
    Int64,
    Uint64,
    Int32,
    Fixed32,
    Bool,
    /// `string`
    Str,
    Bytes,
    Uint32,
    /// A message type, fully qualified with a leading dot: `.foxglove.Pose`.
    Message(&'static str),
    /// An enum type, fully qualified: `.foxglove.SceneEntityDeletion.Type`.
    Enum(&'static str),
}

impl Kind {
    fn code(self) -> u64 {
        match self {
            Kind::Double => 1,
            Kind::Float => 2,
            Kind::Int64 => 3,
            Kind::Uint64 => 4,
            Kind::Int32 => 5,
            Kind::Fixed32 => 7,
            Kind::Bool => 8,
            Kind::Str => 9,
            Kind::Message(_) => 11,
            Kind::Bytes => 12,
            Kind::Uint32 => 13,
            Kind::Enum(_) => 14,
        }
    }
}

/// One field: `(name, number, type, repeated)`.
pub type FieldDesc = (&'static str, u32, Kind, bool);

/// A nested enum: name and `(value name, number)` pairs.
pub struct EnumDesc {
    pub name: &'static str,
    pub values: &'static [(&'static str, i32)],
}

pub struct MessageDesc {
    pub name: &'static str,
    pub fields: &'static [FieldDesc],
    pub enums: &'static [EnumDesc],
}

/// One `.proto` file with a single message, as Foxglove's schema files are laid out.
pub struct FileDesc {
    /// e.g. `foxglove/Pose.proto`
    pub name: &'static str,
    pub package: &'static str,
    pub deps: &'static [&'static str],
    pub message: MessageDesc,
}

impl fmt::Debug for FileDesc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name)
    }
}

fn encode_message_desc(e: &mut Enc, m: &MessageDesc) {
    e.string(1, m.name);
    for &(name, number, kind, repeated) in m.fields {
        e.message(2, |f| {
            f.string(1, name);
            f.uint64(3, u64::from(number));
            // LABEL_OPTIONAL = 1, LABEL_REPEATED = 3
            f.uint64(4, if repeated { 3 } else { 1 });
            f.uint64(5, kind.code());
            if let Kind::Message(t) | Kind::Enum(t) = kind {
                f.string(6, t);
            }
        });
    }
    for en in m.enums {
        e.message(4, |d| {
            d.string(1, en.name);
            for &(vname, number) in en.values {
                d.message(2, |v| {
                    v.string(1, vname);
                    v.int64(2, i64::from(number));
                });
            }
        });
    }
}

/// Encodes a `google.protobuf.FileDescriptorSet`. `files` must be in dependency order (every
/// file after its imports), which strict descriptor pools require.
pub fn file_descriptor_set(files: &[&FileDesc]) -> Vec<u8> {
    let mut set = Enc::new();
    for file in files {
        set.message(1, |f| {
            f.string(1, file.name);
            f.string(2, file.package);
            for d in file.deps {
                f.string(3, d);
            }
            f.message(4, |m| encode_message_desc(m, &file.message));
            f.string(12, "proto3");
        });
    }
    set.into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varint_matches_the_protobuf_spec_example() {
        // protobuf encoding guide: 150 encodes as `96 01`.
        let mut e = Enc::new();
        e.uint64(1, 150);
        assert_eq!(e.buf, [0x08, 0x96, 0x01]);
        let mut d = Dec::new(&e.buf);
        let (f, v) = d.next_field().unwrap().unwrap();
        assert_eq!(f, 1);
        assert_eq!(v.as_u64(1, "x").unwrap(), 150);
        assert!(d.next_field().unwrap().is_none());
    }

    #[test]
    fn truncated_and_overlong_input_is_an_error() {
        let mut e = Enc::new();
        e.string(2, "hello");
        e.double(3, -0.0);
        let bytes = e.into_bytes();
        let boundary = 7; // after the complete string field: a valid, shorter message
        for cut in (1..bytes.len()).filter(|&c| c != boundary) {
            let mut d = Dec::new(&bytes[..cut]);
            let r = (|| {
                while d.next_field()?.is_some() {}
                Ok::<_, ProtoError>(())
            })();
            assert!(r.is_err(), "cut at {cut} decoded");
        }
        let mut d = Dec::new(&[
            0x08, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
        ]);
        assert!(matches!(d.next_field(), Err(ProtoError::VarintOverflow(1))));
    }

    #[test]
    fn negative_zero_and_floats_round_trip_bit_exactly() {
        let vals = [-0.0f32, 1.0e-40, f32::MAX, -3.25];
        let mut e = Enc::new();
        e.packed_floats(4, &[&vals[..2], &vals[2..]]);
        e.double(5, -0.0);
        let mut d = Dec::new(&e.buf);
        let mut out = Vec::new();
        let (_, v) = d.next_field().unwrap().unwrap();
        v.push_floats(4, "f", &mut out).unwrap();
        let bits: Vec<u32> = out.iter().map(|x| x.to_bits()).collect();
        let want: Vec<u32> = vals.iter().map(|x| x.to_bits()).collect();
        assert_eq!(bits, want);
        let (_, v) = d.next_field().unwrap().unwrap();
        assert_eq!(v.as_f64(5, "d").unwrap().to_bits(), (-0.0f64).to_bits());
    }
}
