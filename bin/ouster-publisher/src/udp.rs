//! The live socket the sensor's lidar packets arrive at.

use std::net::{Ipv4Addr, UdpSocket};
use std::time::Duration;

use anyhow::{Context, Result};
use nix::sys::socket::{getsockopt, setsockopt, sockopt};

/// Binds `address:port`, joins `group` (when not empty), asks for a `recv_buffer` bytes
/// receive buffer and sets a read timeout of `poll` (so the caller sees Ctrl-C and time-outs).
pub fn bind(
    address: &str,
    port: u16,
    group: &str,
    recv_buffer: usize,
    poll: Duration,
) -> Result<UdpSocket> {
    let sock = UdpSocket::bind((address, port))
        .with_context(|| format!("cannot bind the lidar socket to {address}:{port}"))?;
    if !group.is_empty() {
        let g: Ipv4Addr = group
            .parse()
            .with_context(|| format!("multicast group `{group}`"))?;
        let iface: Ipv4Addr = address.parse().unwrap_or(Ipv4Addr::UNSPECIFIED);
        sock.join_multicast_v4(&g, &iface)
            .with_context(|| format!("cannot join multicast group {g}"))?;
    }
    if let Err(e) = setsockopt(&sock, sockopt::RcvBuf, &recv_buffer) {
        tracing::warn!("cannot set the socket's receive buffer to {recv_buffer} bytes: {e}");
    }
    // Linux reports twice what it granted (bookkeeping included).
    match getsockopt(&sock, sockopt::RcvBuf) {
        Ok(got) if got / 2 < recv_buffer => tracing::warn!(
            "the kernel granted a {} byte receive buffer of the {recv_buffer} asked \
             (raise net.core.rmem_max): packets may be lost while a frame is converted",
            got / 2
        ),
        Ok(got) => tracing::debug!("receive buffer {} bytes", got / 2),
        Err(e) => tracing::debug!("cannot read the receive buffer size: {e}"),
    }
    sock.set_read_timeout(Some(poll))
        .context("cannot set the socket's read timeout")?;
    Ok(sock)
}
