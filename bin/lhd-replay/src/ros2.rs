//! The ROS 2 messages `lhd-replay import` reads from a rosbag2 MCAP, in their CDR encoding
//! (decoded with `cdr-encoding`): `sensor_msgs/msg/PointCloud2` and `std_msgs/msg/Float64` /
//! `Float32`.
//!
//! A CDR message starts with a 4-byte encapsulation header: `00 01` little-endian (what ROS 2
//! writes on x86 and ARM), `00 00` big-endian, then two option bytes; alignment is relative to
//! the end of that header.

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nanosec: u32,
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    /// Capture time.
    pub stamp: Time,
    /// Frame of the data.
    pub frame_id: String,
}

/// `sensor_msgs/msg/PointField`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PointField {
    /// Field name (`x`, `intensity`, ...).
    pub name: String,
    /// Byte offset in a point.
    pub offset: u32,
    /// INT8 = 1, UINT8 = 2, INT16 = 3, UINT16 = 4, INT32 = 5, UINT32 = 6, FLOAT32 = 7,
    /// FLOAT64 = 8.
    pub datatype: u8,
    /// Elements in the field.
    pub count: u32,
}

/// `sensor_msgs/msg/PointCloud2`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointCloud2 {
    /// Header.
    pub header: Header,
    /// Rows (1 for an unorganised cloud).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// The fields of a point.
    pub fields: Vec<PointField>,
    /// Byte order of `data`.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// The points.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
    /// True when no point is invalid (NaN).
    pub is_dense: bool,
}

/// `std_msgs/msg/Float64`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Float64 {
    /// The value.
    pub data: f64,
}

/// `std_msgs/msg/Float32`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Float32 {
    /// The value.
    pub data: f32,
}

/// Why a message could not be read.
#[derive(Debug, thiserror::Error)]
pub enum Ros2Error {
    /// No or an unknown encapsulation header.
    #[error("not CDR: encapsulation header {0:02x?}")]
    Encapsulation(Vec<u8>),
    /// The CDR bytes do not hold the message.
    #[error("CDR: {0}")]
    Cdr(#[from] cdr_encoding::Error),
    /// The cloud's layout contradicts itself or its data.
    #[error("PointCloud2: {0}")]
    Layout(String),
}

/// Decodes a CDR message (with its encapsulation header).
pub fn decode<'de, T: Deserialize<'de>>(bytes: &'de [u8]) -> Result<T, Ros2Error> {
    match bytes.get(..4) {
        Some([0, 1, _, _]) => {
            Ok(cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(&bytes[4..])?.0)
        }
        Some([0, 0, _, _]) => {
            Ok(cdr_encoding::from_bytes::<T, byteorder::BigEndian>(&bytes[4..])?.0)
        }
        _ => Err(Ros2Error::Encapsulation(
            bytes.iter().take(4).copied().collect(),
        )),
    }
}

/// Encodes a message as little-endian CDR with its encapsulation header (the tests' bags).
#[cfg(test)]
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>, Ros2Error> {
    let mut out = vec![0, 1, 0, 0];
    out.extend(cdr_encoding::to_vec::<T, byteorder::LittleEndian>(msg)?);
    Ok(out)
}

/// The points of a cloud (row by row), its intensity when asked for and present, and how many
/// points were dropped for a non-finite coordinate.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Points {
    /// x, y, z, metres.
    pub xyz: Vec<[f32; 3]>,
    /// One value per point, or empty.
    pub intensity: Vec<f32>,
    /// Points with a NaN or infinite coordinate.
    pub dropped: usize,
}

fn size_of(datatype: u8) -> Option<usize> {
    Some(match datatype {
        1 | 2 => 1,
        3 | 4 => 2,
        5..=7 => 4,
        8 => 8,
        _ => return None,
    })
}

fn read(datatype: u8, b: &[u8], big: bool) -> f64 {
    macro_rules! v {
        ($t:ty, $n:expr) => {{
            let mut a = [0u8; $n];
            a.copy_from_slice(&b[..$n]);
            if big {
                <$t>::from_be_bytes(a) as f64
            } else {
                <$t>::from_le_bytes(a) as f64
            }
        }};
    }
    match datatype {
        1 => f64::from(b[0] as i8),
        2 => f64::from(b[0]),
        3 => v!(i16, 2),
        4 => v!(u16, 2),
        5 => v!(i32, 4),
        6 => v!(u32, 4),
        7 => v!(f32, 4),
        _ => v!(f64, 8),
    }
}

