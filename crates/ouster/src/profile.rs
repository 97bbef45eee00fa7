//! Lidar packet profiles (`udp_profile_lidar`) and the byte layout of a packet.
//!
//! All fields are little-endian. From the firmware user manual's "Lidar Data Format":
//!
//! | profile | packet header | column header | pixel | column footer | packet footer |
//! |---|---|---|---|---|---|
//! | `LEGACY` (firmware < 2.2, and selectable later) | 0 | 16: timestamp u64 ns, measurement id u16, frame id u16, encoder count u32 | 12 | 4: status u32, `0xFFFFFFFF` = valid | 0 |
//! | the others | 32: packet type u16 (= 1), frame id u16, init id u24, serial u40, ... | 12: timestamp u64 ns, measurement id u16, status u16 (bit 0 = valid) | see below | 0 | 32 |
//!
//! Pixels (range in mm unless said):
//! - `LEGACY`: range = bits 0-19 of u32 @0; reflectivity u16 @4; signal u16 @6; near-IR u16 @8.
//! - `RNG19_RFL8_SIG16_NIR16_DUAL` (16 bytes): range = bits 0-18 of u32 @0, reflectivity u8 @3;
//!   second return range = bits 0-18 of u32 @4, reflectivity u8 @7; signal u16 @8, second
//!   signal u16 @10; near-IR u16 @12.
//! - `RNG19_RFL8_SIG16_NIR16` (12 bytes): range = bits 0-18 of u32 @0; reflectivity u8 @4;
//!   signal u16 @6; near-IR u16 @8.
//! - `RNG15_RFL8_NIR8` (4 bytes, low bandwidth): range = bits 0-14 of u16 @0 in units of 8 mm;
//!   reflectivity u8 @2; near-IR u8 @3 in units of 16 photons. No signal: it reads 0.

/// A lidar packet profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Profile {
    /// `LEGACY`: the only format before firmware 2.2.
    Legacy,
    /// `RNG19_RFL8_SIG16_NIR16_DUAL`: two returns per pixel.
    Rng19Rfl8Sig16Nir16Dual,
    /// `RNG19_RFL8_SIG16_NIR16`: one return, 12-byte pixels.
    Rng19Rfl8Sig16Nir16,
    /// `RNG15_RFL8_NIR8`: low bandwidth, 4-byte pixels, 8 mm range resolution.
    Rng15Rfl8Nir8,
}

/// One pixel's measurements. Ranges in millimetres; 0 = no return.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Pixel {
    /// Range of the (strongest) return, mm; 0 = none.
    pub range_mm: u32,
    /// Calibrated reflectivity of that return.
    pub reflectivity: u16,
    /// Signal photons of that return (0 when the profile has none).
    pub signal: u16,
    /// Ambient near-infrared photons.
    pub near_ir: u16,
    /// Second return's range, mm (dual profiles; 0 = none).
    pub range2_mm: u32,
    /// Second return's reflectivity.
    pub reflectivity2: u16,
    /// Second return's signal.
    pub signal2: u16,
}

fn u16_at(b: &[u8], o: usize) -> u16 {
    u16::from_le_bytes([b[o], b[o + 1]])
}

fn u32_at(b: &[u8], o: usize) -> u32 {
    u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}

impl Profile {
    /// The profile named as in the metadata's `udp_profile_lidar`.
    pub fn from_name(name: &str) -> Option<Profile> {
        Some(match name {
            "LEGACY" => Profile::Legacy,
            "RNG19_RFL8_SIG16_NIR16_DUAL" => Profile::Rng19Rfl8Sig16Nir16Dual,
            "RNG19_RFL8_SIG16_NIR16" => Profile::Rng19Rfl8Sig16Nir16,
            "RNG15_RFL8_NIR8" => Profile::Rng15Rfl8Nir8,
            _ => return None,
        })
    }

    /// The metadata's name of the profile.
    pub fn name(self) -> &'static str {
        match self {
            Profile::Legacy => "LEGACY",
            Profile::Rng19Rfl8Sig16Nir16Dual => "RNG19_RFL8_SIG16_NIR16_DUAL",
            Profile::Rng19Rfl8Sig16Nir16 => "RNG19_RFL8_SIG16_NIR16",
            Profile::Rng15Rfl8Nir8 => "RNG15_RFL8_NIR8",
        }
    }

    /// Bytes per pixel.
    pub fn pixel_size(self) -> usize {
        match self {
            Profile::Legacy | Profile::Rng19Rfl8Sig16Nir16 => 12,
            Profile::Rng19Rfl8Sig16Nir16Dual => 16,
            Profile::Rng15Rfl8Nir8 => 4,
        }
    }

    /// True when pixels carry a second return.
    pub fn is_dual(self) -> bool {
        self == Profile::Rng19Rfl8Sig16Nir16Dual
    }

    /// Decodes one pixel. `b` must hold at least [`Profile::pixel_size`] bytes.
    pub fn pixel(self, b: &[u8]) -> Pixel {
        match self {
            Profile::Legacy => Pixel {
                range_mm: u32_at(b, 0) & 0x000f_ffff,
                reflectivity: u16_at(b, 4),
                signal: u16_at(b, 6),
                near_ir: u16_at(b, 8),
                ..Pixel::default()
            },
            Profile::Rng19Rfl8Sig16Nir16Dual => Pixel {
                range_mm: u32_at(b, 0) & 0x0007_ffff,
                reflectivity: b[3].into(),
                range2_mm: u32_at(b, 4) & 0x0007_ffff,
                reflectivity2: b[7].into(),
                signal: u16_at(b, 8),
                signal2: u16_at(b, 10),
                near_ir: u16_at(b, 12),
            },
            Profile::Rng19Rfl8Sig16Nir16 => Pixel {
                range_mm: u32_at(b, 0) & 0x0007_ffff,
                reflectivity: b[4].into(),
                signal: u16_at(b, 6),
                near_ir: u16_at(b, 8),
                ..Pixel::default()
            },
            Profile::Rng15Rfl8Nir8 => Pixel {
                range_mm: u32::from(u16_at(b, 0) & 0x7fff) * 8,
                reflectivity: b[2].into(),
                near_ir: u16::from(b[3]) * 16,
                ..Pixel::default()
            },
        }
    }
}

