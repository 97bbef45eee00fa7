//! Tokenizer and recursive-descent parser for the LCM type language (as `lcm-gen` 1.3 accepts
//! it), with the semantic checks that need only one file.

use std::path::{Path, PathBuf};

use crate::Error;
use crate::ast::{ConstValue, Constant, Dim, Member, Primitive, Struct, TypeName, TypeRef};

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Word(String),
    Punct(char),
    /// A comment; `trailing` when code precedes it on the same line.
    Comment {
        text: String,
        trailing: bool,
    },
}

#[derive(Debug, Clone)]
struct Token {
    tok: Tok,
    line: usize,
}

const PUNCT: &[char] = &['{', '}', '[', ']', ';', ',', '='];

fn tokenize(src: &str, file: &Path) -> Result<Vec<Token>, Error> {
    let chars: Vec<char> = src.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    let mut line = 1;
    let mut code_on_line = false;
    while i < chars.len() {
        let c = chars[i];
        if c == '\n' {
            line += 1;
            code_on_line = false;
            i += 1;
        } else if c.is_whitespace() {
            i += 1;
        } else if c == '/' && chars.get(i + 1) == Some(&'/') {
            let start = i + 2;
            while i < chars.len() && chars[i] != '\n' {
                i += 1;
            }
            let text: String = chars[start..i].iter().collect();
            out.push(Token {
                tok: Tok::Comment {
                    text: text.trim().to_owned(),
                    trailing: code_on_line,
                },
                line,
            });
        } else if c == '/' && chars.get(i + 1) == Some(&'*') {
            let start_line = line;
            let start = i + 2;
            i += 2;
            loop {
                if i + 1 >= chars.len() {
                    return Err(Error::definition(
                        file,
                        start_line,
                        "unterminated /* comment",
                    ));
                }
                if chars[i] == '*' && chars[i + 1] == '/' {
                    break;
                }
                if chars[i] == '\n' {
                    line += 1;
                }
                i += 1;
            }
            let raw: String = chars[start..i].iter().collect();
            i += 2;
            let text = raw
                .lines()
                .map(|l| l.trim().trim_start_matches('*').trim())
                .filter(|l| !l.is_empty())
                .collect::<Vec<_>>()
                .join("\n");
            out.push(Token {
                tok: Tok::Comment {
                    text,
                    trailing: code_on_line,
                },
                line: start_line,
            });
        } else if PUNCT.contains(&c) {
            out.push(Token {
                tok: Tok::Punct(c),
                line,
            });
            code_on_line = true;
            i += 1;
        } else {
            let start = i;
            let ends_word = |i: usize| {
                i >= chars.len()
                    || chars[i].is_whitespace()
                    || PUNCT.contains(&chars[i])
                    || (chars[i] == '/' && matches!(chars.get(i + 1), Some('/' | '*')))
            };
            while !ends_word(i) {
                i += 1;
            }
            out.push(Token {
                tok: Tok::Word(chars[start..i].iter().collect()),
                line,
            });
            code_on_line = true;
        }
    }
    Ok(out)
}

/// Parses one `.lcm` file's text. `file` is used in error messages and recorded in the result.
///
/// # Errors
/// [`Error::Definition`] naming the file, the line and what is wrong.
pub fn parse_str(src: &str, file: &Path) -> Result<Vec<Struct>, Error> {
    let tokens = tokenize(src, file)?;
    let mut p = Parser {
        file: file.to_path_buf(),
        tokens,
        pos: 0,
        package: String::new(),
        pending_doc: Vec::new(),
    };
    p.parse_file()
}

struct Parser {
    file: PathBuf,
    tokens: Vec<Token>,
    pos: usize,
    package: String,
    pending_doc: Vec<String>,
}

/// Which items a trailing comment documents.
enum Last {
    Nothing,
    Struct,
    Members(usize, usize),
    Constants(usize, usize),
}

fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

fn is_type_name(s: &str) -> bool {
    !s.is_empty() && s.split('.').all(is_identifier)
}