impl PointCloud2 {
    /// The points (x, y, z of any numeric type; `intensity` from the field of that name).
    /// Every offset is checked against `point_step`, `row_step` and the data first.
    pub fn points(&self, intensity: Option<&str>) -> Result<Points, Ros2Error> {
        let layout = |s: String| Ros2Error::Layout(s);
        let field = |name: &str| -> Result<Option<(usize, u8)>, Ros2Error> {
            let Some(f) = self.fields.iter().find(|f| f.name == name) else {
                return Ok(None);
            };
            let size = size_of(f.datatype)
                .ok_or_else(|| layout(format!("field `{name}` has datatype {}", f.datatype)))?;
            if f.offset as usize + size > self.point_step as usize {
                return Err(layout(format!(
                    "field `{name}` at {} ({size} bytes) is beyond point_step {}",
                    f.offset, self.point_step
                )));
            }
            Ok(Some((f.offset as usize, f.datatype)))
        };
        let mut xyz = [(0, 0); 3];
        for (k, n) in ["x", "y", "z"].iter().enumerate() {
            xyz[k] = field(n)?.ok_or_else(|| layout(format!("no `{n}` field")))?;
        }
        let inten = match intensity {
            Some(n) if !n.is_empty() => field(n)?,
            _ => None,
        };
        let (w, h) = (self.width as usize, self.height as usize);
        let step = self.point_step as usize;
        let row = self.row_step as usize;
        let need_row = w
            .checked_mul(step)
            .ok_or_else(|| layout("width x point_step overflows".into()))?;
        if row < need_row {
            return Err(layout(format!(
                "row_step {row} < width {w} x point_step {step}"
            )));
        }
        let need = h
            .checked_mul(row)
            .ok_or_else(|| layout("height x row_step overflows".into()))?;
        if self.data.len() < need {
            return Err(layout(format!(
                "{} data bytes, {h} rows of {row} need {need}",
                self.data.len()
            )));
        }
        let mut out = Points::default();
        out.xyz.reserve(w * h);
        let big = self.is_bigendian;
        for r in 0..h {
            for c in 0..w {
                let p = &self.data[r * row + c * step..r * row + (c + 1) * step];
                let v = xyz.map(|(o, t)| read(t, &p[o..], big));
                if v.iter().all(|x| x.is_finite()) {
                    out.xyz.push(v.map(|x| x as f32));
                    if let Some((o, t)) = inten {
                        out.intensity.push(read(t, &p[o..], big) as f32);
                    }
                } else {
                    out.dropped += 1;
                }
            }
        }
        Ok(out)
    }
}

