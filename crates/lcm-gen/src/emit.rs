//! Rust code for a [`Schema`]: one module per LCM package, one struct per type, implementing
//! `lcm_codec::wire::Body` and `lcm_codec::Message`.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::ast::{ConstValue, Dim, Member, Primitive, Struct, TypeName, TypeRef};
use crate::{Error, Schema};

/// Code generation settings.
#[derive(Debug, Clone)]
pub struct Options {
    /// Path of the runtime crate in the generated code.
    pub codec_path: String,
    /// Emit `pub use self::<package>::*;` for every package.
    pub reexport: bool,
    /// When set, also emit `pub(crate) fn lcm_random(g, depth) -> Self` for every type (random
    /// values for conformance tests), preceded by this attribute (e.g. `#[cfg(test)]`).
    /// `g` yields random `u64`s; lengths are drawn in 0..5 (0 from nesting depth 3 on), so
    /// generators in other languages can reproduce the same values draw by draw.
    pub random: Option<String>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            codec_path: "::lcm_codec".to_owned(),
            reexport: true,
            random: None,
        }
    }
}

const KEYWORDS: &[&str] = &[
    "as", "async", "await", "break", "const", "continue", "dyn", "else", "enum", "extern", "false",
    "fn", "for", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref",
    "return", "static", "struct", "trait", "true", "type", "unsafe", "use", "where", "while",
    "abstract", "become", "box", "do", "final", "gen", "macro", "override", "priv", "try",
    "typeof", "unsized", "virtual", "yield",
];
const NOT_RAW: &[&str] = &["self", "Self", "super", "crate", "_"];

/// The Rust struct name of an LCM type: UpperCamelCase with a trailing `_t` removed
/// (`point_cloud_t` -> `PointCloud`).
pub fn rust_type_name(lcm_name: &str) -> String {
    let base = lcm_name
        .strip_suffix("_t")
        .filter(|b| !b.is_empty())
        .unwrap_or(lcm_name);
    let mut out = String::new();
    for part in base.split('_').filter(|p| !p.is_empty()) {
        let mut chars = part.chars();
        if let Some(c) = chars.next() {
            out.push(c.to_ascii_uppercase());
            out.extend(chars);
        }
    }
    out
}

/// The Rust module of an LCM package (`a.b` -> `a_b`).
pub fn module_name(package: &str) -> String {
    package.replace('.', "_")
}

/// A Rust identifier for an LCM member name (raw identifier for keywords).
fn ident(name: &str) -> String {
    if KEYWORDS.contains(&name) {
        format!("r#{name}")
    } else {
        name.to_owned()
    }
}

fn check_ident(s: &Struct, line: usize, name: &str, what: &str) -> Result<(), Error> {
    if NOT_RAW.contains(&name) {
        return Err(Error::definition(
            &s.file,
            line,
            format!("{what} `{name}` cannot be a Rust identifier"),
        ));
    }
    Ok(())
}

fn doc(out: &mut String, indent: &str, lines: &[String]) {
    for l in lines {
        if l.is_empty() {
            let _ = writeln!(out, "{indent}#[doc = \"\"]");
        }
        for l in l.lines() {
            let _ = writeln!(
                out,
                "{indent}#[doc = {:?}]",
                format!(" {}", escape_markdown(l.trim_end()))
            );
        }
    }
}

/// LCM comments are plain text: keep `<` and `>` outside code spans from becoming HTML.
fn escape_markdown(line: &str) -> String {
    let mut out = String::with_capacity(line.len());
    let mut in_code = false;
    for c in line.chars() {
        match c {
            '`' => {
                in_code = !in_code;
                out.push(c);
            }
            '<' | '>' if !in_code => {
                out.push('\\');
                out.push(c);
            }
            _ => out.push(c),
        }
    }
    out
}

fn declaration(m: &Member) -> String {
    let ty = match &m.ty {
        TypeRef::Primitive(p) => p.lcm_name().to_owned(),
        TypeRef::Struct(t) => t.full(),
    };
    let mut s = format!("{ty} {}", m.name);
    for d in &m.dims {
        match d {
            Dim::Const { written, .. } => {
                let _ = write!(s, "[{written}]");
            }
            Dim::Var { member } => {
                let _ = write!(s, "[{member}]");
            }
        }
    }
    s
}

