//! LCM URLs checked before liblcm sees them.
//!
//! liblcm 1.3.1 accepts almost anything: an unknown option or a value that is not a number only
//! prints a warning on stderr (`?tll=0`, `?ttl=abc`), and a `tcpq://` URL with no server behind it
//! makes `lcm_handle` abort the process (its file descriptor stays -1, and glibc's `FD_SET` aborts
//! with "bit out of range"). [`check`] rejects such URLs with one line that says what is wrong;
//! [`crate::Lcm::new`] calls it (and [`LcmUrl::check_reachable`]) on every URL before `lcm_create`.
//!
//! What liblcm 1.3.1 knows (its providers' `new_argument` functions):
//!
//! | provider | network | options |
//! |---|---|---|
//! | `udpm` | `GROUP:PORT` (multicast IPv4) | `ttl` (0-255), `recv_buf_size` (bytes) |
//! | `mpudpm` | `GROUP:PORT` (first port) | `ttl`, `recv_buf_size`, `nports` (>= 1) |
//! | `memq` | empty | none |
//! | `file` | a log file's path | `speed` (>= 0), `start_timestamp` (µs), `mode` (`r`, `w`, `a`) |
//! | `tcpq` | `HOST[:PORT]` (default `127.0.0.1:7700`) | none |
//!
//! ```
//! assert!(lcm::url::check("udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304").is_ok());
//! let e = lcm::url::check("udpm://239.255.76.67:7667?tll=0").unwrap_err();
//! assert_eq!(e.reason, "unknown option `tll` (udpm takes ttl, recv_buf_size)");
//! ```

use std::net::{Ipv4Addr, SocketAddr, TcpStream, ToSocketAddrs};
use std::path::Path;
use std::time::Duration;

/// How long [`LcmUrl::check_reachable`] waits for a `tcpq` server to accept a connection.
pub const TCPQ_CONNECT_TIMEOUT: Duration = Duration::from_secs(2);

/// Why an LCM URL was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid LCM URL `{url}`: {reason}")]
pub struct UrlError {
    /// The URL.
    pub url: String,
    /// What is wrong with it, in one line.
    pub reason: String,
}

/// The providers liblcm 1.3.1 has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Provider {
    /// UDP multicast, one port.
    Udpm,
    /// UDP multicast over a range of ports.
    Mpudpm,
    /// In-process queue.
    Memq,
    /// An LCM log file, read or written.
    File,
    /// TCP to an LCM tcpq server.
    Tcpq,
}

impl Provider {
    const ALL: [(&'static str, Provider); 5] = [
        ("udpm", Provider::Udpm),
        ("mpudpm", Provider::Mpudpm),
        ("memq", Provider::Memq),
        ("file", Provider::File),
        ("tcpq", Provider::Tcpq),
    ];

    fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(_, p)| *p == self)
            .map(|(n, _)| *n)
            .unwrap_or("?")
    }

    fn options(self) -> &'static [&'static str] {
        match self {
            Provider::Udpm => &["ttl", "recv_buf_size"],
            Provider::Mpudpm => &["ttl", "recv_buf_size", "nports"],
            Provider::File => &["speed", "start_timestamp", "mode"],
            Provider::Memq | Provider::Tcpq => &[],
        }
    }
}

/// An LCM URL split as liblcm splits it: `PROVIDER://NETWORK?KEY=VALUE&...`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LcmUrl {
    /// The URL as given.
    pub raw: String,
    /// The provider.
    pub provider: Provider,
    /// What follows `://` up to `?`.
    pub network: String,
    /// The options, in order.
    pub options: Vec<(String, String)>,
}