/// `strtoll(s, &end, 0)` with the whole string consumed: optional sign, `0x` hex, leading-`0`
/// octal, else decimal. `None` when malformed or outside `i64`.
fn parse_c_integer(s: &str) -> Option<i64> {
    let (neg, body) = match s.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, s.strip_prefix('+').unwrap_or(s)),
    };
    let (radix, digits) =
        if let Some(h) = body.strip_prefix("0x").or_else(|| body.strip_prefix("0X")) {
            (16, h)
        } else if body.len() > 1 && body.starts_with('0') {
            (8, &body[1..])
        } else {
            (10, body)
        };
    if digits.is_empty() || !digits.chars().all(|c| c.is_digit(radix)) {
        return None;
    }
    let magnitude = i128::from_str_radix(digits, radix).ok()?;
    let value = if neg { -magnitude } else { magnitude };
    i64::try_from(value).ok()
}

/// `strtod` for the decimal forms LCM files use (and `inf`/`nan`).
fn parse_c_float(s: &str) -> Option<f64> {
    if s.is_empty() || s.contains(['_']) {
        return None;
    }
    s.parse::<f64>().ok()
}

impl Parser {
    fn err<T>(&self, line: usize, msg: impl Into<String>) -> Result<T, Error> {
        Err(Error::definition(&self.file, line, msg))
    }

    fn line(&self) -> usize {
        self.tokens
            .get(self.pos)
            .or_else(|| self.tokens.last())
            .map_or(1, |t| t.line)
    }

    /// Skips comments: leading ones become documentation of the next item, trailing ones
    /// are added to `last`.
    fn skip_comments(&mut self, last: &mut Last, s: Option<&mut Struct>) {
        let mut s = s;
        while let Some(Token {
            tok: Tok::Comment { text, trailing },
            ..
        }) = self.tokens.get(self.pos)
        {
            let (text, trailing) = (text.clone(), *trailing);
            self.pos += 1;
            if text.is_empty() {
                continue;
            }
            if trailing {
                match (&*last, s.as_deref_mut()) {
                    (Last::Members(a, b), Some(st)) => {
                        for m in &mut st.members[*a..*b] {
                            m.doc.push(text.clone());
                        }
                    }
                    (Last::Constants(a, b), Some(st)) => {
                        for c in &mut st.constants[*a..*b] {
                            c.doc.push(text.clone());
                        }
                    }
                    (Last::Struct, Some(st)) => st.doc.push(text.clone()),
                    _ => self.pending_doc.push(text),
                }
            } else {
                self.pending_doc.push(text);
            }
        }
    }

    fn next(&mut self, what: &str) -> Result<Token, Error> {
        let mut last = Last::Nothing;
        self.skip_comments(&mut last, None);
        match self.tokens.get(self.pos) {
            Some(t) => {
                self.pos += 1;
                Ok(t.clone())
            }
            None => self.err(self.line(), format!("end of file while looking for {what}")),
        }
    }

    fn peek_is(&self, c: char) -> bool {
        let mut i = self.pos;
        while let Some(t) = self.tokens.get(i) {
            match &t.tok {
                Tok::Comment { .. } => i += 1,
                Tok::Punct(p) => return *p == c,
                Tok::Word(_) => return false,
            }
        }
        false
    }

    fn word(&mut self, what: &str) -> Result<(String, usize), Error> {
        let t = self.next(what)?;
        match t.tok {
            Tok::Word(w) => Ok((w, t.line)),
            Tok::Punct(c) => self.err(t.line, format!("expected {what}, found `{c}`")),
            Tok::Comment { .. } => self.err(t.line, format!("expected {what}")),
        }
    }

    fn expect(&mut self, c: char) -> Result<(), Error> {
        let t = self.next(&format!("`{c}`"))?;
        match t.tok {
            Tok::Punct(p) if p == c => Ok(()),
            Tok::Punct(p) => self.err(t.line, format!("expected `{c}`, found `{p}`")),
            Tok::Word(w) => self.err(t.line, format!("expected `{c}`, found `{w}`")),
            Tok::Comment { .. } => self.err(t.line, format!("expected `{c}`")),
        }
    }

    fn type_name(&self, written: &str) -> TypeName {
        match written.rsplit_once('.') {
            Some((package, name)) => TypeName {
                package: package.to_owned(),
                name: name.to_owned(),
            },
            None => TypeName {
                package: self.package.clone(),
                name: written.to_owned(),
            },
        }
    }