/// Rust type of a fixed-size primitive.
fn prim_rust(p: Primitive) -> &'static str {
    match p {
        Primitive::I8 => "i8",
        Primitive::I16 => "i16",
        Primitive::I32 => "i32",
        Primitive::I64 => "i64",
        Primitive::F32 => "f32",
        Primitive::F64 => "f64",
        Primitive::Bool => "bool",
        Primitive::Byte => "u8",
        Primitive::String => "::std::string::String",
    }
}

fn prim_default(p: Primitive) -> &'static str {
    match p {
        Primitive::I8 => "0i8",
        Primitive::I16 => "0i16",
        Primitive::I32 => "0i32",
        Primitive::I64 => "0i64",
        Primitive::F32 => "0.0f32",
        Primitive::F64 => "0.0f64",
        Primitive::Bool => "false",
        Primitive::Byte => "0u8",
        Primitive::String => "::std::string::String::new()",
    }
}

/// Fixed-size primitive: converted in bulk, `Copy`.
fn bulk(ty: &TypeRef) -> Option<Primitive> {
    match ty {
        TypeRef::Primitive(p) if *p != Primitive::String => Some(*p),
        _ => None,
    }
}

struct Ctx<'a> {
    schema: &'a Schema,
    codec: &'a str,
    random: Option<&'a str>,
    /// Path prefix from the current module to the root of the generated code.
    root: &'static str,
    names: &'a BTreeMap<TypeName, String>,
}