/// The `.msg` definition of `sensor_msgs/msg/PointCloud2` as rosbag2 stores it in a schema
/// (`ros2msg` encoding: the message, then each dependency after a `====` line), for the tests'
/// bags.
#[cfg(test)]
pub const POINT_CLOUD2_MSG: &str = "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\nbool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n\
================================================================================\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
================================================================================\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n\
================================================================================\nMSG: sensor_msgs/PointField\nuint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\nuint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\nuint8 datatype\nuint32 count\n";

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(
        fields: Vec<(&str, u32, u8)>,
        step: u32,
        w: u32,
        h: u32,
        data: Vec<u8>,
    ) -> PointCloud2 {
        PointCloud2 {
            header: Header {
                stamp: Time {
                    sec: 1_700_000_000,
                    nanosec: 5,
                },
                frame_id: "os_sensor".into(),
            },
            height: h,
            width: w,
            fields: fields
                .into_iter()
                .map(|(n, o, t)| PointField {
                    name: n.into(),
                    offset: o,
                    datatype: t,
                    count: 1,
                })
                .collect(),
            is_bigendian: false,
            point_step: step,
            row_step: step * w,
            data,
            is_dense: false,
        }
    }

    #[test]
    fn cdr_bytes_match_the_ros2_layout() {
        // Float64: header, then the double at payload offset 0.
        let b = encode(&Float64 { data: 1.5 }).unwrap();
        assert_eq!(b[..4], [0, 1, 0, 0]);
        assert_eq!(b[4..], 1.5f64.to_le_bytes());
        assert_eq!(decode::<Float64>(&b).unwrap().data, 1.5);
        // PointCloud2: sec, nanosec, frame_id (length with the NUL, bytes, NUL), ...
        let c = cloud(
            vec![("x", 0, 7), ("y", 4, 7), ("z", 8, 7)],
            12,
            1,
            1,
            vec![0; 12],
        );
        let b = encode(&c).unwrap();
        assert_eq!(b[4..8], 1_700_000_000i32.to_le_bytes());
        assert_eq!(b[8..12], 5u32.to_le_bytes());
        assert_eq!(b[12..16], 10u32.to_le_bytes());
        assert_eq!(&b[16..26], b"os_sensor\0");
        assert_eq!(decode::<PointCloud2>(&b).unwrap(), c);
        // Big-endian encapsulation.
        let mut be = vec![0, 0, 0, 0];
        be.extend(2.25f64.to_be_bytes());
        assert_eq!(decode::<Float64>(&be).unwrap().data, 2.25);
        assert!(decode::<Float64>(&[1, 2]).is_err());
        assert!(decode::<PointCloud2>(&b[..b.len() - 5]).is_err());
    }

    #[test]
    fn points_of_any_type_and_layout_with_nan_dropped() {
        // Organised 2 x 2, float64 xyz, uint16 intensity, 4 bytes of padding per point.
        let mut data = Vec::new();
        let pts = [
            [1.0, 2.0, 3.0],
            [f64::NAN, 0.0, 0.0],
            [-1.0, 0.5, 0.25],
            [4.0, 5.0, 6.0],
        ];
        for (k, p) in pts.iter().enumerate() {
            for v in p {
                data.extend(v.to_le_bytes());
            }
            data.extend((k as u16 * 10).to_le_bytes());
            data.extend([0u8; 4]);
        }
        let c = cloud(
            vec![("x", 0, 8), ("y", 8, 8), ("z", 16, 8), ("intensity", 24, 4)],
            30,
            2,
            2,
            data,
        );
        let p = c.points(Some("intensity")).unwrap();
        assert_eq!(
            p.xyz,
            vec![[1.0, 2.0, 3.0], [-1.0, 0.5, 0.25], [4.0, 5.0, 6.0]]
        );
        assert_eq!(p.intensity, vec![0.0, 20.0, 30.0]);
        assert_eq!(p.dropped, 1);
        assert!(c.points(None).unwrap().intensity.is_empty());
        // Big-endian float32.
        let mut data = Vec::new();
        for v in [1.0f32, 2.0, 3.0] {
            data.extend(v.to_be_bytes());
        }
        let mut c = cloud(vec![("x", 0, 7), ("y", 4, 7), ("z", 8, 7)], 12, 1, 1, data);
        c.is_bigendian = true;
        assert_eq!(c.points(None).unwrap().xyz, vec![[1.0, 2.0, 3.0]]);
    }

    #[test]
    fn contradictory_layouts_are_errors() {
        let ok = cloud(
            vec![("x", 0, 7), ("y", 4, 7), ("z", 8, 7)],
            12,
            2,
            1,
            vec![0; 24],
        );
        assert!(ok.points(None).is_ok());
        let mut c = ok.clone();
        c.data.truncate(20);
        assert!(c.points(None).is_err());
        let mut c = ok.clone();
        c.fields[2].offset = 10;
        assert!(c.points(None).is_err());
        let mut c = ok.clone();
        c.fields[1].datatype = 9;
        assert!(c.points(None).is_err());
        let mut c = ok.clone();
        c.fields.remove(0);
        assert!(c.points(None).is_err());
        let mut c = ok.clone();
        c.row_step = 4;
        assert!(c.points(None).is_err());
        let mut c = ok;
        c.height = u32::MAX;
        c.width = u32::MAX;
        c.row_step = u32::MAX;
        assert!(c.points(None).is_err());
    }
}
