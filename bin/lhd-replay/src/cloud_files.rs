//! One `point_cloud_t` as a PCD file (pcd-rs: `ascii`, `binary`, `binary_compressed`) or a PLY
//! file (ply-rs-bw: ASCII or binary little-endian), with the fields PCL and Open3D know:
//! `x y z` (float), then `intensity` (float), `label` (int16) and `role` (int8) when the cloud
//! has them. Unorganised: WIDTH = the point count, HEIGHT = 1.

use std::io::{Cursor, Write};

use anyhow::{Context, Result, bail};
use lhd_msgs::PointCloud;
use pcd_rs::{DataKind, DynRecord, DynWriter, Field, Schema, ValueKind, WriterInit};
use ply_rs_bw::ply::{
    DefaultElement, ElementDef, Encoding, Ply, Property, PropertyDef, PropertyType, ScalarType,
};
use ply_rs_bw::writer::Writer;

/// The file format of an exported cloud.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CloudFormat {
    /// ASCII PLY.
    Ply,
    /// Binary little-endian PLY.
    PlyBinary,
    /// PCD v0.7, `DATA ascii`.
    Pcd,
    /// PCD v0.7, `DATA binary`.
    PcdBinary,
    /// PCD v0.7, `DATA binary_compressed` (LZF), PCL's default.
    PcdCompressed,
}

impl CloudFormat {
    /// The file extension.
    pub fn extension(self) -> &'static str {
        match self {
            CloudFormat::Ply | CloudFormat::PlyBinary => "ply",
            _ => "pcd",
        }
    }
}

/// Which optional per-point fields a cloud carries (a field counts when it has one value per
/// point).
struct Fields {
    n: usize,
    intensity: bool,
    label: bool,
    role: bool,
}

fn fields(m: &PointCloud) -> Result<Fields> {
    let n = m.x.len();
    if m.y.len() != n || m.z.len() != n {
        bail!("x, y and z have different lengths");
    }
    Ok(Fields {
        n,
        intensity: m.intensity.len() == n && n > 0,
        label: m.label.len() == n && n > 0,
        role: m.role.len() == n && n > 0,
    })
}

/// The bytes of `m` in `format`.
pub fn encode(m: &PointCloud, format: CloudFormat) -> Result<Vec<u8>> {
    match format {
        CloudFormat::Ply => ply(m, Encoding::Ascii),
        CloudFormat::PlyBinary => ply(m, Encoding::BinaryLittleEndian),
        CloudFormat::Pcd => pcd(m, DataKind::Ascii),
        CloudFormat::PcdBinary => pcd(m, DataKind::Binary),
        CloudFormat::PcdCompressed => pcd(m, DataKind::BinaryCompressed),
    }
}

/// Writes `m` in `format` to `out`.
pub fn write(out: &mut impl Write, m: &PointCloud, format: CloudFormat) -> Result<()> {
    out.write_all(&encode(m, format)?)?;
    Ok(())
}

fn pcd(m: &PointCloud, kind: DataKind) -> Result<Vec<u8>> {
    let f = fields(m)?;
    let mut defs: Vec<(&str, ValueKind, u64)> = vec![
        ("x", ValueKind::F32, 1),
        ("y", ValueKind::F32, 1),
        ("z", ValueKind::F32, 1),
    ];
    if f.intensity {
        defs.push(("intensity", ValueKind::F32, 1));
    }
    if f.label {
        defs.push(("label", ValueKind::I16, 1));
    }
    if f.role {
        defs.push(("role", ValueKind::I8, 1));
    }
    let schema: Schema = defs.into_iter().collect();
    // In memory: pcd-rs's writer seeks back to fill in POINTS, and panics when dropped
    // unfinished, so nothing here may fail half-way through a file.
    let mut buf = Cursor::new(Vec::new());
    let mut w: DynWriter<_> = WriterInit {
        width: f.n as u64,
        height: 1,
        viewpoint: Default::default(),
        data_kind: kind,
        schema: Some(schema),
        version: None,
    }
    .build_from_writer(&mut buf)
    .context("PCD header")?;
    let mut result = Ok(());
    for i in 0..f.n {
        let mut rec = vec![
            Field::F32(vec![m.x[i]]),
            Field::F32(vec![m.y[i]]),
            Field::F32(vec![m.z[i]]),
        ];
        if f.intensity {
            rec.push(Field::F32(vec![m.intensity[i]]));
        }
        if f.label {
            rec.push(Field::I16(vec![m.label[i]]));
        }
        if f.role {
            rec.push(Field::I8(vec![m.role[i]]));
        }
        if let Err(e) = w.push(&DynRecord(rec)) {
            result = Err(e);
            break;
        }
    }
    let finished = w.finish();
    result.context("PCD point")?;
    finished.context("PCD data")?;
    pcl_header(buf.into_inner())
}