impl Ctx<'_> {
    fn struct_path(&self, t: &TypeName) -> String {
        let name = &self.names[t];
        if t.package.is_empty() {
            format!("{}::{name}", self.root)
        } else {
            format!("{}::{}::{name}", self.root, module_name(&t.package))
        }
    }

    fn elem_type(&self, ty: &TypeRef) -> String {
        match ty {
            TypeRef::Primitive(p) => prim_rust(*p).to_owned(),
            TypeRef::Struct(t) => self.struct_path(t),
        }
    }

    fn rust_type(&self, ty: &TypeRef, dims: &[Dim]) -> String {
        match dims.split_first() {
            None => self.elem_type(ty),
            Some((Dim::Const { size, .. }, rest)) => {
                format!("[{}; {size}]", self.rust_type(ty, rest))
            }
            Some((Dim::Var { .. }, rest)) => {
                format!("::std::vec::Vec<{}>", self.rust_type(ty, rest))
            }
        }
    }

    fn is_copy(ty: &TypeRef, dims: &[Dim]) -> bool {
        bulk(ty).is_some() && dims.iter().all(|d| matches!(d, Dim::Const { .. }))
    }

    fn default_expr(&self, ty: &TypeRef, dims: &[Dim]) -> String {
        match dims.split_first() {
            None => match ty {
                TypeRef::Primitive(p) => prim_default(*p).to_owned(),
                TypeRef::Struct(t) => format!(
                    "<{} as ::core::default::Default>::default()",
                    self.struct_path(t)
                ),
            },
            Some((Dim::Const { size, .. }, rest)) => {
                if Self::is_copy(ty, rest) {
                    format!("[{}; {size}]", self.default_expr(ty, rest))
                } else {
                    format!(
                        "::core::array::from_fn(|_| {})",
                        self.default_expr(ty, rest)
                    )
                }
            }
            Some((Dim::Var { .. }, _)) => "::std::vec::Vec::new()".to_owned(),
        }
    }

    /// Expression for the encoded size of `place` (a place expression of the member's type
    /// with `dims` left).
    fn size_expr(&self, place: &str, ty: &TypeRef, dims: &[Dim], depth: usize) -> String {
        let codec = self.codec;
        if let Some(p) = bulk(ty)
            && Self::is_copy(ty, dims)
        {
            let n: usize = dims
                .iter()
                .map(|d| {
                    if let Dim::Const { size, .. } = d {
                        *size
                    } else {
                        1
                    }
                })
                .product();
            return format!("{}", n * p.wire_size().unwrap_or(0));
        }
        match dims.split_first() {
            None => match ty {
                TypeRef::Primitive(_) => format!("5 + {place}.len()"),
                TypeRef::Struct(_) => format!("{codec}::wire::Body::body_size(&{place})"),
            },
            Some((_, rest)) => {
                if let Some(p) = bulk(ty)
                    && Self::is_copy(ty, rest)
                {
                    let n: usize = rest
                        .iter()
                        .map(|d| {
                            if let Dim::Const { size, .. } = d {
                                *size
                            } else {
                                1
                            }
                        })
                        .product();
                    format!("{place}.len() * {}", n * p.wire_size().unwrap_or(0))
                } else {
                    let e = format!("e{depth}");
                    format!(
                        "{place}.iter().map(|{e}| {}).sum::<usize>()",
                        self.size_expr(&format!("(*{e})"), ty, rest, depth + 1)
                    )
                }
            }
        }
    }

    fn len_as_i64(&self, s: &Struct, member: &str, value: &str) -> String {
        let is_i64 = s
            .members
            .iter()
            .any(|m| m.name == member && m.ty == TypeRef::Primitive(Primitive::I64));
        if is_i64 {
            value.to_owned()
        } else {
            format!("i64::from({value})")
        }
    }

    fn encode_stmts(
        &self,
        out: &mut String,
        s: &Struct,
        m: &Member,
        place: &str,
        dims: &[Dim],
        depth: usize,
    ) {
        let codec = self.codec;
        let field = &m.name;
        let ind = "    ".repeat(3 + depth);
        match dims.split_first() {
            None => match &m.ty {
                TypeRef::Primitive(Primitive::String) => {
                    let _ = writeln!(
                        out,
                        "{ind}{codec}::wire::put_string(out, &{place}, {field:?})?;"
                    );
                }
                TypeRef::Primitive(_) => {
                    let _ = writeln!(out, "{ind}{codec}::wire::put(out, {place});");
                }
                TypeRef::Struct(_) => {
                    let _ = writeln!(
                        out,
                        "{ind}{codec}::wire::Body::encode_body(&{place}, out)?;"
                    );
                }
            },
            Some((first, rest)) => {
                if let Dim::Var { member } = first {
                    let declared = self.len_as_i64(s, member, &format!("self.{}", ident(member)));
                    let _ = writeln!(
                        out,
                        "{ind}{codec}::wire::check_len({field:?}, {member:?}, {declared}, {place}.len())?;"
                    );
                }
                if rest.is_empty() && bulk(&m.ty).is_some() {
                    let _ = writeln!(out, "{ind}{codec}::wire::put_slice(out, &{place}[..]);");
                } else {
                    let e = format!("e{depth}");
                    let _ = writeln!(out, "{ind}for {e} in {place}.iter() {{");
                    self.encode_stmts(out, s, m, &format!("(*{e})"), rest, depth + 1);
                    let _ = writeln!(out, "{ind}}}");
                }
            }
        }
    }

    fn decode_expr(&self, s: &Struct, m: &Member, dims: &[Dim], depth: usize) -> String {
        let codec = self.codec;
        let field = &m.name;
        match dims.split_first() {
            None => match &m.ty {
                TypeRef::Primitive(Primitive::String) => format!("r.read_string({field:?})?"),
                TypeRef::Primitive(p) => format!("r.read::<{}>()?", prim_rust(*p)),
                TypeRef::Struct(t) => format!(
                    "<{} as {codec}::wire::Body>::decode_body(r)?",
                    self.struct_path(t)
                ),
            },
            Some((Dim::Var { member }, rest)) => {
                let n = format!("n{depth}");
                let len = self.len_as_i64(s, member, &format!("m_{member}"));
                if rest.is_empty()
                    && let Some(p) = bulk(&m.ty)
                {
                    return format!(
                        "{{ let {n} = {codec}::wire::to_len({len}, {field:?})?; r.read_vec::<{}>({n}, {field:?})? }}",
                        prim_rust(p)
                    );
                }
                let v = format!("v{depth}");
                // Size of one element, known now: constant sizes and the (already decoded)
                // values of the inner length members.
                let mut min = format!("{}usize", self.schema.min_size(&m.ty, &[]));
                for d in rest {
                    match d {
                        Dim::Const { size, .. } => {
                            let _ = write!(min, ".saturating_mul({size})");
                        }
                        Dim::Var { member } => {
                            let _ = write!(
                                min,
                                ".saturating_mul(usize::try_from(m_{member}).unwrap_or(0))"
                            );
                        }
                    }
                }
                format!(
                    "{{ let {n} = {codec}::wire::to_len({len}, {field:?})?; r.check_count({n}, {min}, {field:?})?; \
                     let mut {v} = ::std::vec::Vec::with_capacity({n}); for _ in 0..{n} {{ {v}.push({}); }} {v} }}",
                    self.decode_expr(s, m, rest, depth + 1)
                )
            }
            Some((Dim::Const { size, .. }, rest)) => {
                if rest.is_empty()
                    && let Some(p) = bulk(&m.ty)
                {
                    return format!("r.read_array::<{}, {size}>()?", prim_rust(p));
                }
                let a = format!("a{depth}");
                let slot = format!("s{depth}");
                format!(
                    "{{ let mut {a}: [{}; {size}] = {}; for {slot} in {a}.iter_mut() {{ *{slot} = {}; }} {a} }}",
                    self.rust_type(&m.ty, rest),
                    self.default_expr(&m.ty, dims),
                    self.decode_expr(s, m, rest, depth + 1)
                )
            }
        }
    }

    fn emit_struct(&self, out: &mut String, s: &Struct) -> Result<(), Error> {
        let codec = self.codec;
        let name = &self.names[&s.name];
        let fp = self.schema.fingerprint(&s.name);
        let full = s.name.full();
        let ind = "    ";
        let mut d = s.doc.clone();
        if !d.is_empty() {
            d.push(String::new());
        }
        d.push(format!(
            "LCM type `{full}`, fingerprint `{fp:#018x}`, declared in `{}`.",
            file_name(&s.file)
        ));
        doc(out, ind, &d);
        let derivable = s.members.iter().all(|m| {
            m.dims
                .iter()
                .all(|d| !matches!(d, Dim::Const { size, .. } if *size > 32))
        });
        let derives = if derivable {
            "Debug, Clone, PartialEq, Default"
        } else {
            "Debug, Clone, PartialEq"
        };
        let _ = writeln!(out, "{ind}#[derive({derives})]");
        let _ = writeln!(out, "{ind}pub struct {name} {{");
        for m in &s.members {
            check_ident(s, m.line, &m.name, "member name")?;
            let mut d = vec![format!(
                "`{}`{}",
                declaration(m),
                if m.doc.is_empty() { "" } else { ":" }
            )];
            d.extend(m.doc.iter().cloned());
            doc(out, "        ", &d);
            let _ = writeln!(
                out,
                "        pub {}: {},",
                ident(&m.name),
                self.rust_type(&m.ty, &m.dims)
            );
        }
        let _ = writeln!(out, "{ind}}}\n");

        if !s.constants.is_empty() {
            let _ = writeln!(out, "{ind}impl {name} {{");
            for c in &s.constants {
                check_ident(s, s.line, &c.name, "constant name")?;
                let mut d = c.doc.clone();
                if d.is_empty() {
                    d.push(format!(
                        "`const {} {} = {}`",
                        c.ty.lcm_name(),
                        c.name,
                        c.written
                    ));
                }
                doc(out, "        ", &d);
                let value = match c.value {
                    ConstValue::Int(v) => format!("{v}"),
                    ConstValue::Float(v) => float_literal(v, c.ty),
                };
                let _ = writeln!(
                    out,
                    "        pub const {}: {} = {value};",
                    ident(&c.name),
                    prim_rust(c.ty)
                );
            }
            let _ = writeln!(out, "{ind}}}\n");
        }

        if !derivable {
            let _ = writeln!(out, "{ind}impl ::core::default::Default for {name} {{");
            let _ = writeln!(out, "        fn default() -> Self {{");
            let _ = writeln!(out, "            Self {{");
            for m in &s.members {
                let _ = writeln!(
                    out,
                    "                {}: {},",
                    ident(&m.name),
                    self.default_expr(&m.ty, &m.dims)
                );
            }
            let _ = writeln!(out, "            }}\n        }}\n{ind}}}\n");
        }

        // Body.
        let min = self.schema.struct_min_size(&s.name);
        let _ = writeln!(out, "{ind}impl {codec}::wire::Body for {name} {{");
        let _ = writeln!(out, "        const MIN_SIZE: usize = {min};");
        let _ = writeln!(out, "        #[allow(unused_mut)]");
        let _ = writeln!(out, "        fn body_size(&self) -> usize {{");
        let _ = writeln!(out, "            let mut size = 0usize;");
        for m in &s.members {
            let place = format!("self.{}", ident(&m.name));
            let _ = writeln!(
                out,
                "            size += {};",
                self.size_expr(&place, &m.ty, &m.dims, 0)
            );
        }
        let _ = writeln!(out, "            size\n        }}");
        let _ = writeln!(
            out,
            "        fn encode_body(&self, out: &mut ::std::vec::Vec<u8>) -> ::core::result::Result<(), {codec}::EncodeError> {{"
        );
        if s.members.is_empty() {
            let _ = writeln!(out, "            let _ = out;");
        }
        for m in &s.members {
            let place = format!("self.{}", ident(&m.name));
            self.encode_stmts(out, s, m, &place, &m.dims, 0);
        }
        let _ = writeln!(out, "            Ok(())\n        }}");
        let _ = writeln!(
            out,
            "        fn decode_body(r: &mut {codec}::wire::Reader<'_>) -> ::core::result::Result<Self, {codec}::DecodeError> {{"
        );
        if s.members.is_empty() {
            let _ = writeln!(out, "            let _ = r;");
        }
        for m in &s.members {
            let _ = writeln!(
                out,
                "            let m_{} = {};",
                m.name,
                self.decode_expr(s, m, &m.dims, 0)
            );
        }
        let fields: Vec<String> = s
            .members
            .iter()
            .map(|m| format!("{}: m_{}", ident(&m.name), m.name))
            .collect();
        let _ = writeln!(
            out,
            "            Ok(Self {{ {} }})\n        }}\n{ind}}}\n",
            fields.join(", ")
        );

        if let Some(attr) = self.random {
            self.emit_random(out, s, name, attr);
        }

        // Message.
        let _ = writeln!(out, "{ind}impl {codec}::Message for {name} {{");
        let _ = writeln!(out, "        const FINGERPRINT: u64 = {fp:#018x};");
        let _ = writeln!(out, "        const TYPE_NAME: &'static str = {full:?};");
        let _ = writeln!(
            out,
            "        fn encode(&self) -> ::core::result::Result<::std::vec::Vec<u8>, {codec}::EncodeError> {{\n            {codec}::wire::encode_message(self, {fp:#018x})\n        }}"
        );
        let _ = writeln!(
            out,
            "        fn decode(data: &[u8]) -> ::core::result::Result<Self, {codec}::DecodeError> {{\n            {codec}::wire::decode_message(data, {fp:#018x}, {full:?})\n        }}\n{ind}}}\n"
        );
        Ok(())
    }
}

