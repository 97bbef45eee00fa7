//! Small facts about the LCM bus every program needs: URLs that can carry point clouds, and
//! channel names as the anchored regular expressions LCM subscribes with.

use anyhow::{Context, Result};

/// The URL to use, with a large receive buffer unless the URL sets one (point clouds are
/// dropped silently with the kernel's default buffer). `None` is LCM's default URL.
pub fn large_buffer_url(url: Option<String>) -> Result<String> {
    let url = url.unwrap_or_else(|| lcm::DEFAULT_URL.to_string());
    if !url.starts_with("udpm://") {
        return Ok(url);
    }
    let parsed: lcm::udpm::UdpmUrl = url.parse().with_context(|| format!("LCM URL {url}"))?;
    Ok(match parsed.recv_buf_size {
        Some(_) => url,
        None => parsed
            .with_recv_buf_size(lcm::udpm::LARGE_RECV_BUF)
            .to_string(),
    })
}

/// A channel name as an LCM (POSIX extended, anchored) regular expression matching exactly that
/// name.
pub fn channel_regex(name: &str) -> String {
    let mut s = String::with_capacity(name.len() + 4);
    for c in name.chars() {
        if "\\.^$|?*+()[]{}".contains(c) {
            s.push('\\');
        }
        s.push(c);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_buffer_is_added_unless_set() {
        assert_eq!(
            large_buffer_url(Some("udpm://239.255.76.67:7700?ttl=0".into())).unwrap(),
            "udpm://239.255.76.67:7700?ttl=0&recv_buf_size=4194304"
        );
        assert_eq!(
            large_buffer_url(Some(
                "udpm://239.255.76.67:7700?ttl=0&recv_buf_size=1000".into()
            ))
            .unwrap(),
            "udpm://239.255.76.67:7700?ttl=0&recv_buf_size=1000"
        );
        assert!(
            large_buffer_url(None)
                .unwrap()
                .contains("recv_buf_size=4194304")
        );
        assert_eq!(large_buffer_url(Some("memq://".into())).unwrap(), "memq://");
        assert!(large_buffer_url(Some("udpm://1.2.3.4:7667".into())).is_err());
    }

    #[test]
    fn channel_names_are_matched_literally() {
        assert_eq!(channel_regex("LIDAR_POINTS"), "LIDAR_POINTS");
        assert_eq!(channel_regex("A.B*"), "A\\.B\\*");
    }
}