/// pcd-rs writes `VERSION .7` and pads `POINTS n` with spaces (it fills the count in at the
/// end); PCL and Open3D read that, but PCL itself writes `VERSION 0.7` and no padding: the
/// header is rewritten so, the body left as it is.
fn pcl_header(bytes: Vec<u8>) -> Result<Vec<u8>> {
    let data = bytes
        .windows(5)
        .position(|w| w == b"DATA ")
        .context("PCD without a DATA line")?;
    let eol = data
        + bytes[data..]
            .iter()
            .position(|&b| b == b'\n')
            .context("PCD DATA line without its end")?;
    let head = std::str::from_utf8(&bytes[..=eol]).context("PCD header is not text")?;
    let mut out = Vec::with_capacity(bytes.len());
    for line in head.lines() {
        let line = line.trim_end();
        let line = match line {
            l if l.starts_with("# .PCD") => "# .PCD v0.7 - Point Cloud Data file format",
            l if l.starts_with("VERSION") => "VERSION 0.7",
            l => l,
        };
        out.extend_from_slice(line.as_bytes());
        out.push(b'\n');
    }
    out.extend_from_slice(&bytes[eol + 1..]);
    Ok(out)
}

fn ply(m: &PointCloud, encoding: Encoding) -> Result<Vec<u8>> {
    let f = fields(m)?;
    let mut ply = Ply::<DefaultElement>::new();
    ply.header.encoding = encoding;
    ply.header.comments.push(format!(
        "lhd-guard point_cloud_t utime {} seq {} frame {}",
        m.utime, m.seq, m.frame
    ));
    let mut vertex = ElementDef::new("vertex".into());
    let mut props = vec![
        ("x", ScalarType::Float),
        ("y", ScalarType::Float),
        ("z", ScalarType::Float),
    ];
    if f.intensity {
        props.push(("intensity", ScalarType::Float));
    }
    if f.label {
        props.push(("label", ScalarType::Short));
    }
    if f.role {
        props.push(("role", ScalarType::Char));
    }
    for (name, ty) in &props {
        vertex.properties.insert(
            (*name).into(),
            PropertyDef::new((*name).into(), PropertyType::Scalar(ty.clone())),
        );
    }
    vertex.count = f.n;
    ply.header.elements.insert("vertex".into(), vertex);
    let mut elements = Vec::with_capacity(f.n);
    for i in 0..f.n {
        let mut e = DefaultElement::new();
        e.insert("x".into(), Property::Float(m.x[i]));
        e.insert("y".into(), Property::Float(m.y[i]));
        e.insert("z".into(), Property::Float(m.z[i]));
        if f.intensity {
            e.insert("intensity".into(), Property::Float(m.intensity[i]));
        }
        if f.label {
            e.insert("label".into(), Property::Short(m.label[i]));
        }
        if f.role {
            e.insert("role".into(), Property::Char(m.role[i]));
        }
        elements.push(e);
    }
    ply.payload.insert("vertex".into(), elements);
    let mut out = Vec::new();
    Writer::new()
        .write_ply(&mut out, &mut ply)
        .context("PLY file")?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(intensity: bool, labels: bool) -> PointCloud {
        let x = vec![1.0f32, -0.5, 1e-7, 123.456];
        let n = x.len();
        PointCloud {
            utime: 1_700_000_000_000_000,
            seq: 4,
            frame: "lidar".into(),
            num_points: n as i32,
            y: vec![2.0, 0.25, -3.5e6, 0.1],
            z: vec![3.0, 7.125, 0.0, -0.0],
            x,
            num_intensity: if intensity { n as i32 } else { 0 },
            intensity: if intensity {
                vec![9.0, 8.5, 0.0, 65535.0]
            } else {
                vec![]
            },
            num_labels: if labels { n as i32 } else { 0 },
            label: if labels { vec![-1, 0, 7, 300] } else { vec![] },
            num_roles: if labels { n as i32 } else { 0 },
            role: if labels { vec![0, 1, 2, 3] } else { vec![] },
        }
    }

    fn points(m: &PointCloud) -> Vec<[f32; 3]> {
        (0..m.x.len()).map(|i| [m.x[i], m.y[i], m.z[i]]).collect()
    }

    #[test]
    fn pcd_of_every_kind_reads_back_with_pcd_rs() {
        for kind in [
            CloudFormat::Pcd,
            CloudFormat::PcdBinary,
            CloudFormat::PcdCompressed,
        ] {
            for (i, l) in [(false, false), (true, true)] {
                let m = cloud(i, l);
                let bytes = encode(&m, kind).unwrap();
                let r = pcd_rs::DynReader::from_bytes(&bytes).unwrap();
                let meta = r.meta().clone();
                assert_eq!((meta.width, meta.height, meta.num_points), (4, 1, 4));
                let names: Vec<&str> = meta.field_defs.iter().map(|f| f.name.as_str()).collect();
                let want: &[&str] = if i {
                    &["x", "y", "z", "intensity", "label", "role"]
                } else {
                    &["x", "y", "z"]
                };
                assert_eq!(names, want);
                let recs: Vec<DynRecord> = r.collect::<Result<_, _>>().unwrap();
                let got: Vec<[f32; 3]> = recs.iter().map(|r| r.to_xyz::<f32>().unwrap()).collect();
                assert_eq!(got, points(&m), "{kind:?}");
                if i {
                    assert_eq!(recs[3].0[3], Field::F32(vec![65535.0]));
                    assert_eq!(recs[0].0[4], Field::I16(vec![-1]));
                    assert_eq!(recs[3].0[5], Field::I8(vec![3]));
                }
            }
        }
    }

    #[test]
    fn pcd_bytes_are_what_pcl_expects() {
        let m = cloud(true, true);
        let header = "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z intensity label role\nSIZE 4 4 4 4 2 1\n\
                      TYPE F F F F I I\nCOUNT 1 1 1 1 1 1\nWIDTH 4\nHEIGHT 1\n";
        for kind in [
            CloudFormat::Pcd,
            CloudFormat::PcdBinary,
            CloudFormat::PcdCompressed,
        ] {
            let b = encode(&m, kind).unwrap();
            let text = String::from_utf8_lossy(&b);
            let body_at = text.find("DATA ").unwrap();
            let head = &text[..body_at];
            assert!(head.contains(header), "{kind:?}: {head}");
            assert!(head.contains("POINTS 4\n"), "{head}");
            let rest = &b[body_at..];
            let nl = rest.iter().position(|&c| c == b'\n').unwrap();
            let data_line = std::str::from_utf8(&rest[..nl]).unwrap();
            let body = &rest[nl + 1..];
            match kind {
                CloudFormat::Pcd => assert_eq!(data_line, "DATA ascii"),
                CloudFormat::PcdBinary => {
                    assert_eq!(data_line, "DATA binary");
                    // Records of 4+4+4+4+2+1 = 19 bytes, little-endian, unpadded.
                    assert_eq!(body.len(), 4 * 19);
                    assert_eq!(&body[..4], &1.0f32.to_le_bytes());
                    assert_eq!(&body[16..18], &(-1i16).to_le_bytes());
                    assert_eq!(body[19 * 3 + 18], 3);
                }
                CloudFormat::PcdCompressed => {
                    assert_eq!(data_line, "DATA binary_compressed");
                    // u32 compressed size, u32 uncompressed size (= 4 x 19), then LZF.
                    let c = u32::from_le_bytes(body[..4].try_into().unwrap()) as usize;
                    let u = u32::from_le_bytes(body[4..8].try_into().unwrap());
                    assert_eq!(u, 4 * 19);
                    assert_eq!(body.len(), 8 + c);
                }
                _ => unreachable!(),
            }
        }
    }

    #[test]
    fn ply_ascii_and_binary_read_back_and_have_pcl_s_header() {
        for (fmt, word) in [
            (CloudFormat::Ply, "ascii"),
            (CloudFormat::PlyBinary, "binary_little_endian"),
        ] {
            let m = cloud(true, true);
            let b = encode(&m, fmt).unwrap();
            let end = b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
            let head = std::str::from_utf8(&b[..end]).unwrap();
            assert_eq!(
                head,
                format!(
                    "ply\nformat {word} 1.0\ncomment lhd-guard point_cloud_t utime 1700000000000000 seq 4 frame lidar\n\
                     element vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
                     property float intensity\nproperty short label\nproperty char role\nend_header\n"
                )
            );
            if fmt == CloudFormat::PlyBinary {
                assert_eq!(b.len() - end, 4 * 19);
                assert_eq!(&b[end..end + 4], &1.0f32.to_le_bytes());
            }
            let ply = ply_rs_bw::parser::Parser::<DefaultElement>::new()
                .read_ply(&mut Cursor::new(&b))
                .unwrap();
            let v = &ply.payload["vertex"];
            let got: Vec<[f32; 3]> = v
                .iter()
                .map(|e| {
                    ["x", "y", "z"].map(|k| match e[k] {
                        Property::Float(f) => f,
                        _ => f32::NAN,
                    })
                })
                .collect();
            assert_eq!(got, points(&m), "{fmt:?}");
            assert_eq!(v[0]["label"], Property::Short(-1));
        }
    }

    #[test]
    fn empty_and_inconsistent_clouds() {
        let mut m = cloud(false, false);
        m.x.clear();
        m.y.clear();
        m.z.clear();
        for f in [CloudFormat::Ply, CloudFormat::PcdCompressed] {
            assert!(!encode(&m, f).unwrap().is_empty());
        }
        let mut bad = cloud(false, false);
        bad.y.pop();
        assert!(encode(&bad, CloudFormat::PcdBinary).is_err());
    }
}