impl Ctx<'_> {
    fn random_expr(&self, s: &Struct, m: &Member, dims: &[Dim]) -> String {
        match dims.split_first() {
            None => match &m.ty {
                TypeRef::Primitive(p) => {
                    let is_len = s.members.iter().any(|o| {
                        o.dims
                            .iter()
                            .any(|d| matches!(d, Dim::Var { member } if *member == m.name))
                    });
                    if is_len {
                        return format!(
                            "(if depth >= 3 {{ let _ = g(); 0 }} else {{ g() % 5 }}) as {}",
                            prim_rust(*p)
                        );
                    }
                    match p {
                        Primitive::I8 => "g() as i8".to_owned(),
                        Primitive::I16 => "g() as i16".to_owned(),
                        Primitive::I32 => "g() as i32".to_owned(),
                        Primitive::I64 => "g() as i64".to_owned(),
                        Primitive::Byte => "g() as u8".to_owned(),
                        Primitive::Bool => "g() & 1 == 1".to_owned(),
                        Primitive::F32 => "(g() as i32) as f32 / 65536.0".to_owned(),
                        Primitive::F64 => "(g() as i64) as f64 / 4096.0".to_owned(),
                        Primitive::String => "{ let n = g() % 8; (0..n).map(|_| char::from(b'a' + (g() % 26) as u8)).collect::<::std::string::String>() }".to_owned(),
                    }
                }
                TypeRef::Struct(t) => format!("{}::lcm_random(g, depth + 1)", self.struct_path(t)),
            },
            Some((Dim::Const { .. }, rest)) => {
                format!(
                    "::core::array::from_fn(|_| {})",
                    self.random_expr(s, m, rest)
                )
            }
            Some((Dim::Var { member }, rest)) => format!(
                "(0..usize::try_from(m_{member}).unwrap_or(0)).map(|_| {}).collect::<::std::vec::Vec<_>>()",
                self.random_expr(s, m, rest)
            ),
        }
    }

    fn emit_random(&self, out: &mut String, s: &Struct, name: &str, attr: &str) {
        let _ = writeln!(out, "    {attr}");
        let _ = writeln!(out, "    impl {name} {{");
        let _ = writeln!(
            out,
            "        /// A random value (conformance tests): draws from `g` member by member."
        );
        let _ = writeln!(out, "        #[allow(dead_code, unused_variables)]");
        let _ = writeln!(
            out,
            "        pub(crate) fn lcm_random(g: &mut dyn FnMut() -> u64, depth: usize) -> Self {{"
        );
        for m in &s.members {
            let _ = writeln!(
                out,
                "            let m_{} = {};",
                m.name,
                self.random_expr(s, m, &m.dims)
            );
        }
        let fields: Vec<String> = s
            .members
            .iter()
            .map(|m| format!("{}: m_{}", ident(&m.name), m.name))
            .collect();
        let _ = writeln!(
            out,
            "            Self {{ {} }}\n        }}\n    }}\n",
            fields.join(", ")
        );
    }
}

