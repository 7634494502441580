//! CDR (XCDR1, as ROS 2 sends it): serde encoding of the typed messages, and a decoder driven
//! by a message definition for any registered type (used to check bags and in tests).

use crate::idl::{Array, BaseType, FieldType};
use crate::registry::Registry;
use crate::MsgError;
use byteorder::LittleEndian;
use serde::{de::DeserializeOwned, Serialize};

/// Encapsulation header of little-endian plain CDR.
pub const CDR_LE: [u8; 4] = [0, 1, 0, 0];

/// Serializes a message with the CDR little-endian encapsulation header.
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>, MsgError> {
    let body =
        cdr_encoding::to_vec::<T, LittleEndian>(msg).map_err(|e| MsgError::Serde(e.into()))?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&CDR_LE);
    out.extend_from_slice(&body);
    // RTPS carries serialized payloads padded to a multiple of 4 bytes (RustDDS pads on
    // write), so that is what a reader receives and a bag records: encode the same bytes.
    // CDR readers ignore the trailing padding.
    out.resize(out.len().next_multiple_of(4), 0);
    Ok(out)
}

/// Deserializes a CDR payload (with its encapsulation header) into a typed message.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, MsgError> {
    // Validate against the definition first: the serde decoder is not defensive about
    // truncated payloads in every case.
    if bytes.len() < 4 {
        return Err(MsgError::Cdr(format!(
            "payload of {} bytes has no encapsulation header",
            bytes.len()
        )));
    }
    if bytes[..2] != [0, 1] {
        return Err(MsgError::Cdr(format!(
            "unsupported encapsulation {:02x}{:02x} (expected CDR_LE 0001)",
            bytes[0], bytes[1]
        )));
    }
    let (msg, _) = cdr_encoding::from_bytes::<T, LittleEndian>(&bytes[4..])
        .map_err(|e| MsgError::Serde(e.into()))?;
    Ok(msg)
}

/// A decoded value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Bool(bool),
    Int(i64),
    UInt(u64),
    Float(f64),
    String(String),
    Array(Vec<Value>),
    Struct(Vec<(String, Value)>),
}

impl Value {
    /// A field of a struct value, by name.
    pub fn field(&self, name: &str) -> Option<&Value> {
        match self {
            Value::Struct(fields) => fields.iter().find(|(n, _)| n == name).map(|(_, v)| v),
            _ => None,
        }
    }

    /// Numeric value as f64 (bools as 0/1).
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Bool(b) => Some(f64::from(u8::from(*b))),
            Value::Int(i) => Some(*i as f64),
            Value::UInt(u) => Some(*u as f64),
            Value::Float(f) => Some(*f),
            _ => None,
        }
    }
}

struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
    little: bool,
    /// Values left to decode: bounds the work on schemas whose elements take no bytes
    /// (`T[0]` fields) nested in large fixed arrays.
    budget: usize,
    /// Build the value tree (`decode_dynamic`), or only validate (`check_dynamic`, whose
    /// memory does not grow with the number of elements).
    keep: bool,
}

impl<'a> Reader<'a> {
    fn err(&self, what: &str) -> MsgError {
        MsgError::Cdr(format!(
            "truncated payload: {what} at byte {} of {}",
            self.pos + 4,
            self.data.len() + 4
        ))
    }

    fn take(&mut self, n: usize, align: usize, what: &str) -> Result<&'a [u8], MsgError> {
        let start = self.pos.div_ceil(align) * align;
        let end = start.checked_add(n).ok_or_else(|| self.err(what))?;
        if end > self.data.len() {
            return Err(self.err(what));
        }
        self.pos = end;
        Ok(&self.data[start..end])
    }

    fn uint(&mut self, n: usize, what: &str) -> Result<u64, MsgError> {
        let b = self.take(n, n, what)?;
        let mut v = 0u64;
        for k in 0..n {
            let byte = if self.little { b[k] } else { b[n - 1 - k] };
            v |= (byte as u64) << (8 * k);
        }
        Ok(v)
    }

    fn string(&mut self, name: &str) -> Result<String, MsgError> {
        let len = self.uint(4, name)? as usize;
        if len == 0 {
            return Ok(String::new());
        }
        let b = self.take(len, 1, name)?;
        let s = b.strip_suffix(&[0]).unwrap_or(b);
        String::from_utf8(s.to_vec())
            .map_err(|_| MsgError::Cdr(format!("field '{name}': string is not UTF-8")))
    }
}

/// Decodes a CDR payload of `type_name` with the definitions of `reg`.
pub fn decode_dynamic(reg: &Registry, type_name: &str, bytes: &[u8]) -> Result<Value, MsgError> {
    decode_impl(reg, type_name, bytes, true)
}

/// Checks that a CDR payload decodes as `type_name`, without building the value (memory
/// stays constant however many elements the payload has).
pub fn check_dynamic(reg: &Registry, type_name: &str, bytes: &[u8]) -> Result<(), MsgError> {
    decode_impl(reg, type_name, bytes, false).map(|_| ())
}

