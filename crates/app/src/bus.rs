//! Small facts about the LCM bus every program needs: URLs that can carry point clouds, channel
//! names as the anchored regular expressions LCM subscribes with, and an inbox of the messages
//! of several channels.

use std::cell::RefCell;
use std::rc::Rc;

use anyhow::{Context, Result};

/// Messages received and not yet handled: (channel, bytes, receive time in microseconds).
pub type Inbox = Rc<RefCell<Vec<(String, Vec<u8>, i64)>>>;

/// Subscribes to every channel of `channels` (exact names), each message queued in the
/// returned inbox as it arrives; the subscriptions end when dropped.
pub fn subscribe_inbox(
    lcm: &lcm::Lcm,
    channels: &[String],
) -> Result<(Inbox, Vec<lcm::Subscription>)> {
    let inbox: Inbox = Rc::default();
    let mut subs = Vec::with_capacity(channels.len());
    for channel in channels {
        let ib = inbox.clone();
        subs.push(
            lcm.subscribe(&channel_regex(channel), move |m| {
                ib.borrow_mut()
                    .push((m.channel.to_owned(), m.data.to_vec(), m.recv_utime));
            })
            .with_context(|| format!("cannot subscribe to {channel}"))?,
        );
    }
    Ok((inbox, subs))
}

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
