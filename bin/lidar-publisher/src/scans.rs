//! Recorded scans: PCD (ASCII and binary) and PLY (ASCII, binary little and big endian) files.
//!
//! Only the `x`, `y`, `z` (and, when present, `intensity`) fields are read. Points with a
//! non-finite coordinate are dropped and counted. Malformed files give a typed error, never a
//! panic.

use std::path::{Path, PathBuf};

/// One scan read from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// Points, m, in the file's frame.
    pub points: Vec<[f32; 3]>,
    /// Intensity per point when the file has it.
    pub intensity: Option<Vec<f32>>,
    /// Points dropped because a coordinate was NaN or infinite.
    pub dropped_nan: usize,
}

/// Why a scan file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ScanError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a valid scan.
    #[error("{path}: {reason}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// The scan files of a folder (`.pcd`, `.ply`, case-insensitive), sorted by name.
pub fn list(dir: &Path) -> Result<Vec<PathBuf>, ScanError> {
    let rd = std::fs::read_dir(dir).map_err(|source| ScanError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut files: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| e.eq_ignore_ascii_case("pcd") || e.eq_ignore_ascii_case("ply"))
        })
        .collect();
    files.sort();
    Ok(files)
}

/// Reads a `.pcd` or `.ply` file (chosen by its first bytes).
pub fn read(path: &Path) -> Result<Scan, ScanError> {
    let bytes = std::fs::read(path).map_err(|source| ScanError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let r = if bytes.starts_with(b"ply") {
        parse_ply(&bytes)
    } else {
        parse_pcd(&bytes)
    };
    r.map_err(|reason| ScanError::Format {
        path: path.to_path_buf(),
        reason,
    })
}

/// A scalar type of a field.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn read(self, b: &[u8], big_endian: bool) -> f64 {
        macro_rules! rd {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if big_endian {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }) as f64
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => rd!(i16, 2),
            Scalar::U16 => rd!(u16, 2),
            Scalar::I32 => rd!(i32, 4),
            Scalar::U32 => rd!(u32, 4),
            Scalar::F32 => rd!(f32, 4),
            Scalar::F64 => rd!(f64, 8),
        }
    }
}

/// A field of a record: name, type, element count.
#[derive(Debug, Clone)]
struct Field {
    name: String,
    ty: Scalar,
    count: usize,
}

/// Index of the record's x, y, z (and intensity) fields, with their byte offsets.
struct Layout {
    offsets: Vec<usize>,
    record: usize,
    xyz: [usize; 3],
    intensity: Option<usize>,
}

fn layout(fields: &[Field]) -> Result<Layout, String> {
    let mut offsets = Vec::with_capacity(fields.len());
    let mut off = 0usize;
    for f in fields {
        offsets.push(off);
        off = off
            .checked_add(f.ty.size().checked_mul(f.count).ok_or("field too large")?)
            .ok_or("record too large")?;
    }
    let find = |n: &str| fields.iter().position(|f| f.name == n);
    let xyz = match (find("x"), find("y"), find("z")) {
        (Some(x), Some(y), Some(z)) => [x, y, z],
        _ => return Err("no x, y and z fields".into()),
    };
    Ok(Layout {
        offsets,
        record: off,
        xyz,
        intensity: find("intensity"),
    })
}

#[derive(Default)]
struct Collect {
    points: Vec<[f32; 3]>,
    intensity: Vec<f32>,
    dropped: usize,
}

impl Collect {
    fn push(&mut self, p: [f64; 3], i: Option<f64>) {
        if p.iter().all(|v| v.is_finite()) {
            self.points.push([p[0] as f32, p[1] as f32, p[2] as f32]);
            if let Some(i) = i {
                self.intensity.push(i as f32);
            }
        } else {
            self.dropped += 1;
        }
    }

    fn finish(self, has_intensity: bool) -> Scan {
        Scan {
            points: self.points,
            intensity: has_intensity.then_some(self.intensity),
            dropped_nan: self.dropped,
        }
    }
}

