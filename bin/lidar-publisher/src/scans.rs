//! Recorded scans: PCD files (`DATA ascii`, `binary` and `binary_compressed`, the format PCL
//! writes by default; any field types, PCL's `_` padding fields, organised clouds) read with
//! `pcd-rs`, and PLY files (ASCII, binary little- and big-endian) read with `ply-rs-bw`.
//!
//! Only the `x`, `y`, `z` (and, when present, `intensity`) values are kept. Points with a
//! non-finite coordinate (the NaN of an organised cloud's empty pixels) are dropped and counted.
//! A malformed file is a typed error naming it, never a panic; the declared sizes of a binary
//! PCD body are checked against the file before anything is allocated for it.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use pcd_rs::{DataKind, DynReader, Field, PcdMeta};
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{DefaultElement, Property};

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

/// Why a scan file (or folder) could not be read.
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
    /// The folder has no `.pcd` or `.ply` file.
    #[error("no .pcd or .ply files in {0}")]
    Empty(PathBuf),
    /// No file of the folder could be read.
    #[error("no readable scan in {dir} ({} files): {}", .failures.len(), .failures.join("; "))]
    NoneReadable {
        /// The folder.
        dir: PathBuf,
        /// Why each file failed.
        failures: Vec<String>,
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

/// The scan files of a folder, checked at start: at least one of them reads.
#[derive(Debug, Clone)]
pub struct ScanFolder {
    /// Its scan files, sorted by name.
    pub files: Vec<PathBuf>,
}

impl ScanFolder {
    /// Lists `dir` and reads its files in order until one reads; an error naming the folder and
    /// why each file failed when none does (or when there is none).
    pub fn open(dir: &Path) -> Result<ScanFolder, ScanError> {
        let files = list(dir)?;
        if files.is_empty() {
            return Err(ScanError::Empty(dir.to_path_buf()));
        }
        let mut failures = Vec::new();
        for f in &files {
            match read(f) {
                Ok(_) => break,
                Err(e) => failures.push(e.to_string()),
            }
        }
        if failures.len() == files.len() {
            return Err(ScanError::NoneReadable {
                dir: dir.to_path_buf(),
                failures,
            });
        }
        Ok(ScanFolder { files })
    }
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

/// Collects points, dropping non-finite ones.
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

/// The first value of a PCD field as f64.
fn pcd_value(f: &Field) -> Option<f64> {
    Some(match f {
        Field::I8(v) => f64::from(*v.first()?),
        Field::I16(v) => f64::from(*v.first()?),
        Field::I32(v) => f64::from(*v.first()?),
        Field::I64(v) => *v.first()? as f64,
        Field::U8(v) => f64::from(*v.first()?),
        Field::U16(v) => f64::from(*v.first()?),
        Field::U32(v) => f64::from(*v.first()?),
        Field::U64(v) => *v.first()? as f64,
        Field::F32(v) => f64::from(*v.first()?),
        Field::F64(v) => *v.first()?,
    })
}

/// Checks a binary body's declared size against what the file holds, before pcd-rs allocates
/// for it.
fn check_pcd_body(bytes: &[u8]) -> Result<PcdMeta, String> {
    let mut cur = Cursor::new(bytes);
    let meta = PcdMeta::from_reader(&mut cur).map_err(|e| e.to_string())?;
    let body = &bytes[(cur.position() as usize).min(bytes.len())..];
    let record = meta
        .field_defs
        .iter()
        .try_fold(0usize, |acc, f| {
            f.kind
                .byte_size()
                .checked_mul(usize::try_from(f.count).ok()?)
                .and_then(|s| acc.checked_add(s))
        })
        .ok_or("the record size overflows")?;
    let n = usize::try_from(meta.num_points).map_err(|_| "POINTS too large")?;
    let need = n.checked_mul(record).ok_or("POINTS too large")?;
    if meta.width.checked_mul(meta.height) != Some(meta.num_points) {
        return Err(format!(
            "WIDTH {} x HEIGHT {} is not POINTS {}",
            meta.width, meta.height, meta.num_points
        ));
    }
    match meta.data {
        DataKind::Ascii => {}
        DataKind::Binary => {
            if body.len() < need {
                return Err(format!(
                    "binary data has {} bytes, {need} needed",
                    body.len()
                ));
            }
        }
        DataKind::BinaryCompressed => {
            if body.len() < 8 {
                return Err("binary_compressed data without its sizes".into());
            }
            let compressed = u32::from_le_bytes([body[0], body[1], body[2], body[3]]) as usize;
            let uncompressed = u32::from_le_bytes([body[4], body[5], body[6], body[7]]) as usize;
            if compressed > body.len() - 8 {
                return Err(format!(
                    "binary_compressed data of {compressed} bytes declared, {} in the file",
                    body.len() - 8
                ));
            }
            if uncompressed != need {
                return Err(format!(
                    "binary_compressed data decompresses to {uncompressed} bytes, {n} points of {record} bytes need {need}"
                ));
            }
        }
    }
    Ok(meta)
}

fn parse_pcd(bytes: &[u8]) -> Result<Scan, String> {
    let meta = check_pcd_body(bytes)?;
    // pcd-rs leaves PCL's padding fields (`_`) out of its records: index among the others.
    let find = |n: &str| {
        meta.field_defs
            .iter()
            .filter(|f| !f.is_padding())
            .position(|f| f.name == n)
    };
    let (Some(x), Some(y), Some(z)) = (find("x"), find("y"), find("z")) else {
        return Err("no x, y and z fields".into());
    };
    let ii = find("intensity");
    let reader = DynReader::from_bytes(bytes).map_err(|e| e.to_string())?;
    let mut out = Collect::default();
    let mut read = 0u64;
    for rec in reader {
        let rec = rec.map_err(|e| format!("point {read}: {e}"))?;
        let get = |k: usize| rec.0.get(k).and_then(pcd_value).unwrap_or(f64::NAN);
        out.push([get(x), get(y), get(z)], ii.map(get));
        read += 1;
    }
    if read < meta.num_points {
        return Err(format!("{read} points of {}", meta.num_points));
    }
    Ok(out.finish(ii.is_some()))
}

fn ply_value(p: &Property) -> Option<f64> {
    Some(match p {
        Property::Char(v) => f64::from(*v),
        Property::UChar(v) => f64::from(*v),
        Property::Short(v) => f64::from(*v),
        Property::UShort(v) => f64::from(*v),
        Property::Int(v) => f64::from(*v),
        Property::UInt(v) => f64::from(*v),
        Property::Float(v) => f64::from(*v),
        Property::Double(v) => *v,
        _ => return None,
    })
}

fn parse_ply(bytes: &[u8]) -> Result<Scan, String> {
    let parser = Parser::<DefaultElement>::new();
    let ply = parser
        .read_ply(&mut Cursor::new(bytes))
        .map_err(|e| e.to_string())?;
    let def = ply
        .header
        .elements
        .get("vertex")
        .ok_or("no vertex element")?;
    for k in ["x", "y", "z"] {
        match def.properties.get(k) {
            Some(_) => {}
            None => return Err(format!("the vertex element has no `{k}` property")),
        }
    }
    let has_i = def.properties.contains_key("intensity");
    let vertices = ply.payload.get("vertex").map_or(&[][..], Vec::as_slice);
    if vertices.len() != def.count {
        return Err(format!("{} vertices of {}", vertices.len(), def.count));
    }
    let mut out = Collect::default();
    for (k, v) in vertices.iter().enumerate() {
        let get = |n: &str| {
            v.get(n)
                .and_then(ply_value)
                .ok_or_else(|| format!("vertex {k}: `{n}` is not a number"))
        };
        let i = if has_i { Some(get("intensity")?) } else { None };
        out.push([get("x")?, get("y")?, get("z")?], i);
    }
    Ok(out.finish(has_i))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts() -> Vec<[f32; 3]> {
        vec![[1.0, 2.0, 3.0], [-0.5, 0.25, 7.125], [10.0, -3.0, 0.0]]
    }

    fn fixtures() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/pcl")
    }

    #[test]
    fn every_pcl_fixture_reads_with_its_counts() {
        // (file, points kept, NaN points dropped, intensity?). The organised 640 x 480 depth
        // frames have NaN where the camera saw nothing; counts from the files' headers
        // (POINTS) and a separate count of their finite points (Open3D, remove_non_finite).
        let cases = [
            ("frame_20121214T142255.814212.pcd", 271_575, 35_625),
            ("frame_20121214T142256.068683.pcd", 271_395, 35_805),
            ("frame_20121214T142256.332395.pcd", 271_328, 35_872),
            ("car6.pcd", 10_031, 0),
            ("bunny.pcd", 397, 0),
            ("cube.ply", 24, 0),
        ];
        for (f, kept, nan) in cases {
            let s = read(&fixtures().join(f)).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!((s.points.len(), s.dropped_nan), (kept, nan), "{f}");
            assert!(s.intensity.is_none());
            assert!(s.points.iter().flatten().all(|v| v.is_finite()));
        }
        // The car is 70-80 m away; the bunny is 15 cm tall; the cube a unit cube.
        let car = read(&fixtures().join("car6.pcd")).unwrap();
        let r: Vec<f32> = car
            .points
            .iter()
            .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt())
            .collect();
        assert!(
            r.iter().all(|&r| (60.0..90.0).contains(&r)),
            "{:?}",
            r.iter().cloned().fold(f32::MAX, f32::min)
        );
        let bunny = read(&fixtures().join("bunny.pcd")).unwrap();
        assert_eq!(bunny.points[0], [0.0054216, 0.11349, 0.040749]);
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
    fn pcd_binary_with_doubles_padding_and_counts() {
        // PCL's padding fields (`_`) and a field with COUNT 3 between the coordinates.
        let mut b = b"VERSION 0.7\nFIELDS rgb x _ y z normal\nSIZE 4 8 1 8 8 4\nTYPE U F U F F F\nCOUNT 1 1 3 1 1 3\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA binary\n".to_vec();
        for p in pts() {
            b.extend(7u32.to_le_bytes());
            b.extend(f64::from(p[0]).to_le_bytes());
            b.extend([0u8; 3]);
            b.extend(f64::from(p[1]).to_le_bytes());
            b.extend(f64::from(p[2]).to_le_bytes());
            b.extend([0u8; 12]);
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
        let compressed = {
            let mut b = b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA binary_compressed\n".to_vec();
            // Declares 4 GB of compressed data.
            b.extend(u32::MAX.to_le_bytes());
            b.extend(24u32.to_le_bytes());
            b
        };
        for bad in [
            &b""[..],
            b"ply\nformat ascii 1.0\n",
            b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nend_header\n1\n2\n",
            b"ply\nformat ascii 1.0\nelement vertex 99999999999\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
            b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA binary_compressed\n",
            &compressed,
            b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nPOINTS 2\nDATA ascii\n1 2 3\n",
            b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1 2 3\n",
            b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 18446744073709551615\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 18446744073709551615\nDATA binary\n",
            b"VERSION 0.7\nFIELDS a b c\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1\nDATA ascii\n1 2 3\n",
        ] {
            let r = if bad.starts_with(b"ply") { parse_ply(bad) } else { parse_pcd(bad) };
            assert!(r.is_err(), "{:?}", String::from_utf8_lossy(bad));
        }
    }

    #[test]
    fn a_folder_without_a_readable_scan_is_an_error_naming_each_file() {
        let dir = tempfile::tempdir().unwrap();
        let e = ScanFolder::open(dir.path()).unwrap_err();
        assert!(matches!(e, ScanError::Empty(_)), "{e}");
        std::fs::write(dir.path().join("a.pcd"), b"not a pcd").unwrap();
        std::fs::write(dir.path().join("b.ply"), b"ply\nformat ascii 1.0\n").unwrap();
        let e = ScanFolder::open(dir.path()).unwrap_err().to_string();
        assert!(e.contains(&dir.path().display().to_string()), "{e}");
        assert!(e.contains("a.pcd") && e.contains("b.ply"), "{e}");
        std::fs::copy(fixtures().join("cube.ply"), dir.path().join("c.ply")).unwrap();
        let f = ScanFolder::open(dir.path()).unwrap();
        assert_eq!(f.files.len(), 3);
    }
}
