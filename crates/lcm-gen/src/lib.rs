//! Our Rust back end for the LCM type language.
//!
//! Upstream `lcm-gen` has no Rust output, so this crate parses `.lcm` files the way `lcm-gen`
//! 1.3 does ([`parse`]), computes the same fingerprints ([`fingerprint`]), and emits Rust types
//! that implement `lcm_codec::Message` ([`emit`]). `lhd-msgs` runs it from its build script;
//! the `lcm-gen-rs` binary writes the same code to a file.
//!
//! ```
//! let schema = lcm_gen::Schema::from_sources(&[(
//!     "probe.lcm".into(),
//!     "package demo; struct probe_t { int64_t utime; int32_t n; float x[n]; string name; }".into(),
//! )])
//! .unwrap();
//! let probe = &schema.structs()[0];
//! assert_eq!(schema.fingerprint(&probe.name), 0xe602_2004_74eb_fe71);
//! let code = lcm_gen::emit::generate(&schema, &lcm_gen::emit::Options::default()).unwrap();
//! assert!(code.contains("pub struct Probe"));
//! ```
#![warn(missing_docs)]

pub mod ast;
pub mod emit;
pub mod fingerprint;
pub mod parse;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ast::{Dim, Struct, TypeName, TypeRef};

/// What went wrong while reading definitions or generating code.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A syntax or semantic error in a definition.
    #[error("{}:{line}: {message}", file.display())]
    Definition {
        /// The `.lcm` file.
        file: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    pub(crate) fn definition(file: &Path, line: usize, message: impl Into<String>) -> Self {
        Error::Definition {
            file: file.to_path_buf(),
            line,
            message: message.into(),
        }
    }
}

/// A validated set of struct definitions: every referenced type exists, names are unique and no
/// struct contains itself by value.
#[derive(Debug, Clone)]
pub struct Schema {
    structs: Vec<Struct>,
    index: BTreeMap<TypeName, usize>,
}

impl Schema {
    /// Reads and validates `.lcm` files.
    ///
    /// # Errors
    /// [`Error::Io`] for unreadable files, [`Error::Definition`] for bad definitions.
    pub fn from_files<P: AsRef<Path>>(paths: &[P]) -> Result<Self, Error> {
        let mut sources = Vec::new();
        for p in paths {
            let p = p.as_ref();
            let text = std::fs::read_to_string(p).map_err(|source| Error::Io {
                path: p.to_path_buf(),
                source,
            })?;
            sources.push((p.to_path_buf(), text));
        }
        Self::from_sources(&sources)
    }

    /// Parses and validates definitions given as `(file name, text)` pairs.
    ///
    /// # Errors
    /// [`Error::Definition`] for bad definitions.
    pub fn from_sources(sources: &[(PathBuf, String)]) -> Result<Self, Error> {
        let mut structs: Vec<Struct> = Vec::new();
        let mut index = BTreeMap::new();
        for (path, text) in sources {
            for s in parse::parse_str(text, path)? {
                if let Some(&i) = index.get(&s.name) {
                    let prior: &Struct = &structs[i];
                    return Err(Error::definition(
                        &s.file,
                        s.line,
                        format!(
                            "duplicate type {} (first declared at {}:{})",
                            s.name.full(),
                            prior.file.display(),
                            prior.line
                        ),
                    ));
                }
                index.insert(s.name.clone(), structs.len());
                structs.push(s);
            }
        }
        let schema = Schema { structs, index };
        schema.validate()?;
        Ok(schema)
    }

    fn validate(&self) -> Result<(), Error> {
        for s in &self.structs {
            for m in &s.members {
                if let TypeRef::Struct(t) = &m.ty
                    && !self.index.contains_key(t)
                {
                    return Err(Error::definition(
                        &s.file,
                        m.line,
                        format!(
                            "member `{}` of {}: unknown type {}",
                            m.name,
                            s.name.full(),
                            t.full()
                        ),
                    ));
                }
            }
        }
        // A struct may contain itself only through a variable-length array.
        for s in &self.structs {
            let mut path = Vec::new();
            if let Some((m_line, m_name)) = self.by_value_cycle(&s.name, &s.name, &mut path) {
                return Err(Error::definition(
                    &s.file,
                    m_line,
                    format!(
                        "{} contains itself by value (member `{m_name}`, via {}); only a variable-length array may hold it",
                        s.name.full(),
                        path.iter()
                            .map(TypeName::full)
                            .collect::<Vec<_>>()
                            .join(" -> ")
                    ),
                ));
            }
        }
        Ok(())
    }

    fn by_value_cycle(
        &self,
        root: &TypeName,
        at: &TypeName,
        path: &mut Vec<TypeName>,
    ) -> Option<(usize, String)> {
        let s = self.get(at)?;
        for m in &s.members {
            let TypeRef::Struct(t) = &m.ty else { continue };
            if m.dims.iter().any(|d| matches!(d, Dim::Var { .. })) {
                continue;
            }
            if t == root {
                path.push(t.clone());
                return Some((m.line, m.name.clone()));
            }
            if path.contains(t) {
                continue;
            }
            path.push(t.clone());
            if let Some(found) = self.by_value_cycle(root, t, path) {
                return Some(found);
            }
            path.pop();
        }
        None
    }

    /// All structs, in the order of the files and declarations.
    pub fn structs(&self) -> &[Struct] {
        &self.structs
    }

    /// A struct by name.
    pub fn get(&self, name: &TypeName) -> Option<&Struct> {
        self.index.get(name).map(|&i| &self.structs[i])
    }

    /// `lcm-gen`'s fingerprint of a type (0 for an unknown name).
    pub fn fingerprint(&self, name: &TypeName) -> u64 {
        fingerprint::fingerprint(name, &|t| self.get(t))
    }

    /// The smallest encoded size of a member's value, in bytes (0 when it has a variable
    /// dimension).
    pub fn min_size(&self, ty: &TypeRef, dims: &[Dim]) -> usize {
        let mut n = 1usize;
        for d in dims {
            match d {
                Dim::Const { size, .. } => n = n.saturating_mul(*size),
                Dim::Var { .. } => return 0,
            }
        }
        let elem = match ty {
            TypeRef::Primitive(p) => p.wire_size().unwrap_or(5),
            TypeRef::Struct(t) => self.struct_min_size(t),
        };
        n.saturating_mul(elem)
    }

    /// The smallest encoded body size of a struct.
    pub fn struct_min_size(&self, name: &TypeName) -> usize {
        // Validation rules out by-value cycles, so this recursion ends.
        self.get(name).map_or(0, |s| {
            s.members
                .iter()
                .map(|m| self.min_size(&m.ty, &m.dims))
                .fold(0, usize::saturating_add)
        })
    }
}
