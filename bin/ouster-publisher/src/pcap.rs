//! The UDP datagrams of a capture file (pcap or pcapng), IP fragments reassembled.
//!
//! Link layers: Ethernet (with VLAN tags), Linux cooked capture (`tcpdump -i any`) and raw IP.
//! A sensor on a 1500-byte MTU sends its 6-8 kB lidar packets as several IPv4 fragments; the
//! kernel reassembles them for a live socket, and so does this reader (etherparse's pool) for a
//! capture. A capture cut off mid-record ends at its last whole record (reported).

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use anyhow::{Context, Result, bail};
use etherparse::defrag::IpDefragPool;
use etherparse::{SlicedPacket, TransportSlice};
use pcap_file::DataLink;
use pcap_file::pcap::PcapReader;
use pcap_file::pcapng::{Block, PcapNgReader};

/// One UDP datagram of the capture.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Datagram {
    /// Capture time, µs since the Unix epoch.
    pub utime: i64,
    /// Destination port.
    pub dst_port: u16,
    /// The UDP payload.
    pub payload: Vec<u8>,
}

/// What the reader skipped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PcapStats {
    /// Records read.
    pub records: u64,
    /// Records that are not UDP (ARP, TCP, ...) or not decodable as their link type.
    pub not_udp: u64,
    /// IPv4/IPv6 fragments seen.
    pub fragments: u64,
    /// Datagrams put together from fragments.
    pub reassembled: u64,
    /// Fragments that could not be reassembled (overlapping, too large).
    pub bad_fragments: u64,
    /// Records of a link type this reader does not decode.
    pub unsupported_link: u64,
    /// True when the file ended inside a record (or in a damaged block).
    pub truncated: bool,
}

enum Inner {
    Pcap(PcapReader<BufReader<File>>, DataLink),
    PcapNg(PcapNgReader<BufReader<File>>),
}

/// Reads the UDP datagrams of a capture in file order.
pub struct PcapSource {
    inner: Inner,
    defrag: IpDefragPool<i64, ()>,
    stats: PcapStats,
    records_since_prune: u32,
}

impl std::fmt::Debug for PcapSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PcapSource")
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

/// Fragments older than this (capture time, µs) are given up on.
const FRAGMENT_TIMEOUT_US: i64 = 2_000_000;

fn micros(d: std::time::Duration) -> i64 {
    i64::try_from(d.as_micros()).unwrap_or(i64::MAX)
}

impl PcapSource {
    /// Opens a capture (pcap, either byte order and resolution, or pcapng).
    pub fn open(path: &Path) -> Result<PcapSource> {
        let mut f = File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
        let mut magic = [0u8; 4];
        f.read_exact(&mut magic)
            .with_context(|| format!("{}: too short for a capture file", path.display()))?;
        let f = File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
        let r = BufReader::new(f);
        let inner = if magic == [0x0a, 0x0d, 0x0d, 0x0a] {
            Inner::PcapNg(
                PcapNgReader::new(r)
                    .with_context(|| format!("{}: not a valid pcapng file", path.display()))?,
            )
        } else {
            let reader = PcapReader::with_capacity(r, 1 << 20)
                .with_context(|| format!("{}: not a pcap or pcapng file", path.display()))?;
            let link = reader.header().datalink;
            if !supported(link) {
                bail!(
                    "{}: link type {link:?} is not supported (Ethernet, Linux cooked capture and raw IP are)",
                    path.display()
                );
            }
            Inner::Pcap(reader, link)
        };
        Ok(PcapSource {
            inner,
            defrag: IpDefragPool::new(),
            stats: PcapStats::default(),
            records_since_prune: 0,
        })
    }

    /// What was skipped so far.
    pub fn stats(&self) -> PcapStats {
        self.stats
    }

    /// The next UDP datagram, or `None` at the end of the file.
    pub fn next_datagram(&mut self) -> Option<Datagram> {
        loop {
            let (link, utime, data) = match self.next_record()? {
                Some(r) => r,
                None => continue,
            };
            self.stats.records += 1;
            if let Some(d) = self.udp(link, utime, &data) {
                return Some(d);
            }
        }
    }