    fn parse_file(&mut self) -> Result<Vec<Struct>, Error> {
        let mut structs: Vec<Struct> = Vec::new();
        loop {
            let mut last = Last::Nothing;
            self.skip_comments(&mut last, None);
            if self.pos >= self.tokens.len() {
                return Ok(structs);
            }
            let (kw, line) = self.word("`package` or `struct`")?;
            match kw.as_str() {
                "package" => {
                    let (name, line) = self.word("package name")?;
                    if !is_type_name(&name) {
                        return self.err(line, format!("invalid package name `{name}`"));
                    }
                    self.package = name;
                    self.expect(';')?;
                    self.pending_doc.clear();
                }
                "struct" => {
                    let s = self.parse_struct(line)?;
                    if let Some(prior) = structs.iter().find(|p| p.name == s.name) {
                        return self.err(
                            line,
                            format!(
                                "duplicate type {} (first declared on line {})",
                                s.name.full(),
                                prior.line
                            ),
                        );
                    }
                    structs.push(s);
                }
                "enum" => {
                    return self.err(
                        line,
                        "enums are not supported (deprecated in LCM); use integer constants",
                    );
                }
                other => {
                    return self.err(
                        line,
                        format!("expected `package` or `struct`, found `{other}`"),
                    );
                }
            }
        }
    }

    fn parse_struct(&mut self, line: usize) -> Result<Struct, Error> {
        let doc = std::mem::take(&mut self.pending_doc);
        let (name, name_line) = self.word("struct name")?;
        if !is_type_name(&name) {
            return self.err(name_line, format!("invalid struct name `{name}`"));
        }
        let mut s = Struct {
            name: self.type_name(&name),
            members: Vec::new(),
            constants: Vec::new(),
            doc,
            file: self.file.clone(),
            line,
        };
        self.expect('{')?;
        let mut last = Last::Struct;
        loop {
            self.skip_comments(&mut last, Some(&mut s));
            if self.peek_is('}') {
                self.pos += 1;
                break;
            }
            let (word, line) = self.word("a member type, `const` or `}`")?;
            match word.as_str() {
                "const" => {
                    let a = s.constants.len();
                    self.parse_const(&mut s)?;
                    last = Last::Constants(a, s.constants.len());
                }
                "struct" | "enum" => {
                    return self.err(
                        line,
                        format!("nested `{word}` declarations are not supported"),
                    );
                }
                _ => {
                    let a = s.members.len();
                    self.parse_member(&mut s, &word, line)?;
                    last = Last::Members(a, s.members.len());
                }
            }
            // Trailing comments right after the `;` document what was just declared.
            self.skip_comments(&mut last, Some(&mut s));
        }
        self.pending_doc.clear();
        Ok(s)
    }

    fn check_new_name(&self, s: &Struct, name: &str, line: usize) -> Result<(), Error> {
        if !is_identifier(name) {
            return self.err(
                line,
                format!("invalid member name `{name}`: must match [A-Za-z_][A-Za-z0-9_]*"),
            );
        }
        if s.members.iter().any(|m| m.name == name) || s.constants.iter().any(|c| c.name == name) {
            return self.err(
                line,
                format!("duplicate member name `{name}` in {}", s.name.full()),
            );
        }
        Ok(())
    }

