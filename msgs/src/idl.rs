//! A parser for ROS 2 `.msg` files (fields, arrays, bounded strings, constants, comments).

use crate::MsgError;

/// A primitive or nested type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BaseType {
    Bool,
    Byte,
    Char,
    Int8,
    UInt8,
    Int16,
    UInt16,
    Int32,
    UInt32,
    Int64,
    UInt64,
    Float32,
    Float64,
    /// `string` or `string<=N`.
    String(Option<u32>),
    /// A nested message, fully qualified: `pkg/msg/Name`.
    Nested(String),
}

impl BaseType {
    fn parse(s: &str, pkg: &str) -> Option<BaseType> {
        Some(match s {
            "bool" => BaseType::Bool,
            "byte" => BaseType::Byte,
            "char" => BaseType::Char,
            "int8" => BaseType::Int8,
            "uint8" => BaseType::UInt8,
            "int16" => BaseType::Int16,
            "uint16" => BaseType::UInt16,
            "int32" => BaseType::Int32,
            "uint32" => BaseType::UInt32,
            "int64" => BaseType::Int64,
            "uint64" => BaseType::UInt64,
            "float32" => BaseType::Float32,
            "float64" => BaseType::Float64,
            "string" => BaseType::String(None),
            s if s.starts_with("string<=") => BaseType::String(Some(s[8..].parse().ok()?)),
            s => {
                let valid = |p: &str| {
                    !p.is_empty() && p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                };
                match s.split('/').collect::<Vec<_>>()[..] {
                    [name] if valid(name) && name.starts_with(|c: char| c.is_ascii_uppercase()) => {
                        BaseType::Nested(format!("{pkg}/msg/{name}"))
                    }
                    [p, name] if valid(p) && valid(name) => {
                        BaseType::Nested(format!("{p}/msg/{name}"))
                    }
                    [p, "msg", name] if valid(p) && valid(name) => {
                        BaseType::Nested(format!("{p}/msg/{name}"))
                    }
                    _ => return None,
                }
            }
        })
    }

    /// The ROS spelling of a primitive (`None` for nested types).
    pub fn primitive_name(&self) -> Option<&'static str> {
        Some(match self {
            BaseType::Bool => "bool",
            BaseType::Byte => "byte",
            BaseType::Char => "char",
            BaseType::Int8 => "int8",
            BaseType::UInt8 => "uint8",
            BaseType::Int16 => "int16",
            BaseType::UInt16 => "uint16",
            BaseType::Int32 => "int32",
            BaseType::UInt32 => "uint32",
            BaseType::Int64 => "int64",
            BaseType::UInt64 => "uint64",
            BaseType::Float32 => "float32",
            BaseType::Float64 => "float64",
            BaseType::String(_) => "string",
            BaseType::Nested(_) => return None,
        })
    }
}

/// Scalar, fixed array, bounded or unbounded sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Array {
    None,
    Fixed(u32),
    Bounded(u32),
    Unbounded,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldType {
    pub base: BaseType,
    pub array: Array,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    pub name: String,
    pub ty: FieldType,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Constant {
    pub name: String,
    pub ty: BaseType,
    pub value: String,
}

/// A parsed message definition.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MsgDef {
    /// `pkg/msg/Name`.
    pub type_name: String,
    pub fields: Vec<Field>,
    pub constants: Vec<Constant>,
}

impl MsgDef {
    /// The package of this message.
    pub fn package(&self) -> &str {
        self.type_name.split('/').next().unwrap_or("")
    }
}

/// Parses the text of `type_name` (`pkg/msg/Name`).
pub fn parse(type_name: &str, text: &str) -> Result<MsgDef, MsgError> {
    let pkg = type_name.split('/').next().unwrap_or("");
    let mut def = MsgDef {
        type_name: type_name.to_string(),
        fields: Vec::new(),
        constants: Vec::new(),
    };
    for (i, raw) in text.lines().enumerate() {
        let err = |message: String| MsgError::Parse {
            type_name: type_name.to_string(),
            line: i + 1,
            message,
        };
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let (ty, rest) = line
            .split_once(char::is_whitespace)
            .ok_or_else(|| err(format!("expected 'type name', found '{line}'")))?;
        let rest = rest.trim();
        if let Some((name, value)) = rest.split_once('=') {
            let base =
                BaseType::parse(ty, pkg).ok_or_else(|| err(format!("unknown type '{ty}'")))?;
            def.constants.push(Constant {
                name: name.trim().to_string(),
                ty: base,
                value: value.trim().to_string(),
            });
            continue;
        }
        let name = rest.split_whitespace().next().unwrap_or("");
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(err(format!("invalid field name '{name}'")));
        }
        let (base_s, array) = match ty.find('[') {
            None => (ty, Array::None),
            Some(k) => {
                let inner = ty[k + 1..]
                    .strip_suffix(']')
                    .ok_or_else(|| err(format!("unclosed array in '{ty}'")))?;
                let array = if inner.is_empty() {
                    Array::Unbounded
                } else if let Some(n) = inner.strip_prefix("<=") {
                    Array::Bounded(n.parse().map_err(|_| err(format!("bad bound in '{ty}'")))?)
                } else {
                    Array::Fixed(
                        inner
                            .parse()
                            .map_err(|_| err(format!("bad size in '{ty}'")))?,
                    )
                };
                (&ty[..k], array)
            }
        };
        let base =
            BaseType::parse(base_s, pkg).ok_or_else(|| err(format!("unknown type '{base_s}'")))?;
        def.fields.push(Field {
            name: name.to_string(),
            ty: FieldType { base, array },
        });
    }
    Ok(def)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_fields_arrays_constants_and_comments() {
        let d = parse(
            "diagnostic_msgs/msg/DiagnosticStatus",
            "# c\nbyte OK=0\nbyte level # lvl\nstring<=8 name\nKeyValue[] values\nstd_msgs/Header[2] h\nfloat64[<=3] x\n",
        )
        .unwrap();
        assert_eq!(d.constants.len(), 1);
        assert_eq!(d.fields.len(), 5);
        assert_eq!(d.fields[1].ty.base, BaseType::String(Some(8)));
        assert_eq!(
            d.fields[2].ty.base,
            BaseType::Nested("diagnostic_msgs/msg/KeyValue".into())
        );
        assert_eq!(d.fields[2].ty.array, Array::Unbounded);
        assert_eq!(d.fields[3].ty.array, Array::Fixed(2));
        assert_eq!(d.fields[4].ty.array, Array::Bounded(3));
    }

    #[test]
    fn rejects_garbage_with_line() {
        let e = parse("p/msg/T", "float64 x\nfloat65 y\n").unwrap_err();
        assert!(matches!(e, MsgError::Parse { line: 2, .. }), "{e}");
        assert!(parse("p/msg/T", "lonely\n").is_err());
        assert!(parse("p/msg/T", "float64[x y\n").is_err());
    }
}