    /// The next record: `None` at the end, `Some(None)` for a block without a packet.
    #[allow(clippy::type_complexity)]
    fn next_record(&mut self) -> Option<Option<(DataLink, i64, Vec<u8>)>> {
        match &mut self.inner {
            Inner::Pcap(r, link) => match r.next_packet()? {
                Ok(p) => Some(Some((*link, micros(p.timestamp()), p.data().to_vec()))),
                Err(e) => {
                    tracing::warn!("capture ends in a damaged or cut-off record: {e}");
                    self.stats.truncated = true;
                    None
                }
            },
            Inner::PcapNg(r) => match r.next_block()? {
                Ok((Block::EnhancedPacket(p), state)) => {
                    let link = state
                        .interfaces()
                        .get(p.interface_id as usize)
                        .map(|i| i.linktype);
                    Some(link.map(|l| (l, micros(p.timestamp), p.data.to_vec())))
                }
                Ok(_) => Some(None),
                Err(e) => {
                    tracing::warn!("capture ends in a damaged or cut-off block: {e}");
                    self.stats.truncated = true;
                    None
                }
            },
        }
    }

    fn udp(&mut self, link: DataLink, utime: i64, data: &[u8]) -> Option<Datagram> {
        if !supported(link) {
            self.stats.unsupported_link += 1;
            return None;
        }
        let sliced = match link {
            DataLink::ETHERNET => SlicedPacket::from_ethernet(data),
            DataLink::LINUX_SLL => SlicedPacket::from_linux_sll(data),
            _ => SlicedPacket::from_ip(data),
        };
        let Ok(sliced) = sliced else {
            self.stats.not_udp += 1;
            return None;
        };
        self.prune(utime);
        match self.defrag.process_sliced_packet(&sliced, utime, ()) {
            Ok(Some(whole)) => {
                self.stats.fragments += 1;
                let udp = (whole.ip_number == etherparse::IpNumber::UDP)
                    .then(|| etherparse::UdpSlice::from_slice(&whole.payload).ok())
                    .flatten()
                    .map(|u| (u.destination_port(), u.payload().to_vec()));
                self.defrag.return_buf(whole);
                match udp {
                    Some((dst_port, payload)) => {
                        self.stats.reassembled += 1;
                        return Some(Datagram {
                            utime,
                            dst_port,
                            payload,
                        });
                    }
                    None => {
                        self.stats.not_udp += 1;
                        return None;
                    }
                }
            }
            Ok(None) => {}
            Err(e) => {
                self.stats.fragments += 1;
                self.stats.bad_fragments += 1;
                tracing::debug!("IP fragment not reassembled: {e}");
                return None;
            }
        }
        if is_fragment(&sliced) {
            self.stats.fragments += 1;
            return None;
        }
        match &sliced.transport {
            Some(TransportSlice::Udp(u)) => Some(Datagram {
                utime,
                dst_port: u.destination_port(),
                payload: u.payload().to_vec(),
            }),
            _ => {
                self.stats.not_udp += 1;
                None
            }
        }
    }

    /// Gives up on fragments older than [`FRAGMENT_TIMEOUT_US`] (every few hundred records).
    fn prune(&mut self, now: i64) {
        self.records_since_prune += 1;
        if self.records_since_prune >= 256 {
            self.records_since_prune = 0;
            self.defrag
                .retain(|&t| now.saturating_sub(t) < FRAGMENT_TIMEOUT_US);
        }
    }
}

fn supported(link: DataLink) -> bool {
    matches!(
        link,
        DataLink::ETHERNET | DataLink::LINUX_SLL | DataLink::RAW | DataLink::IPV4 | DataLink::IPV6
    )
}