impl LcmUrl {
    /// The value of option `key`, if given (the last one wins, as in liblcm).
    pub fn option(&self, key: &str) -> Option<&str> {
        self.options
            .iter()
            .rev()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}

/// Parses and checks `url`: a provider liblcm has, a network it can use, and only options that
/// provider knows, each with a value it can read. Does not touch the network.
///
/// # Errors
/// [`UrlError`] naming the first problem.
pub fn check(url: &str) -> Result<LcmUrl, UrlError> {
    let err = |reason: String| UrlError {
        url: url.to_owned(),
        reason,
    };
    let Some((provider, rest)) = url.split_once("://") else {
        return Err(err(
            "not an LCM URL (expected PROVIDER://NETWORK?OPTIONS, e.g. udpm://239.255.76.67:7667?ttl=0)"
                .into(),
        ));
    };
    let provider = Provider::ALL
        .iter()
        .find(|(n, _)| *n == provider)
        .map(|(_, p)| *p)
        .ok_or_else(|| {
            err(format!(
                "unknown provider `{provider}` (liblcm 1.3.1 has udpm, mpudpm, memq, file, tcpq)"
            ))
        })?;
    let (network, query) = match rest.split_once('?') {
        Some((n, q)) => (n, q),
        None => (rest, ""),
    };
    let mut options = Vec::new();
    for kv in query.split('&').filter(|kv| !kv.is_empty()) {
        let Some((k, v)) = kv.split_once('=') else {
            return Err(err(format!(
                "option `{kv}` has no value (expected KEY=VALUE)"
            )));
        };
        if !provider.options().contains(&k) {
            return Err(err(if provider.options().is_empty() {
                format!(
                    "unknown option `{k}` ({} takes no options)",
                    provider.name()
                )
            } else {
                format!(
                    "unknown option `{k}` ({} takes {})",
                    provider.name(),
                    provider.options().join(", ")
                )
            }));
        }
        check_value(k, v).map_err(err)?;
        options.push((k.to_owned(), v.to_owned()));
    }
    check_network(provider, network).map_err(err)?;
    Ok(LcmUrl {
        raw: url.to_owned(),
        provider,
        network: network.to_owned(),
        options,
    })
}

fn check_value(key: &str, v: &str) -> Result<(), String> {
    let ok = match key {
        "ttl" => v.parse::<u8>().is_ok(),
        "recv_buf_size" => v.parse::<u32>().is_ok_and(|n| n <= i32::MAX as u32),
        "nports" => v.parse::<u16>().is_ok_and(|n| n >= 1),
        "speed" => v.parse::<f64>().is_ok_and(|s| s.is_finite() && s >= 0.0),
        "start_timestamp" => v.parse::<i64>().is_ok(),
        "mode" => matches!(v, "r" | "w" | "a"),
        _ => true,
    };
    if ok {
        return Ok(());
    }
    let want = match key {
        "ttl" => "an integer 0-255",
        "recv_buf_size" => "a byte count",
        "nports" => "an integer >= 1",
        "speed" => "a number >= 0",
        "start_timestamp" => "microseconds (an integer)",
        "mode" => "r, w or a",
        _ => "a valid value",
    };
    Err(format!("{key}=`{v}` is not {want}"))
}

fn check_network(provider: Provider, network: &str) -> Result<(), String> {
    match provider {
        Provider::Udpm | Provider::Mpudpm => {
            let (group, port) = match network.split_once(':') {
                Some((g, p)) => (g, Some(p)),
                None => (network, None),
            };
            if !group.is_empty() {
                let ip: Ipv4Addr = group
                    .parse()
                    .map_err(|_| format!("`{group}` is not an IPv4 address"))?;
                if !ip.is_multicast() {
                    return Err(format!("{ip} is not a multicast address (224.0.0.0/4)"));
                }
            }
            if let Some(p) = port {
                p.parse::<u16>()
                    .map_err(|_| format!("`{p}` is not a port number"))?;
            }
            Ok(())
        }
        Provider::Memq if network.is_empty() => Ok(()),
        Provider::Memq => Err(format!("memq takes no network (`{network}`): use memq://")),
        Provider::File if network.is_empty() => Err("file:// needs a log file's path".into()),
        Provider::File => Ok(()),
        Provider::Tcpq => tcpq_address(network).map(|_| ()),
    }
}

/// The host and port of a `tcpq` network (`HOST[:PORT]`, liblcm's default `127.0.0.1:7700`).
fn tcpq_address(network: &str) -> Result<(String, u16), String> {
    let network = if network.is_empty() {
        "127.0.0.1:7700"
    } else {
        network
    };
    let (host, port) = match network.split_once(':') {
        Some((h, p)) => (
            h,
            p.parse::<u16>()
                .map_err(|_| format!("`{p}` is not a port number"))?,
        ),
        None => (network, 7700),
    };
    if host.is_empty() {
        return Err("tcpq:// needs a server host".into());
    }
    Ok((host.to_owned(), port))
}

impl LcmUrl {
    /// Checks what the URL needs outside this process before liblcm is given it: for `tcpq`,
    /// that a server accepts a TCP connection within `timeout` (liblcm aborts the process when
    /// none does); for `file` in read mode, that the log exists. Other providers pass.
    ///
    /// # Errors
    /// [`UrlError`] saying what did not answer or exist.
    pub fn check_reachable(&self, timeout: Duration) -> Result<(), UrlError> {
        check_reachable(self, timeout)
    }
}

fn check_reachable(url: &LcmUrl, timeout: Duration) -> Result<(), UrlError> {
    let err = |reason: String| UrlError {
        url: url.raw.clone(),
        reason,
    };
    match url.provider {
        Provider::Tcpq => {
            let (host, port) = tcpq_address(&url.network).map_err(err)?;
            let addrs: Vec<SocketAddr> = (host.as_str(), port)
                .to_socket_addrs()
                .map_err(|e| err(format!("cannot resolve tcpq server `{host}`: {e}")))?
                .filter(SocketAddr::is_ipv4)
                .collect();
            if addrs.is_empty() {
                return Err(err(format!("tcpq server `{host}` has no IPv4 address")));
            }
            let mut last = None;
            for a in &addrs {
                match TcpStream::connect_timeout(a, timeout) {
                    Ok(_) => return Ok(()),
                    Err(e) => last = Some(e),
                }
            }
            Err(err(format!(
                "no tcpq server answers at {host}:{port} ({})",
                last.map(|e| e.to_string()).unwrap_or_default()
            )))
        }
        Provider::File if url.option("mode").unwrap_or("r") == "r" => {
            if Path::new(&url.network).is_file() {
                Ok(())
            } else {
                Err(err(format!("log file `{}` does not exist", url.network)))
            }
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reason(url: &str) -> String {
        check(url).map(|_| String::new()).unwrap_or_else(|e| {
            assert_eq!(e.url, url);
            assert!(!e.to_string().contains('\n'), "one line: {e}");
            e.reason
        })
    }

    #[test]
    fn good_urls_pass() {
        for url in [
            "udpm://239.255.76.67:7667?ttl=0",
            "udpm://239.255.76.67:7667?ttl=1&recv_buf_size=4194304",
            "udpm://",
            "udpm://:9000",
            "udpm://239.9.9.9",
            "mpudpm://239.255.76.67:7667?nports=4&ttl=0",
            "memq://",
            "file:///tmp/x.lcmlog?speed=2&start_timestamp=5&mode=w",
            "tcpq://localhost:7700",
            "tcpq://",
        ] {
            assert_eq!(reason(url), "", "{url}");
        }
    }

    #[test]
    fn bad_urls_say_what_is_wrong() {
        let cases = [
            ("not a url", "not an LCM URL"),
            ("nosuch://x", "unknown provider `nosuch`"),
            (
                "udpm://239.255.76.67:7667?ttl=abc",
                "ttl=`abc` is not an integer 0-255",
            ),
            ("udpm://239.255.76.67:7667?ttl=256", "ttl=`256`"),
            (
                "udpm://239.255.76.67:7667?tll=0",
                "unknown option `tll` (udpm takes ttl, recv_buf_size)",
            ),
            ("udpm://239.255.76.67:7667?ttl", "option `ttl` has no value"),
            (
                "udpm://239.255.76.67:7667?recv_buf_size=-1",
                "recv_buf_size=`-1`",
            ),
            (
                "udpm://239.255.76.67:7667?transmit_only=true",
                "unknown option `transmit_only`",
            ),
            ("udpm://10.0.0.1:7667", "not a multicast address"),
            (
                "udpm://300.1.1.1:7667",
                "`300.1.1.1` is not an IPv4 address",
            ),
            ("udpm://239.255.76.67:99999", "`99999` is not a port number"),
            ("mpudpm://239.255.76.67:7667?nports=0", "nports=`0`"),
            ("memq://x", "memq takes no network"),
            ("memq://?ttl=0", "memq takes no options"),
            ("file://", "needs a log file's path"),
            ("file:///x?mode=rw", "mode=`rw` is not r, w or a"),
            ("file:///x?speed=fast", "speed=`fast`"),
            ("tcpq://localhost:http", "`http` is not a port number"),
            ("tcpq://localhost:1?ttl=0", "tcpq takes no options"),
        ];
        for (url, want) in cases {
            let r = reason(url);
            assert!(r.contains(want), "{url}: {r:?} should contain {want:?}");
        }
    }

    #[test]
    fn a_tcpq_server_must_answer() {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        let port = listener.local_addr().expect("addr").port();
        let up = format!("tcpq://127.0.0.1:{port}");
        check(&up)
            .unwrap()
            .check_reachable(TCPQ_CONNECT_TIMEOUT)
            .expect("a server answers");
        drop(listener);
        for url in [
            format!("tcpq://127.0.0.1:{port}"),
            "tcpq://localhost:1".to_string(),
        ] {
            let e = check(&url)
                .unwrap()
                .check_reachable(TCPQ_CONNECT_TIMEOUT)
                .unwrap_err();
            assert!(e.reason.starts_with("no tcpq server answers at"), "{e}");
        }
    }

    #[test]
    fn a_log_to_read_must_exist() {
        let url = "file:///surely/not/here.lcmlog";
        let e = check(url)
            .unwrap()
            .check_reachable(TCPQ_CONNECT_TIMEOUT)
            .unwrap_err();
        assert!(e.reason.contains("does not exist"), "{e}");
        let w = "file:///surely/not/here.lcmlog?mode=w";
        assert!(
            check(w)
                .unwrap()
                .check_reachable(TCPQ_CONNECT_TIMEOUT)
                .is_ok()
        );
    }
}