    fn parse_const(&mut self, s: &mut Struct) -> Result<(), Error> {
        let (ty_word, line) = self.word("constant type")?;
        let ty = match Primitive::from_lcm_name(&ty_word) {
            Some(p) if p.is_integer() || matches!(p, Primitive::F32 | Primitive::F64) => p,
            _ => {
                return self.err(
                    line,
                    format!(
                        "invalid type for const: `{ty_word}` (int8_t..int64_t, float or double)"
                    ),
                );
            }
        };
        loop {
            let doc = std::mem::take(&mut self.pending_doc);
            let (name, line) = self.word("constant name")?;
            self.check_new_name(s, &name, line)?;
            self.expect('=')?;
            let (written, line) = self.word("constant value")?;
            let value = if ty.is_integer() {
                let v = parse_c_integer(&written).ok_or_else(|| {
                    Error::definition(
                        &self.file,
                        line,
                        format!("expected an integer value for `{name}`, found `{written}`"),
                    )
                })?;
                let (lo, hi) = match ty {
                    Primitive::I8 => (i64::from(i8::MIN), i64::from(i8::MAX)),
                    Primitive::I16 => (i64::from(i16::MIN), i64::from(i16::MAX)),
                    Primitive::I32 => (i64::from(i32::MIN), i64::from(i32::MAX)),
                    _ => (i64::MIN, i64::MAX),
                };
                if v < lo || v > hi {
                    return self.err(
                        line,
                        format!("integer value {written} out of range for {ty_word}"),
                    );
                }
                ConstValue::Int(v)
            } else {
                let v = parse_c_float(&written).ok_or_else(|| {
                    Error::definition(
                        &self.file,
                        line,
                        format!("expected a floating point value for `{name}`, found `{written}`"),
                    )
                })?;
                if ty == Primitive::F32 && v.is_finite() && v.abs() > f64::from(f32::MAX) {
                    return self.err(
                        line,
                        format!("floating point value {written} out of range for float"),
                    );
                }
                ConstValue::Float(v)
            };
            s.constants.push(Constant {
                name,
                ty,
                value,
                written,
                doc,
            });
            if self.peek_is(',') {
                self.pos += 1;
                continue;
            }
            return self.expect(';');
        }
    }