fn decode_impl(
    reg: &Registry,
    type_name: &str,
    bytes: &[u8],
    keep: bool,
) -> Result<Value, MsgError> {
    if bytes.len() < 4 {
        return Err(MsgError::Cdr(format!(
            "payload of {} bytes has no encapsulation header",
            bytes.len()
        )));
    }
    let little = match bytes[..2] {
        [0, 1] => true,
        [0, 0] => false,
        _ => {
            return Err(MsgError::Cdr(format!(
                "unsupported encapsulation {:02x}{:02x} (only plain CDR is supported)",
                bytes[0], bytes[1]
            )))
        }
    };
    let mut r = Reader {
        data: &bytes[4..],
        pos: 0,
        little,
        budget: 2 * bytes.len() + 1024,
        keep,
    };
    let v = read_struct(reg, type_name, &mut r, 0)?;
    // At most alignment padding may follow.
    if r.data.len() - r.pos > 7 {
        return Err(MsgError::Cdr(format!(
            "{} bytes left over after the message",
            r.data.len() - r.pos
        )));
    }
    Ok(v)
}

fn read_struct(reg: &Registry, t: &str, r: &mut Reader, depth: usize) -> Result<Value, MsgError> {
    if depth > 32 {
        return Err(MsgError::Cdr("nesting too deep".into()));
    }
    let def = reg.get(t)?;
    if def.fields.is_empty() {
        r.uint(1, "empty structure")?;
        return Ok(Value::Struct(Vec::new()));
    }
    let mut out = Vec::with_capacity(if r.keep { def.fields.len() } else { 0 });
    for f in &def.fields {
        let v = read_field(reg, &f.ty, &f.name, r, depth)?;
        if r.keep {
            out.push((f.name.clone(), v));
        }
    }
    Ok(Value::Struct(out))
}

fn read_field(
    reg: &Registry,
    ty: &FieldType,
    name: &str,
    r: &mut Reader,
    depth: usize,
) -> Result<Value, MsgError> {
    let n = match ty.array {
        Array::None => return read_base(reg, &ty.base, name, r, depth),
        // A fixed size comes from the schema (which a bag brings along): bound it by the
        // payload like a length prefix, so a `float64[4000000000]` field cannot allocate.
        Array::Fixed(n) => {
            let n = n as usize;
            if n > r.data.len() - r.pos {
                return Err(MsgError::Cdr(format!(
                    "field '{name}': fixed array of {n} elements is longer than the {} bytes left",
                    r.data.len() - r.pos
                )));
            }
            n
        }
        Array::Bounded(_) | Array::Unbounded => {
            let n = r.uint(4, name)? as usize;
            if let Array::Bounded(b) = ty.array {
                if n > b as usize {
                    return Err(MsgError::Cdr(format!(
                        "field '{name}': {n} elements exceed the bound {b}"
                    )));
                }
            }
            // Every element takes at least one byte: a larger count is a corrupt payload.
            if n > r.data.len() - r.pos {
                return Err(r.err(name));
            }
            n
        }
    };
    let mut items = Vec::with_capacity(if r.keep { n } else { 0 });
    for _ in 0..n {
        let v = read_base(reg, &ty.base, name, r, depth)?;
        if r.keep {
            items.push(v);
        }
    }
    Ok(Value::Array(items))
}

fn read_base(
    reg: &Registry,
    b: &BaseType,
    name: &str,
    r: &mut Reader,
    depth: usize,
) -> Result<Value, MsgError> {
    let sign = |v: u64, bits: u32| ((v << (64 - bits)) as i64) >> (64 - bits);
    r.budget = r.budget.checked_sub(1).ok_or_else(|| {
        MsgError::Cdr(format!(
            "field '{name}': more values than the payload can hold (schema with empty elements?)"
        ))
    })?;
    Ok(match b {
        BaseType::Bool => Value::Bool(r.uint(1, name)? != 0),
        BaseType::Byte | BaseType::Char | BaseType::UInt8 => Value::UInt(r.uint(1, name)?),
        BaseType::UInt16 => Value::UInt(r.uint(2, name)?),
        BaseType::UInt32 => Value::UInt(r.uint(4, name)?),
        BaseType::UInt64 => Value::UInt(r.uint(8, name)?),
        BaseType::Int8 => Value::Int(sign(r.uint(1, name)?, 8)),
        BaseType::Int16 => Value::Int(sign(r.uint(2, name)?, 16)),
        BaseType::Int32 => Value::Int(sign(r.uint(4, name)?, 32)),
        BaseType::Int64 => Value::Int(r.uint(8, name)? as i64),
        BaseType::Float32 => Value::Float(f32::from_bits(r.uint(4, name)? as u32) as f64),
        BaseType::Float64 => Value::Float(f64::from_bits(r.uint(8, name)?)),
        BaseType::String(_) => Value::String(r.string(name)?),
        BaseType::Nested(t) => read_struct(reg, t, r, depth + 1)?,
    })
}
