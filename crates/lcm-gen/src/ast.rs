//! The parsed form of `.lcm` files.

use std::path::PathBuf;

/// A built-in LCM type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Primitive {
    /// `int8_t`
    I8,
    /// `int16_t`
    I16,
    /// `int32_t`
    I32,
    /// `int64_t`
    I64,
    /// `float`
    F32,
    /// `double`
    F64,
    /// `string`
    String,
    /// `boolean`
    Bool,
    /// `byte`
    Byte,
}

impl Primitive {
    /// Every primitive, in LCM's order.
    pub const ALL: [Primitive; 9] = [
        Primitive::I8,
        Primitive::I16,
        Primitive::I32,
        Primitive::I64,
        Primitive::Byte,
        Primitive::F32,
        Primitive::F64,
        Primitive::String,
        Primitive::Bool,
    ];

    /// The LCM spelling, e.g. `int32_t`.
    pub fn lcm_name(self) -> &'static str {
        match self {
            Primitive::I8 => "int8_t",
            Primitive::I16 => "int16_t",
            Primitive::I32 => "int32_t",
            Primitive::I64 => "int64_t",
            Primitive::F32 => "float",
            Primitive::F64 => "double",
            Primitive::String => "string",
            Primitive::Bool => "boolean",
            Primitive::Byte => "byte",
        }
    }

    /// Parses an LCM spelling.
    pub fn from_lcm_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.lcm_name() == name)
    }

    /// Whether the type may size a variable-length array.
    pub fn is_integer(self) -> bool {
        matches!(
            self,
            Primitive::I8 | Primitive::I16 | Primitive::I32 | Primitive::I64
        )
    }

    /// Fixed wire size in bytes (`None` for `string`).
    pub fn wire_size(self) -> Option<usize> {
        match self {
            Primitive::I8 | Primitive::Byte | Primitive::Bool => Some(1),
            Primitive::I16 => Some(2),
            Primitive::I32 | Primitive::F32 => Some(4),
            Primitive::I64 | Primitive::F64 => Some(8),
            Primitive::String => None,
        }
    }
}

/// The type of a struct member.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum TypeRef {
    /// A built-in type.
    Primitive(Primitive),
    /// Another struct, by full name.
    Struct(TypeName),
}

/// A struct's full name.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TypeName {
    /// Package (`""` when none was declared), e.g. `lhd`.
    pub package: String,
    /// Name within the package, e.g. `point_cloud_t`.
    pub name: String,
}

impl TypeName {
    /// `package.name`, or `name` without a package.
    pub fn full(&self) -> String {
        if self.package.is_empty() {
            self.name.clone()
        } else {
            format!("{}.{}", self.package, self.name)
        }
    }
}

/// One array dimension.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Dim {
    /// A constant size. `written` is the size as spelled in the file (hashed by lcm-gen).
    Const {
        /// The size.
        size: usize,
        /// The spelling, e.g. `3` or `0x10`.
        written: String,
    },
    /// A size given by an integer member declared earlier.
    Var {
        /// The member's name.
        member: String,
    },
}

/// A data member.
#[derive(Debug, Clone, PartialEq)]
pub struct Member {
    /// Member name.
    pub name: String,
    /// Element type.
    pub ty: TypeRef,
    /// Array dimensions, outermost first (empty for a scalar).
    pub dims: Vec<Dim>,
    /// Documentation collected from comments.
    pub doc: Vec<String>,
    /// Line of the declaration.
    pub line: usize,
}

/// A constant's value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ConstValue {
    /// An integer constant (already range-checked for its type).
    Int(i64),
    /// A `float` or `double` constant.
    Float(f64),
}

/// A `const` declaration.
#[derive(Debug, Clone, PartialEq)]
pub struct Constant {
    /// Name.
    pub name: String,
    /// Type (an integer type, `float` or `double`).
    pub ty: Primitive,
    /// Value.
    pub value: ConstValue,
    /// The value as written.
    pub written: String,
    /// Documentation collected from comments.
    pub doc: Vec<String>,
}

/// A struct declaration.
#[derive(Debug, Clone, PartialEq)]
pub struct Struct {
    /// Full name.
    pub name: TypeName,
    /// Data members in declaration order.
    pub members: Vec<Member>,
    /// Constants.
    pub constants: Vec<Constant>,
    /// Documentation collected from comments.
    pub doc: Vec<String>,
    /// File that declares it.
    pub file: PathBuf,
    /// Line of the `struct` keyword.
    pub line: usize,
}
