//! Helpers for LCM's UDP multicast provider: building and parsing `udpm://` URLs, ports for
//! tests, and the kernel receive-buffer check.
//!
//! Large messages (point clouds of a megabyte and more) are fragmented into many datagrams and
//! are silently lost when the socket's receive buffer is the kernel's default (about 200 kB):
//! measured on the development machine, 1.4 MB messages at 10 Hz arrive 0 of 30 with the default
//! buffer and 30 of 30 with `recv_buf_size=4194304`. A subscriber of big messages therefore asks
//! for [`LARGE_RECV_BUF`], and the kernel must allow it (`net.core.rmem_max`).

use std::fmt;
use std::net::{Ipv4Addr, UdpSocket};
use std::str::FromStr;

/// LCM's default multicast group.
pub const DEFAULT_GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 76, 67);
/// LCM's default port. Tests never use it (see [`test_url`]).
pub const DEFAULT_PORT: u16 = 7667;
/// A receive buffer large enough for 1.4 MB messages at 10 Hz (measured: 30 of 30 arrive).
pub const LARGE_RECV_BUF: usize = 4_194_304;
/// Where Linux publishes the largest receive buffer a socket may ask for.
pub const RMEM_MAX_PATH: &str = "/proc/sys/net/core/rmem_max";

/// A `udpm://` URL: multicast group, port, time-to-live and the optional receive buffer size.
///
/// ```
/// use lcm::udpm::UdpmUrl;
/// let url: UdpmUrl = "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304".parse().unwrap();
/// assert_eq!(url.recv_buf_size, Some(4_194_304));
/// assert_eq!(url.to_string(), "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct UdpmUrl {
    /// The multicast group (224.0.0.0/4).
    pub group: Ipv4Addr,
    /// The UDP port.
    pub port: u16,
    /// Multicast time-to-live: 0 keeps traffic on this host, 1 reaches the local network.
    pub ttl: u8,
    /// The kernel receive buffer to request, in bytes; `None` keeps the kernel's default.
    pub recv_buf_size: Option<usize>,
}

impl Default for UdpmUrl {
    /// LCM's default: `udpm://239.255.76.67:7667?ttl=0`.
    fn default() -> Self {
        UdpmUrl {
            group: DEFAULT_GROUP,
            port: DEFAULT_PORT,
            ttl: 0,
            recv_buf_size: None,
        }
    }
}

impl UdpmUrl {
    /// A URL on `group:port` with `ttl=0` and the kernel's default receive buffer.
    pub fn new(group: Ipv4Addr, port: u16) -> Self {
        UdpmUrl {
            group,
            port,
            ..UdpmUrl::default()
        }
    }

    /// The same URL asking for a receive buffer of `bytes`.
    pub fn with_recv_buf_size(self, bytes: usize) -> Self {
        UdpmUrl {
            recv_buf_size: Some(bytes),
            ..self
        }
    }

    /// The same URL with another time-to-live.
    pub fn with_ttl(self, ttl: u8) -> Self {
        UdpmUrl { ttl, ..self }
    }
}

impl fmt::Display for UdpmUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "udpm://{}:{}?ttl={}", self.group, self.port, self.ttl)?;
        if let Some(n) = self.recv_buf_size {
            write!(f, "&recv_buf_size={n}")?;
        }
        Ok(())
    }
}

/// Why a string is not a `udpm://` URL.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid udpm URL {url:?}: {reason}")]
pub struct UrlParseError {
    /// The string that was parsed.
    pub url: String,
    /// What is wrong with it.
    pub reason: String,
}

impl FromStr for UdpmUrl {
    type Err = UrlParseError;