fn is_fragment(p: &SlicedPacket<'_>) -> bool {
    match &p.net {
        Some(etherparse::NetSlice::Ipv4(v4)) => v4.header().is_fragmenting_payload(),
        Some(etherparse::NetSlice::Ipv6(v6)) => v6.is_payload_fragmented(),
        _ => false,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use pcap_file::pcap::{PcapHeader, PcapPacket, PcapWriter};
    use std::time::Duration;

    /// Writes an Ethernet capture of UDP datagrams (payload, destination port), each split
    /// into IPv4 fragments of at most `mtu` bytes of IP payload when `mtu` is given.
    pub(crate) fn write_capture(path: &Path, datagrams: &[(Vec<u8>, u16)], mtu: Option<usize>) {
        let f = File::create(path).unwrap();
        let header = PcapHeader {
            datalink: DataLink::ETHERNET,
            ..PcapHeader::default()
        };
        let mut w = PcapWriter::with_header(f, header).unwrap();
        for (k, (payload, port)) in datagrams.iter().enumerate() {
            let ts = Duration::from_micros(1_600_000_000_000_000 + 100 * k as u64);
            for frame in ethernet_frames(payload, *port, k as u16, mtu) {
                w.write_packet(&PcapPacket::new(ts, frame.len() as u32, frame.as_slice()).unwrap())
                    .unwrap();
            }
        }
    }

    /// The Ethernet frames of one UDP datagram (IPv4, fragmented to `mtu` when given).
    pub(crate) fn ethernet_frames(
        payload: &[u8],
        port: u16,
        id: u16,
        mtu: Option<usize>,
    ) -> Vec<Vec<u8>> {
        use etherparse::{
            EtherType, Ethernet2Header, IpFragOffset, IpNumber, Ipv4Header, UdpHeader,
        };
        let udp = UdpHeader::with_ipv4_checksum(
            7000,
            port,
            &Ipv4Header::new(0, 64, IpNumber::UDP, [10, 5, 5, 86], [10, 5, 5, 1]).unwrap(),
            payload,
        )
        .unwrap();
        let mut datagram = udp.to_bytes().to_vec();
        datagram.extend_from_slice(payload);
        let step = mtu.map_or(datagram.len(), |m| m / 8 * 8);
        let mut frames = Vec::new();
        let mut off = 0;
        while off < datagram.len() {
            let end = (off + step).min(datagram.len());
            let mut ip = Ipv4Header::new(
                (end - off) as u16,
                64,
                IpNumber::UDP,
                [10, 5, 5, 86],
                [10, 5, 5, 1],
            )
            .unwrap();
            ip.identification = id;
            ip.more_fragments = end < datagram.len();
            ip.fragment_offset = IpFragOffset::try_new((off / 8) as u16).unwrap();
            ip.header_checksum = ip.calc_header_checksum();
            let eth = Ethernet2Header {
                source: [1, 2, 3, 4, 5, 6],
                destination: [6, 5, 4, 3, 2, 1],
                ether_type: EtherType::IPV4,
            };
            let mut frame = eth.to_bytes().to_vec();
            frame.extend_from_slice(&ip.to_bytes());
            frame.extend_from_slice(&datagram[off..end]);
            frames.push(frame);
            off = end;
        }
        frames
    }

    fn read_all(path: &Path) -> (Vec<Datagram>, PcapStats) {
        let mut s = PcapSource::open(path).unwrap();
        let mut v = Vec::new();
        while let Some(d) = s.next_datagram() {
            v.push(d);
        }
        (v, s.stats())
    }

    #[test]
    fn whole_and_fragmented_datagrams_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let data: Vec<(Vec<u8>, u16)> = (0..5u8)
            .map(|k| ((0..6464u32).map(|i| (i as u8) ^ k).collect(), 7502))
            .chain([(vec![9u8; 48], 7503)])
            .collect();
        for mtu in [None, Some(1480)] {
            let p = dir.path().join("c.pcap");
            write_capture(&p, &data, mtu);
            let (got, stats) = read_all(&p);
            assert_eq!(got.len(), data.len(), "{mtu:?}");
            for (g, (payload, port)) in got.iter().zip(&data) {
                assert_eq!(&g.payload, payload);
                assert_eq!(g.dst_port, *port);
            }
            assert_eq!(got[1].utime - got[0].utime, 100);
            if mtu.is_some() {
                // 6472 bytes of UDP in 1480-byte fragments: 5 each; the IMU packet is whole.
                assert_eq!(stats.reassembled, 5);
                assert_eq!(stats.fragments, 25);
            } else {
                assert_eq!(stats.fragments, 0);
            }
            assert!(!stats.truncated);
        }
    }

    #[test]
    fn a_cut_off_capture_ends_at_its_last_whole_record() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.pcap");
        let data: Vec<(Vec<u8>, u16)> = (0..3).map(|_| (vec![1u8; 1000], 7502)).collect();
        write_capture(&p, &data, None);
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 10]).unwrap();
        let (got, stats) = read_all(&p);
        assert_eq!(got.len(), 2);
        assert!(stats.truncated);
        // Not a capture at all: a clear error.
        std::fs::write(&p, b"hello, this is not a pcap file").unwrap();
        let e = PcapSource::open(&p).unwrap_err();
        assert!(format!("{e:#}").contains("not a pcap"), "{e:#}");
    }

    #[test]
    fn the_fixture_captures_hold_64_lidar_packets_each() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/ouster");
        for (name, size, imu) in [
            ("OS-0-32-U1_v2.2.0_1024x10", 8448, 10),
            ("OS-1-32-G_v2.1.1_1024x10", 6464, 0),
            ("OS-2-32-U0_v2.0.0_1024x10", 6464, 0),
        ] {
            let (got, stats) = read_all(&dir.join(format!("{name}.pcap")));
            let lidar: Vec<_> = got.iter().filter(|d| d.dst_port == 7502).collect();
            assert_eq!(lidar.len(), 64, "{name}");
            assert!(lidar.iter().all(|d| d.payload.len() == size), "{name}");
            assert_eq!(got.iter().filter(|d| d.dst_port == 7503).count(), imu);
            assert_eq!(stats.not_udp, 0);
        }
    }
}