    fn parse_member(&mut self, s: &mut Struct, ty_word: &str, line: usize) -> Result<(), Error> {
        if !is_type_name(ty_word) {
            return self.err(line, format!("invalid type name `{ty_word}`"));
        }
        let ty = match Primitive::from_lcm_name(ty_word) {
            Some(p) => TypeRef::Primitive(p),
            None if ty_word == "int" || ty_word.starts_with("uint") => {
                return self.err(line, format!("unknown type `{ty_word}`: LCM has int8_t, int16_t, int32_t, int64_t (signed only)"));
            }
            None => TypeRef::Struct(self.type_name(ty_word)),
        };
        loop {
            let doc = std::mem::take(&mut self.pending_doc);
            let (name, line) = self.word("member name")?;
            self.check_new_name(s, &name, line)?;
            let mut dims = Vec::new();
            while self.peek_is('[') {
                self.pos += 1;
                let t = self.next("array size")?;
                let (size, line) = match t.tok {
                    Tok::Word(w) => (w, t.line),
                    _ => {
                        return self.err(
                            t.line,
                            format!("array `{name}`: the size must be a constant or a member name"),
                        );
                    }
                };
                if size.starts_with(|c: char| c.is_ascii_digit()) {
                    match parse_c_integer(&size) {
                        Some(n) if n > 0 => dims.push(Dim::Const {
                            size: usize::try_from(n).map_err(|_| Error::definition(&self.file, line, "array size too large"))?,
                            written: size,
                        }),
                        Some(_) => return self.err(line, format!("array `{name}`: constant array size must be > 0 (use a length member for empty arrays)")),
                        None => return self.err(line, format!("array `{name}`: invalid constant size `{size}`")),
                    }
                } else {
                    match s.members.iter().find(|m| m.name == size) {
                        Some(m) if !m.dims.is_empty() => {
                            return self.err(
                                line,
                                format!("array `{name}`: dimension `{size}` must not be an array"),
                            );
                        }
                        Some(Member {
                            ty: TypeRef::Primitive(p),
                            ..
                        }) if p.is_integer() => {
                            dims.push(Dim::Var { member: size });
                        }
                        Some(_) => {
                            return self.err(line, format!("array `{name}`: dimension `{size}` must be an integer type (int8_t..int64_t)"));
                        }
                        None => {
                            return self.err(line, format!("array `{name}`: unknown length member `{size}` (it must be declared before the array)"));
                        }
                    }
                }
                self.expect(']')?;
            }
            s.members.push(Member {
                name,
                ty: ty.clone(),
                dims,
                doc,
                line,
            });
            if self.peek_is(',') {
                self.pos += 1;
                continue;
            }
            return self.expect(';');
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(src: &str) -> Result<Vec<Struct>, Error> {
        parse_str(src, Path::new("t.lcm"))
    }

    fn parse_err(src: &str) -> String {
        parse(src).unwrap_err().to_string()
    }

    #[test]
    fn c_integers_follow_strtoll() {
        for (s, v) in [
            ("10", Some(10)),
            ("0x10", Some(16)),
            ("010", Some(8)),
            ("-0x7f", Some(-127)),
            ("0", Some(0)),
            ("08", None),
            ("3abc", None),
            ("", None),
        ] {
            assert_eq!(parse_c_integer(s), v, "{s}");
        }
        assert_eq!(parse_c_integer("0x7fffffffffffffff"), Some(i64::MAX));
        assert_eq!(parse_c_integer("-9223372036854775808"), Some(i64::MIN));
        assert_eq!(parse_c_integer("0x8000000000000000"), None);
    }

    #[test]
    fn parses_members_constants_and_docs() {
        let s = parse(
            "package p; /* about a */ struct a_t {\n // the time\n int64_t utime; // trailing\n double x, y[2][3];\n int16_t n; q.b_t bs[n]; c_t c;\n const int8_t A = 1, B = 0x10; const double PI = -3.5e1;\n}\n",
        )
        .unwrap();
        assert_eq!(s.len(), 1);
        let a = &s[0];
        assert_eq!(
            a.name,
            TypeName {
                package: "p".into(),
                name: "a_t".into()
            }
        );
        assert_eq!(a.doc, vec!["about a".to_owned()]);
        assert_eq!(
            a.members[0].doc,
            vec!["the time".to_owned(), "trailing".to_owned()]
        );
        assert_eq!(a.members.len(), 6);
        assert_eq!(
            a.members[2].dims,
            vec![
                Dim::Const {
                    size: 2,
                    written: "2".into()
                },
                Dim::Const {
                    size: 3,
                    written: "3".into()
                }
            ]
        );
        assert_eq!(
            a.members[4].ty,
            TypeRef::Struct(TypeName {
                package: "q".into(),
                name: "b_t".into()
            })
        );
        assert_eq!(a.members[4].dims, vec![Dim::Var { member: "n".into() }]);
        assert_eq!(
            a.members[5].ty,
            TypeRef::Struct(TypeName {
                package: "p".into(),
                name: "c_t".into()
            })
        );
        assert_eq!(a.constants[1].value, ConstValue::Int(16));
        assert_eq!(a.constants[2].value, ConstValue::Float(-35.0));
    }

    #[test]
    fn errors_name_the_line_and_the_problem() {
        let cases = [
            (
                "package p;\nstruct a_t {\n int32_t x;\n int32_t x;\n}",
                "t.lcm:4: duplicate member name `x`",
            ),
            (
                "struct a_t {\n float v[n];\n int32_t n;\n}",
                "t.lcm:2: array `v`: unknown length member `n`",
            ),
            (
                "struct a_t {\n double n;\n float v[n];\n}",
                "t.lcm:3: array `v`: dimension `n` must be an integer",
            ),
            (
                "struct a_t {\n int8_t v[0];\n}",
                "t.lcm:2: array `v`: constant array size must be > 0",
            ),
            (
                "struct a_t {\n const int8_t A = 200;\n}",
                "t.lcm:2: integer value 200 out of range for int8_t",
            ),
            (
                "struct a_t {\n const string S = 1;\n}",
                "t.lcm:2: invalid type for const",
            ),
            (
                "struct a_t {\n int32_t x\n}",
                "t.lcm:3: expected `;`, found `}`",
            ),
            (
                "struct a_t {\n int32_t x;\n}\n;",
                "t.lcm:4: expected `package` or `struct`, found `;`",
            ),
            ("struct a_t {\n int32_t x;", "t.lcm:2: end of file"),
            ("struct a_t {\n int x;\n}", "t.lcm:2: unknown type `int`"),
            ("/* open\n\n", "t.lcm:1: unterminated /* comment"),
            (
                "struct a_t { int32_t x; }\nstruct a_t { int32_t y; }",
                "t.lcm:2: duplicate type a_t",
            ),
        ];
        for (src, want) in cases {
            let got = parse_err(src);
            assert!(
                got.starts_with(want),
                "source {src:?}\n got: {got}\nwant: {want}"
            );
        }
    }
}