    /// Parses `udpm://[GROUP][:PORT][?key=value&...]` with the keys `ttl` and `recv_buf_size`;
    /// a missing group or port takes LCM's default, as liblcm does.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = |reason: String| UrlParseError {
            url: s.to_owned(),
            reason,
        };
        let rest = s
            .strip_prefix("udpm://")
            .ok_or_else(|| err("does not start with `udpm://`".into()))?;
        let (addr, query) = match rest.split_once('?') {
            Some((a, q)) => (a, Some(q)),
            None => (rest, None),
        };
        let mut url = UdpmUrl::default();
        let (group, port) = match addr.split_once(':') {
            Some((g, p)) => (g, Some(p)),
            None => (addr, None),
        };
        if !group.is_empty() {
            url.group = group
                .parse()
                .map_err(|_| err(format!("`{group}` is not an IPv4 address")))?;
            if !url.group.is_multicast() {
                return Err(err(format!(
                    "{} is not a multicast address (224.0.0.0/4)",
                    url.group
                )));
            }
        }
        if let Some(p) = port {
            url.port = p
                .parse()
                .map_err(|_| err(format!("`{p}` is not a port number")))?;
        }
        for kv in query.into_iter().flat_map(|q| q.split('&')) {
            if kv.is_empty() {
                continue;
            }
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| err(format!("option `{kv}` has no `=`")))?;
            match k {
                "ttl" => {
                    url.ttl = v
                        .parse()
                        .map_err(|_| err(format!("ttl `{v}` is not an integer 0..=255")))?;
                }
                "recv_buf_size" => {
                    url.recv_buf_size =
                        Some(v.parse().map_err(|_| {
                            err(format!("recv_buf_size `{v}` is not a byte count"))
                        })?);
                }
                _ => return Err(err(format!("unknown option `{k}`"))),
            }
        }
        Ok(url)
    }
}

/// A UDP port that was free a moment ago: binds `0.0.0.0:0`, reads the port the kernel chose and
/// releases it. Each test that uses multicast takes its own port this way.
///
/// # Panics
/// When the host cannot bind any UDP socket (no network stack): nothing else would work either.
pub fn free_port() -> u16 {
    let sock = UdpSocket::bind("0.0.0.0:0").expect("binding a UDP socket to 0.0.0.0:0");
    sock.local_addr()
        .expect("local address of a bound UDP socket")
        .port()
}

/// A URL for one test: the default group, a [`free_port`], `ttl=0` (never leaves the host) and a
/// [`LARGE_RECV_BUF`] receive buffer.
pub fn test_url() -> String {
    UdpmUrl::new(DEFAULT_GROUP, free_port())
        .with_recv_buf_size(LARGE_RECV_BUF)
        .to_string()
}

/// Checks whether the kernel will grant a receive buffer of `requested` bytes.
///
/// Returns `None` when it will, or `Some(warning)` naming the limit and the fix
/// (`sysctl -w net.core.rmem_max=...`) when `net.core.rmem_max` is smaller or cannot be read.
/// Callers log the warning once; [`crate::Lcm::new`] does so for URLs with `recv_buf_size`.
pub fn check_receive_buffer(requested: usize) -> Option<String> {
    match std::fs::read_to_string(RMEM_MAX_PATH) {
        Ok(text) => match text.trim().parse::<usize>() {
            Ok(max) => receive_buffer_warning(requested, max),
            Err(_) => Some(unknown_limit(
                requested,
                &format!("`{}` is not a number", text.trim()),
            )),
        },
        Err(e) => Some(unknown_limit(requested, &e.to_string())),
    }
}

/// The warning for a request of `requested` bytes when the kernel allows `rmem_max`.
pub(crate) fn receive_buffer_warning(requested: usize, rmem_max: usize) -> Option<String> {
    (rmem_max < requested).then(|| {
        format!(
            "LCM asks for a UDP receive buffer of {requested} bytes but the kernel allows only \
             {rmem_max} (net.core.rmem_max): large messages will be lost silently. \
             Fix: `sudo sysctl -w net.core.rmem_max={requested}` (add \
             `net.core.rmem_max={requested}` to /etc/sysctl.d/ to keep it)"
        )
    })
}

fn unknown_limit(requested: usize, why: &str) -> String {
    format!(
        "cannot read {RMEM_MAX_PATH} ({why}), so a UDP receive buffer of {requested} bytes may not \
         be granted and large messages may be lost. On Linux: \
         `sudo sysctl -w net.core.rmem_max={requested}`"
    )
}