/// The file name of a definition (generated code does not depend on where the checkout is).
fn file_name(path: &std::path::Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

fn float_literal(v: f64, ty: Primitive) -> String {
    let t = prim_rust(ty);
    if v.is_nan() {
        format!("{t}::NAN")
    } else if v.is_infinite() {
        format!("{t}::{}", if v > 0.0 { "INFINITY" } else { "NEG_INFINITY" })
    } else if ty == Primitive::F32 {
        #[allow(clippy::cast_possible_truncation)]
        let f = v as f32;
        format!("{f:?}f32")
    } else {
        format!("{v:?}f64")
    }
}

/// Generates the Rust code for every type of `schema`: one `pub mod <package>` per package
/// (types without a package at the top level), optional re-exports, and `TYPES`, the list of
/// `(LCM type name, fingerprint)` pairs.
///
/// # Errors
/// [`Error::Definition`] when two types map to the same Rust name, or a name cannot be a Rust
/// identifier.
pub fn generate(schema: &Schema, options: &Options) -> Result<String, Error> {
    let mut names = BTreeMap::new();
    let mut by_package: BTreeMap<String, Vec<&Struct>> = BTreeMap::new();
    let mut modules: BTreeMap<String, String> = BTreeMap::new();
    for s in schema.structs() {
        let rust = rust_type_name(&s.name.name);
        if rust.is_empty() || NOT_RAW.contains(&rust.as_str()) || KEYWORDS.contains(&rust.as_str())
        {
            return Err(Error::definition(
                &s.file,
                s.line,
                format!(
                    "type {} has no usable Rust name (got `{rust}`)",
                    s.name.full()
                ),
            ));
        }
        if let Some(other) = by_package
            .get(&s.name.package)
            .and_then(|v| v.iter().find(|o| rust_type_name(&o.name.name) == rust))
        {
            return Err(Error::definition(
                &s.file,
                s.line,
                format!(
                    "types {} and {} both become Rust struct `{rust}`",
                    other.name.full(),
                    s.name.full()
                ),
            ));
        }
        let module = module_name(&s.name.package);
        if let Some(prev) = modules.insert(module.clone(), s.name.package.clone())
            && prev != s.name.package
        {
            return Err(Error::definition(
                &s.file,
                s.line,
                format!(
                    "packages `{prev}` and `{}` both become Rust module `{module}`",
                    s.name.package
                ),
            ));
        }
        names.insert(s.name.clone(), rust);
        by_package
            .entry(s.name.package.clone())
            .or_default()
            .push(s);
    }

    let mut out = String::new();
    let files: std::collections::BTreeSet<String> = schema
        .structs()
        .iter()
        .map(|s| file_name(&s.file))
        .collect();
    let _ = writeln!(
        out,
        "// @generated by lcm-gen (lhd-guard's Rust back end for LCM) from:"
    );
    for f in &files {
        let _ = writeln!(out, "//   {f}");
    }
    let _ = writeln!(out, "// Do not edit: regenerate from the .lcm files.\n");
    for (package, structs) in &by_package {
        let ctx = Ctx {
            schema,
            codec: &options.codec_path,
            random: options.random.as_deref(),
            root: if package.is_empty() { "self" } else { "super" },
            names: &names,
        };
        let mut body = String::new();
        for s in structs {
            ctx.emit_struct(&mut body, s)?;
        }
        if package.is_empty() {
            out.push_str(
                &body
                    .lines()
                    .map(|l| l.strip_prefix("    ").unwrap_or(l))
                    .collect::<Vec<_>>()
                    .join("\n"),
            );
            out.push('\n');
        } else {
            let _ = writeln!(
                out,
                "#[doc = {:?}]",
                format!(" Types of the LCM package `{package}`.")
            );
            let _ = writeln!(
                out,
                "#[allow(clippy::all, clippy::pedantic, unused_imports)]"
            );
            let _ = writeln!(out, "pub mod {} {{", module_name(package));
            out.push_str(&body);
            let _ = writeln!(out, "}}\n");
            if options.reexport {
                let _ = writeln!(out, "pub use self::{}::*;\n", module_name(package));
            }
        }
    }
    let _ = writeln!(
        out,
        "/// Every generated type: `(LCM type name, fingerprint)`."
    );
    let _ = writeln!(out, "pub const TYPES: &[(&str, u64)] = &[");
    for s in schema.structs() {
        let _ = writeln!(
            out,
            "    ({:?}, {:#018x}),",
            s.name.full(),
            schema.fingerprint(&s.name)
        );
    }
    let _ = writeln!(out, "];");
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_follow_the_contract() {
        for (lcm, rust) in [
            ("point_cloud_t", "PointCloud"),
            ("inclination_t", "Inclination"),
            ("truck_pose_t", "TruckPose"),
            ("sim_truth_t", "SimTruth"),
            ("collision_status_t", "CollisionStatus"),
            ("heartbeat_t", "Heartbeat"),
            ("pose", "Pose"),
            ("_t", "T"),
            ("a__b_t", "AB"),
        ] {
            assert_eq!(rust_type_name(lcm), rust, "{lcm}");
        }
    }

    #[test]
    fn rust_name_collisions_are_errors() {
        let schema = Schema::from_sources(&[("x.lcm".into(), "package p; struct a_b_t { int8_t x; }\nstruct ab_t { int8_t y; }\nstruct AB { int8_t z; }".into())]);
        // a_b_t -> AB, ab_t -> Ab, AB -> AB
        let err = generate(&schema.unwrap(), &Options::default())
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("x.lcm:3: types p.a_b_t and p.AB both become Rust struct `AB`"),
            "{err}"
        );
    }
}