/// Splits the header (text lines up to and including the one `is_last` accepts) from the body.
fn split_header(
    bytes: &[u8],
    is_last: impl Fn(&str) -> bool,
) -> Result<(Vec<String>, &[u8]), String> {
    let mut lines = Vec::new();
    let mut pos = 0;
    while pos < bytes.len() {
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |e| pos + e);
        let line = std::str::from_utf8(&bytes[pos..end])
            .map_err(|_| "header is not text".to_string())?
            .trim()
            .to_string();
        pos = (end + 1).min(bytes.len());
        let last = is_last(&line);
        lines.push(line);
        if last {
            return Ok((lines, &bytes[pos..]));
        }
        if lines.len() > 1000 {
            break;
        }
    }
    Err("header not terminated".into())
}

fn parse_pcd(bytes: &[u8]) -> Result<Scan, String> {
    let (lines, body) = split_header(bytes, |l| l.starts_with("DATA"))?;
    let mut names = Vec::new();
    let mut sizes = Vec::new();
    let mut types = Vec::new();
    let mut counts = Vec::new();
    let mut points: Option<usize> = None;
    let mut width_height = (None::<usize>, None::<usize>);
    let mut data = "";
    for l in &lines {
        let mut it = l.split_whitespace();
        let key = it.next().unwrap_or("");
        let rest: Vec<&str> = it.collect();
        let nums = |v: &[&str]| -> Result<Vec<usize>, String> {
            v.iter()
                .map(|s| {
                    s.parse::<usize>()
                        .map_err(|_| format!("bad number `{s}` in `{l}`"))
                })
                .collect()
        };
        match key {
            "FIELDS" => names = rest.iter().map(|s| s.to_string()).collect(),
            "SIZE" => sizes = nums(&rest)?,
            "TYPE" => types = rest.iter().map(|s| s.to_string()).collect(),
            "COUNT" => counts = nums(&rest)?,
            "POINTS" => points = nums(&rest)?.first().copied(),
            "WIDTH" => width_height.0 = nums(&rest)?.first().copied(),
            "HEIGHT" => width_height.1 = nums(&rest)?.first().copied(),
            "DATA" => data = rest.first().copied().unwrap_or(""),
            _ => {}
        }
    }
    if names.is_empty() || sizes.len() != names.len() || types.len() != names.len() {
        return Err("FIELDS, SIZE and TYPE must list the same number of fields".into());
    }
    if counts.is_empty() {
        counts = vec![1; names.len()];
    }
    if counts.len() != names.len() {
        return Err("COUNT must list one count per field".into());
    }
    let mut fields = Vec::with_capacity(names.len());
    for i in 0..names.len() {
        let ty = match (types[i].as_str(), sizes[i]) {
            ("F", 4) => Scalar::F32,
            ("F", 8) => Scalar::F64,
            ("I", 1) => Scalar::I8,
            ("I", 2) => Scalar::I16,
            ("I", 4) => Scalar::I32,
            ("U", 1) => Scalar::U8,
            ("U", 2) => Scalar::U16,
            ("U", 4) => Scalar::U32,
            (t, s) => return Err(format!("unsupported field type {t}{s} for `{}`", names[i])),
        };
        fields.push(Field {
            name: names[i].clone(),
            ty,
            count: counts[i],
        });
    }
    let n = match (points, width_height) {
        (Some(n), _) => n,
        (None, (Some(w), Some(h))) => w.checked_mul(h).ok_or("WIDTH * HEIGHT overflows")?,
        _ => return Err("no POINTS (or WIDTH and HEIGHT)".into()),
    };
    let lay = layout(&fields)?;
    let mut out = Collect::default();
    match data {
        "ascii" => {
            let text = std::str::from_utf8(body).map_err(|_| "ASCII data is not text")?;
            // Column of each field's first element in a line.
            let mut col = Vec::with_capacity(fields.len());
            let mut c = 0;
            for f in &fields {
                col.push(c);
                c += f.count;
            }
            let mut read = 0;
            for line in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
                if read == n {
                    break;
                }
                let vals: Vec<&str> = line.split_whitespace().collect();
                if vals.len() < c {
                    return Err(format!("point {read}: {} values, {c} expected", vals.len()));
                }
                let num = |k: usize| -> Result<f64, String> {
                    let s = vals[col[k]];
                    match s.to_ascii_lowercase().as_str() {
                        "nan" | "-nan" => Ok(f64::NAN),
                        _ => s
                            .parse::<f64>()
                            .map_err(|_| format!("point {read}: bad value `{s}`")),
                    }
                };
                let p = [num(lay.xyz[0])?, num(lay.xyz[1])?, num(lay.xyz[2])?];
                let i = lay.intensity.map(num).transpose()?;
                out.push(p, i);
                read += 1;
            }
            if read < n {
                return Err(format!("{read} points of {n}"));
            }
        }
        "binary" => {
            let need = n.checked_mul(lay.record).ok_or("POINTS too large")?;
            if body.len() < need {
                return Err(format!(
                    "binary data has {} bytes, {need} needed",
                    body.len()
                ));
            }
            for r in 0..n {
                let rec = &body[r * lay.record..(r + 1) * lay.record];
                let get = |k: usize| fields[k].ty.read(&rec[lay.offsets[k]..], false);
                let p = [get(lay.xyz[0]), get(lay.xyz[1]), get(lay.xyz[2])];
                out.push(p, lay.intensity.map(get));
            }
        }
        other => return Err(format!("unsupported DATA `{other}` (ascii and binary are)")),
    }
    Ok(out.finish(lay.intensity.is_some()))
}

