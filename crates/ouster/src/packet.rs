//! One lidar packet, checked, read as columns (see [`crate::profile`] for the layout).

use crate::profile::{PacketLayout, Pixel, Profile};

/// Why a UDP payload is not a lidar packet of this sensor.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    /// The payload's size is not the configured profile's packet size (another profile or
    /// column count, an IMU packet, a truncated datagram).
    #[error("{got} bytes, a {profile} lidar packet has {want}")]
    WrongSize {
        /// The payload's size.
        got: usize,
        /// The layout's packet size.
        want: usize,
        /// The profile expected.
        profile: &'static str,
    },
    /// The header's packet type is not 1 (lidar data).
    #[error("packet type {0}, lidar packets have 1")]
    NotLidar(u16),
    /// The header's initialization id is not the metadata's: the packet comes from another
    /// sensor, or from this one after a reboot or reconfiguration (new metadata needed).
    #[error("initialization id {got}, the metadata's is {want}")]
    OtherInitId {
        /// The packet's.
        got: u32,
        /// The metadata's.
        want: u32,
    },
}

/// One column of a packet.
#[derive(Debug, Clone, Copy)]
pub struct Column<'a> {
    /// Measurement time, ns (the sensor's clock: since power-on unless synchronised).
    pub timestamp_ns: u64,
    /// Column index in the rotation, 0..columns_per_frame (not yet checked against it).
    pub measurement_id: u16,
    /// The rotation this column belongs to.
    pub frame_id: u16,
    /// False when the sensor marks the column as not valid (its pixels are to be ignored).
    pub valid: bool,
    profile: Profile,
    pixel_bytes: &'a [u8],
}

impl Column<'_> {
    /// The pixels from the top beam (row 0) down.
    pub fn pixels(&self) -> impl Iterator<Item = Pixel> + '_ {
        let size = self.profile.pixel_size();
        self.pixel_bytes
            .chunks_exact(size)
            .map(move |b| self.profile.pixel(b))
    }
}

/// A lidar packet whose size, type and initialization id were checked.
#[derive(Debug, Clone, Copy)]
pub struct LidarPacket<'a> {
    layout: PacketLayout,
    bytes: &'a [u8],
}

fn u16_at(b: &[u8], o: usize) -> u16 {
    u16::from_le_bytes([b[o], b[o + 1]])
}

fn u64_at(b: &[u8], o: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[o..o + 8]);
    u64::from_le_bytes(a)
}

impl<'a> LidarPacket<'a> {
    /// Checks `bytes` against `layout` (and, for non-legacy profiles, the initialization id
    /// when `init_id` is given).
    pub fn parse(
        layout: PacketLayout,
        bytes: &'a [u8],
        init_id: Option<u32>,
    ) -> Result<Self, PacketError> {
        let want = layout.packet_size();
        if bytes.len() != want {
            return Err(PacketError::WrongSize {
                got: bytes.len(),
                want,
                profile: layout.profile.name(),
            });
        }
        if layout.profile != Profile::Legacy {
            let ty = u16_at(bytes, 0);
            if ty != 1 {
                return Err(PacketError::NotLidar(ty));
            }
            let got = u32::from_le_bytes([bytes[4], bytes[5], bytes[6], 0]);
            if let Some(want) = init_id
                && got != want
            {
                return Err(PacketError::OtherInitId { got, want });
            }
        }
        Ok(LidarPacket { layout, bytes })
    }

    /// The frame id of the packet header (non-legacy) or of its first column (legacy).
    pub fn frame_id(&self) -> u16 {
        match self.layout.profile {
            Profile::Legacy => u16_at(self.bytes, 10),
            _ => u16_at(self.bytes, 2),
        }
    }

    /// The packet's columns in the order they are in the packet.
    pub fn columns(&self) -> impl Iterator<Item = Column<'a>> + '_ {
        let l = self.layout;
        let size = l.column_size();
        let pixels = l.pixels_per_column * l.profile.pixel_size();
        let header_frame = self.frame_id();
        let bytes = self.bytes;
        (0..l.columns_per_packet).map(move |c| {
            let col = &bytes[l.packet_header + c * size..l.packet_header + (c + 1) * size];
            let (frame_id, valid) = match l.profile {
                Profile::Legacy => {
                    let status = &col[size - 4..];
                    (u16_at(col, 10), status == [0xff; 4])
                }
                _ => (header_frame, u16_at(col, 10) & 1 == 1),
            };
            Column {
                timestamp_ns: u64_at(col, 0),
                measurement_id: u16_at(col, 8),
                frame_id,
                valid,
                profile: l.profile,
                pixel_bytes: &col[l.column_header..l.column_header + pixels],
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn legacy_packet(frame: u16, first_col: u16, valid: bool) -> Vec<u8> {
        let l = PacketLayout::new(Profile::Legacy, 4, 2);
        let mut b = Vec::new();
        for c in 0..4u16 {
            b.extend(1000u64.to_le_bytes());
            b.extend((first_col + c).to_le_bytes());
            b.extend(frame.to_le_bytes());
            b.extend(0u32.to_le_bytes());
            for p in 0..2u32 {
                b.extend((100 * u32::from(c) + p + 1).to_le_bytes());
                b.extend([0u8; 8]);
            }
            b.extend(if valid { [0xff; 4] } else { [0; 4] });
        }
        assert_eq!(b.len(), l.packet_size());
        b
    }

    #[test]
    fn legacy_columns_and_status() {
        let l = PacketLayout::new(Profile::Legacy, 4, 2);
        let b = legacy_packet(7, 12, true);
        let p = LidarPacket::parse(l, &b, Some(99)).unwrap();
        assert_eq!(p.frame_id(), 7);
        let cols: Vec<_> = p.columns().collect();
        assert_eq!(cols.len(), 4);
        assert_eq!(cols[3].measurement_id, 15);
        assert!(cols.iter().all(|c| c.valid && c.frame_id == 7));
        let ranges: Vec<u32> = cols[2].pixels().map(|p| p.range_mm).collect();
        assert_eq!(ranges, vec![201, 202]);
        let b = legacy_packet(7, 12, false);
        let p = LidarPacket::parse(l, &b, None).unwrap();
        assert!(p.columns().all(|c| !c.valid));
    }

    #[test]
    fn size_type_and_init_id_are_checked() {
        let l = PacketLayout::new(Profile::Rng19Rfl8Sig16Nir16, 1, 1);
        let mut b = vec![0u8; l.packet_size()];
        assert_eq!(
            LidarPacket::parse(l, &b, None).unwrap_err(),
            PacketError::NotLidar(0)
        );
        b[0] = 1;
        b[4..7].copy_from_slice(&[0x01, 0x02, 0x03]);
        assert!(LidarPacket::parse(l, &b, None).is_ok());
        assert!(LidarPacket::parse(l, &b, Some(0x030201)).is_ok());
        assert_eq!(
            LidarPacket::parse(l, &b, Some(5)).unwrap_err(),
            PacketError::OtherInitId {
                got: 0x030201,
                want: 5
            }
        );
        assert!(matches!(
            LidarPacket::parse(l, &b[1..], None),
            Err(PacketError::WrongSize { .. })
        ));
    }
}