/// Where everything is in a lidar packet of one sensor configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PacketLayout {
    /// The profile.
    pub profile: Profile,
    /// Columns per packet.
    pub columns_per_packet: usize,
    /// Pixels per column.
    pub pixels_per_column: usize,
    /// Bytes before the first column.
    pub packet_header: usize,
    /// Bytes of a column before its first pixel.
    pub column_header: usize,
    /// Bytes of a column after its last pixel (the legacy status word).
    pub column_footer: usize,
    /// Bytes after the last column.
    pub packet_footer: usize,
}

impl PacketLayout {
    /// The layout of `profile` with this many columns and pixels.
    pub fn new(profile: Profile, columns_per_packet: usize, pixels_per_column: usize) -> Self {
        let legacy = profile == Profile::Legacy;
        PacketLayout {
            profile,
            columns_per_packet,
            pixels_per_column,
            packet_header: if legacy { 0 } else { 32 },
            column_header: if legacy { 16 } else { 12 },
            column_footer: if legacy { 4 } else { 0 },
            packet_footer: if legacy { 0 } else { 32 },
        }
    }

    /// Bytes of one column.
    pub fn column_size(&self) -> usize {
        self.column_header + self.pixels_per_column * self.profile.pixel_size() + self.column_footer
    }

    /// Bytes of a whole packet.
    pub fn packet_size(&self) -> usize {
        self.packet_header + self.columns_per_packet * self.column_size() + self.packet_footer
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packet_sizes_match_the_manual_and_the_fixtures() {
        // 16 columns of 32 pixels: LEGACY 6464 bytes (the OS-1/OS-2 captures' UDP payloads),
        // DUAL 8448 bytes (the OS-0 capture's), single 6464, low bandwidth 2368.
        let cases = [
            (Profile::Legacy, 6464),
            (Profile::Rng19Rfl8Sig16Nir16Dual, 8448),
            (Profile::Rng19Rfl8Sig16Nir16, 32 + 16 * (12 + 32 * 12) + 32),
            (Profile::Rng15Rfl8Nir8, 32 + 16 * (12 + 32 * 4) + 32),
        ];
        for (p, size) in cases {
            assert_eq!(PacketLayout::new(p, 16, 32).packet_size(), size, "{p:?}");
            assert_eq!(Profile::from_name(p.name()), Some(p));
        }
        assert_eq!(Profile::from_name("legacy"), None);
    }

    #[test]
    fn pixels_decode_their_documented_bits() {
        // LEGACY: the top 12 bits of the range word are other flags, not range.
        let mut b = [0u8; 16];
        b[..4].copy_from_slice(&0xfff1_2345u32.to_le_bytes());
        b[4..6].copy_from_slice(&77u16.to_le_bytes());
        b[6..8].copy_from_slice(&300u16.to_le_bytes());
        b[8..10].copy_from_slice(&9u16.to_le_bytes());
        let p = Profile::Legacy.pixel(&b);
        assert_eq!(
            (p.range_mm, p.reflectivity, p.signal, p.near_ir),
            (0x12345, 77, 300, 9)
        );
        // DUAL: 19 bits of range, reflectivity in the top byte of the same word.
        let mut b = [0u8; 16];
        b[..4].copy_from_slice(&(0x7f_ffffu32 | (200 << 24)).to_le_bytes());
        b[4..8].copy_from_slice(&(1234u32 | (5 << 24)).to_le_bytes());
        b[8..10].copy_from_slice(&11u16.to_le_bytes());
        b[10..12].copy_from_slice(&12u16.to_le_bytes());
        b[12..14].copy_from_slice(&13u16.to_le_bytes());
        let p = Profile::Rng19Rfl8Sig16Nir16Dual.pixel(&b);
        assert_eq!(p.range_mm, 0x7_ffff);
        assert_eq!(
            (p.reflectivity, p.range2_mm, p.reflectivity2),
            (200, 1234, 5)
        );
        assert_eq!((p.signal, p.signal2, p.near_ir), (11, 12, 13));
        // Low bandwidth: 15 bits of 8 mm, near-IR in units of 16.
        let b = [0xff, 0xff, 42, 3];
        let p = Profile::Rng15Rfl8Nir8.pixel(&b);
        assert_eq!(
            (p.range_mm, p.reflectivity, p.near_ir),
            (0x7fff * 8, 42, 48)
        );
    }
}
