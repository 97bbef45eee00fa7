//! Fingerprints exactly as `lcm-gen` computes them (see `lcmgen.c`: `lcm_struct_hash` and the
//! generated `_hash_recursive` functions).

use crate::ast::{Dim, Struct, TypeName, TypeRef};

/// One hash step on a signed 64-bit value: `((v << 8) ^ (v >> 55)) + c`, arithmetic shift,
/// wrapping, `c` a signed char.
pub fn step(v: i64, c: i8) -> i64 {
    ((v << 8) ^ (v >> 55)).wrapping_add(i64::from(c))
}

/// Hashes a string: its length (as a signed char), then each byte (as a signed char).
pub fn step_str(mut v: i64, s: &str) -> i64 {
    // lcm-gen passes strlen() to a `char` parameter: it wraps modulo 256.
    #[allow(clippy::cast_possible_truncation)]
    let len = s.len() as u8;
    v = step(v, len.cast_signed());
    for b in s.bytes() {
        v = step(v, b.cast_signed());
    }
    v
}

/// The base hash of a struct (its members' names, primitive types and dimensions; not its name).
pub fn base_hash(s: &Struct) -> u64 {
    let mut v: i64 = 0x1234_5678;
    for m in &s.members {
        v = step_str(v, &m.name);
        if let TypeRef::Primitive(p) = m.ty {
            v = step_str(v, p.lcm_name());
        }
        #[allow(clippy::cast_possible_truncation)]
        let ndim = m.dims.len() as u8;
        v = step(v, ndim.cast_signed());
        for d in &m.dims {
            match d {
                Dim::Const { written, .. } => {
                    v = step(v, 0);
                    v = step_str(v, written);
                }
                Dim::Var { member } => {
                    v = step(v, 1);
                    v = step_str(v, member);
                }
            }
        }
    }
    v.cast_unsigned()
}

/// The full fingerprint of `name`: base hash plus the fingerprints of nested struct members
/// (0 for a type already on the path, which breaks recursion), rotated left by one bit.
/// `lookup` finds a struct by name; unknown names contribute 0 (a validated schema has none).
pub fn fingerprint<'a>(name: &TypeName, lookup: &dyn Fn(&TypeName) -> Option<&'a Struct>) -> u64 {
    fn rec<'a>(
        name: &TypeName,
        parents: &mut Vec<TypeName>,
        lookup: &dyn Fn(&TypeName) -> Option<&'a Struct>,
    ) -> u64 {
        if parents.contains(name) {
            return 0;
        }
        let Some(s) = lookup(name) else { return 0 };
        parents.push(name.clone());
        let mut h = base_hash(s);
        for m in &s.members {
            if let TypeRef::Struct(t) = &m.ty {
                h = h.wrapping_add(rec(t, parents, lookup));
            }
        }
        parents.pop();
        h.rotate_left(1)
    }
    rec(name, &mut Vec::new(), lookup)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn worked_example_from_the_notes() {
        let s = crate::parse::parse_str(
            "struct probe_t { int64_t utime; int32_t n; float x[n]; string name; }",
            Path::new("probe.lcm"),
        )
        .unwrap();
        assert_eq!(base_hash(&s[0]), 0xf301_1002_3a75_ff38);
        let name = s[0].name.clone();
        let fp = fingerprint(&name, &|t| s.iter().find(|x| &x.name == t));
        assert_eq!(fp, 0xe602_2004_74eb_fe71);
    }

    #[test]
    fn rotation_is_on_the_unsigned_value() {
        // (h << 1) + ((h >> 63) & 1) == rotate_left(1)
        let h: u64 = 0x8000_0000_0000_0001;
        assert_eq!((h << 1) + ((h >> 63) & 1), h.rotate_left(1));
    }
}