/// The `recv_buf_size` a `udpm://` URL asks for, if any (lenient: other parts are not checked).
pub(crate) fn requested_recv_buf(url: &str) -> Option<usize> {
    let query = url.strip_prefix("udpm://")?.split_once('?')?.1;
    query
        .split('&')
        .find_map(|kv| kv.strip_prefix("recv_buf_size="))
        .and_then(|v| v.parse().ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_matches_lcm_syntax() {
        let url = UdpmUrl::new(DEFAULT_GROUP, 7667).with_recv_buf_size(LARGE_RECV_BUF);
        assert_eq!(
            url.to_string(),
            "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304"
        );
        assert_eq!(
            UdpmUrl::default().with_ttl(1).to_string(),
            "udpm://239.255.76.67:7667?ttl=1"
        );
    }

    #[test]
    fn parse_round_trips() {
        for url in [
            UdpmUrl::default(),
            UdpmUrl::new(Ipv4Addr::new(239, 1, 2, 3), 40000).with_ttl(1),
            UdpmUrl::new(DEFAULT_GROUP, 1).with_recv_buf_size(123),
        ] {
            assert_eq!(url.to_string().parse::<UdpmUrl>(), Ok(url));
        }
    }

    #[test]
    fn parse_fills_lcm_defaults() {
        assert_eq!("udpm://".parse::<UdpmUrl>(), Ok(UdpmUrl::default()));
        let u: UdpmUrl = "udpm://:9000".parse().unwrap();
        assert_eq!((u.group, u.port), (DEFAULT_GROUP, 9000));
        let u: UdpmUrl = "udpm://239.9.9.9".parse().unwrap();
        assert_eq!(
            (u.group, u.port),
            (Ipv4Addr::new(239, 9, 9, 9), DEFAULT_PORT)
        );
    }

    #[test]
    fn parse_rejects_bad_urls() {
        for bad in [
            "memq://",
            "udpm://10.0.0.1:7667",
            "udpm://239.255.76.67:99999",
            "udpm://300.1.1.1:7667",
            "udpm://239.255.76.67:7667?ttl=256",
            "udpm://239.255.76.67:7667?ttl",
            "udpm://239.255.76.67:7667?colour=red",
            "udpm://239.255.76.67:7667?recv_buf_size=-1",
        ] {
            let e = bad.parse::<UdpmUrl>().unwrap_err();
            assert_eq!(e.url, bad);
        }
    }

    #[test]
    fn test_urls_differ_and_parse() {
        let a: UdpmUrl = test_url().parse().unwrap();
        assert_eq!(a.ttl, 0);
        assert_eq!(a.recv_buf_size, Some(LARGE_RECV_BUF));
        assert_ne!(a.port, DEFAULT_PORT);
        assert_ne!(a.port, 0);
    }

    #[test]
    fn warning_only_when_kernel_grants_less() {
        assert_eq!(receive_buffer_warning(1000, 1000), None);
        assert_eq!(receive_buffer_warning(1000, 5000), None);
        let w = receive_buffer_warning(4_194_304, 212_992).unwrap();
        assert!(w.contains("sysctl -w net.core.rmem_max=4194304"), "{w}");
        assert!(w.contains("212992"), "{w}");
    }

    #[test]
    fn check_receive_buffer_reads_the_kernel_limit() {
        let max: usize = std::fs::read_to_string(RMEM_MAX_PATH)
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert_eq!(check_receive_buffer(max), None);
        let w = check_receive_buffer(max + 1).expect("a warning above rmem_max");
        assert!(w.contains("net.core.rmem_max"), "{w}");
    }

    #[test]
    fn requested_recv_buf_is_found_in_any_udpm_url() {
        assert_eq!(requested_recv_buf("udpm://?recv_buf_size=77"), Some(77));
        assert_eq!(
            requested_recv_buf("udpm://239.255.76.67:1?ttl=0&recv_buf_size=5"),
            Some(5)
        );
        assert_eq!(requested_recv_buf("udpm://239.255.76.67:1?ttl=0"), None);
        assert_eq!(requested_recv_buf("memq://"), None);
    }
}