fn ply_type(t: &str) -> Option<Scalar> {
    Some(match t {
        "char" | "int8" => Scalar::I8,
        "uchar" | "uint8" => Scalar::U8,
        "short" | "int16" => Scalar::I16,
        "ushort" | "uint16" => Scalar::U16,
        "int" | "int32" => Scalar::I32,
        "uint" | "uint32" => Scalar::U32,
        "float" | "float32" => Scalar::F32,
        "double" | "float64" => Scalar::F64,
        _ => return None,
    })
}

fn parse_ply(bytes: &[u8]) -> Result<Scan, String> {
    let (lines, body) = split_header(bytes, |l| l == "end_header")?;
    let mut format = "";
    let mut n = None;
    let mut fields = Vec::new();
    let mut in_vertex = false;
    let mut elements = 0;
    for l in &lines {
        let w: Vec<&str> = l.split_whitespace().collect();
        match w.as_slice() {
            ["format", f, ..] => format = f,
            ["element", name, count] => {
                elements += 1;
                in_vertex = *name == "vertex";
                if in_vertex {
                    if elements != 1 {
                        return Err("the vertex element must come first".into());
                    }
                    n = Some(
                        count
                            .parse::<usize>()
                            .map_err(|_| format!("bad count in `{l}`"))?,
                    );
                }
            }
            ["property", "list", ..] if in_vertex => {
                return Err("list properties in the vertex element are not supported".into());
            }
            ["property", ty, name] if in_vertex => {
                let ty = ply_type(ty).ok_or_else(|| format!("unknown property type in `{l}`"))?;
                fields.push(Field {
                    name: name.to_string(),
                    ty,
                    count: 1,
                });
            }
            _ => {}
        }
    }
    let n = n.ok_or("no vertex element")?;
    let lay = layout(&fields)?;
    let mut out = Collect::default();
    match format {
        "ascii" => {
            let text = std::str::from_utf8(body).map_err(|_| "ASCII data is not text")?;
            let mut read = 0;
            for line in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
                if read == n {
                    break;
                }
                let vals: Vec<&str> = line.split_whitespace().collect();
                if vals.len() < fields.len() {
                    return Err(format!(
                        "vertex {read}: {} values, {} expected",
                        vals.len(),
                        fields.len()
                    ));
                }
                let num = |k: usize| -> Result<f64, String> {
                    let s = vals[k];
                    match s.to_ascii_lowercase().as_str() {
                        "nan" | "-nan" => Ok(f64::NAN),
                        _ => s
                            .parse::<f64>()
                            .map_err(|_| format!("vertex {read}: bad value `{s}`")),
                    }
                };
                let p = [num(lay.xyz[0])?, num(lay.xyz[1])?, num(lay.xyz[2])?];
                let i = lay.intensity.map(num).transpose()?;
                out.push(p, i);
                read += 1;
            }
            if read < n {
                return Err(format!("{read} vertices of {n}"));
            }
        }
        "binary_little_endian" | "binary_big_endian" => {
            let be = format == "binary_big_endian";
            let need = n.checked_mul(lay.record).ok_or("vertex count too large")?;
            if body.len() < need {
                return Err(format!(
                    "binary data has {} bytes, {need} needed",
                    body.len()
                ));
            }
            for r in 0..n {
                let rec = &body[r * lay.record..(r + 1) * lay.record];
                let get = |k: usize| fields[k].ty.read(&rec[lay.offsets[k]..], be);
                let p = [get(lay.xyz[0]), get(lay.xyz[1]), get(lay.xyz[2])];
                out.push(p, lay.intensity.map(get));
            }
        }
        other => return Err(format!("unsupported PLY format `{other}`")),
    }
    Ok(out.finish(lay.intensity.is_some()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts() -> Vec<[f32; 3]> {
        vec![[1.0, 2.0, 3.0], [-0.5, 0.25, 7.125], [10.0, -3.0, 0.0]]
    }

    #[test]
    fn pcd_ascii_with_nan_and_intensity() {
        let text = "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\n\
                    COUNT 1 1 1 1\nWIDTH 4\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 4\nDATA ascii\n\
                    1 2 3 9\n-0.5 0.25 7.125 8\nnan 1 1 7\n10 -3 0 6\n";
        let s = parse_pcd(text.as_bytes()).unwrap();
        assert_eq!(s.points, pts());
        assert_eq!(s.intensity, Some(vec![9.0, 8.0, 6.0]));
        assert_eq!(s.dropped_nan, 1);
    }

    #[test]
    fn pcd_binary_with_doubles_and_padding_fields() {
        let mut b = b"VERSION 0.7\nFIELDS rgb x y z\nSIZE 4 8 8 8\nTYPE U F F F\nCOUNT 1 1 1 1\nWIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA binary\n".to_vec();
        for p in pts() {
            b.extend(7u32.to_le_bytes());
            for v in p {
                b.extend((v as f64).to_le_bytes());
            }
        }
        let s = parse_pcd(&b).unwrap();
        assert_eq!(s.points, pts());
        assert_eq!(s.intensity, None);
        // Truncated body: an error, not a panic.
        assert!(parse_pcd(&b[..b.len() - 3]).is_err());
    }

    #[test]
    fn ply_ascii_and_binary() {
        let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                    element face 0\nproperty list uchar int vertex_indices\nend_header\n1 2 3\n-0.5 0.25 7.125\n10 -3 0\n";
        assert_eq!(parse_ply(text.as_bytes()).unwrap().points, pts());
        for be in [false, true] {
            let fmt = if be {
                "binary_big_endian"
            } else {
                "binary_little_endian"
            };
            let mut b = format!(
                "ply\nformat {fmt} 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty uchar intensity\nend_header\n"
            )
            .into_bytes();
            for (k, p) in pts().iter().enumerate() {
                for v in p {
                    b.extend(if be { v.to_be_bytes() } else { v.to_le_bytes() });
                }
                b.push(k as u8);
            }
            let s = parse_ply(&b).unwrap();
            assert_eq!(s.points, pts());
            assert_eq!(s.intensity, Some(vec![0.0, 1.0, 2.0]));
        }
    }

    #[test]
    fn malformed_files_are_errors() {
        for bad in [
            &b""[..],
            b"ply\nformat ascii 1.0\n",
            b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nend_header\n1\n2\n",
            b"ply\nformat ascii 1.0\nelement vertex 99999999999\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
            b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 2\nDATA binary_compressed\n",
            b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nPOINTS 2\nDATA ascii\n1 2 3\n",
            b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 2\nDATA ascii\n1 2 3\n",
            b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 18446744073709551615\nDATA binary\n",
        ] {
            let r = if bad.starts_with(b"ply") { parse_ply(bad) } else { parse_pcd(bad) };
            assert!(r.is_err(), "{:?}", String::from_utf8_lossy(bad));
        }
    }
}
