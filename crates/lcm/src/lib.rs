//! The safe Rust API to liblcm (Debian's `liblcm-dev` 1.3.1): publish, subscribe, dispatch.
//!
//! ```
//! use std::{cell::RefCell, rc::Rc, time::Duration};
//! let lcm = lcm::Lcm::new(Some("memq://"))?;
//! let got = Rc::new(RefCell::new(Vec::new()));
//! let sink = got.clone();
//! let _sub = lcm.subscribe("EXAMPLE.*", move |m| sink.borrow_mut().push(m.data.to_vec()))?;
//! lcm.publish("EXAMPLE_1", b"hello")?;
//! assert!(lcm.handle_timeout(Duration::from_millis(100))?);
//! assert_eq!(*got.borrow(), vec![b"hello".to_vec()]);
//! # Ok::<(), lcm::Error>(())
//! ```
//!
//! # Threads: `Lcm` and `Subscription` are neither `Send` nor `Sync`
//!
//! An [`Lcm`] instance, its [`Subscription`]s and their handlers belong to the thread that
//! created them. This lets handlers be any `FnMut + 'static`, including closures that hold `Rc`s
//! or `RefCell`s shared with the rest of the thread, with no locking. The types enforce it (they
//! hold an `Rc`; a compile-time assertion in this crate keeps it so). A program that publishes
//! from several threads creates one `Lcm` per thread: instances are independent and cheap, and
//! liblcm delivers multicast to every instance on the same group and port. (A `Send` `Lcm`
//! would carry handlers that are not `Send` to another thread, so it cannot be one.)
//!
//! ```compile_fail
//! fn must_be_send<T: Send>() {}
//! must_be_send::<lcm::Lcm>(); // does not compile: an `Lcm` stays on its thread
//! ```
//!
//! # Handlers
//!
//! Handlers run inside [`Lcm::handle`] / [`Lcm::handle_timeout`], on the calling thread.
//! * Dropping a [`Subscription`] (its own or another's) inside a handler is allowed: the
//!   unsubscribe is deferred until the dispatch returns (liblcm 1.3.1 overruns a buffer when
//!   `lcm_unsubscribe` is called from a handler). The handler of a dropped subscription is not
//!   called again, not even for the message being dispatched.
//! * A panic in a handler never unwinds through C: it is caught in the callback, the remaining
//!   handlers of that dispatch are skipped, and the panic resumes from `handle` once liblcm has
//!   returned.
//! * Calling `handle` from inside a handler returns [`Error::Reentrant`].
//!
//! A [`Subscription`] keeps its `Lcm`'s C instance alive, so it can never dangle: the C instance
//! is destroyed when the `Lcm` and all its subscriptions are gone.
#![warn(missing_docs)]
#![allow(unsafe_code)]

mod error;
pub mod udpm;
pub mod url;

pub use error::Error;
pub use lcm_codec::{DecodeError, EncodeError, Message};

use std::any::Any;
use std::borrow::Cow;
use std::cell::{Cell, RefCell};
use std::ffi::{CStr, CString, c_char, c_int, c_uint, c_void};
use std::fmt;
use std::os::fd::RawFd;
use std::panic::{self, AssertUnwindSafe};
use std::ptr::NonNull;
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use error::check;

/// The URL liblcm uses when neither an explicit URL nor `LCM_DEFAULT_URL` is given.
pub const DEFAULT_URL: &str = "udpm://239.255.76.67:7667?ttl=0";
/// The environment variable that names the URL when none is given (liblcm's convention).
pub const URL_ENV: &str = "LCM_DEFAULT_URL";
/// The longest channel name LCM accepts, in bytes.
pub const MAX_CHANNEL_LEN: usize = lcm_sys::LCM_MAX_CHANNEL_NAME_LENGTH as usize;
/// The largest message LCM accepts, in bytes.
pub const MAX_MESSAGE_SIZE: usize = lcm_sys::LCM_MAX_MESSAGE_SIZE as usize;

type Handler = dyn FnMut(&ReceivedMessage<'_>);
type PanicPayload = Box<dyn Any + Send + 'static>;

/// One message as delivered to a handler.
#[derive(Debug, Clone, Copy)]
pub struct ReceivedMessage<'a> {
    /// The channel it arrived on (bytes that are not UTF-8 are replaced by U+FFFD).
    pub channel: &'a str,
    /// The payload, exactly as published.
    pub data: &'a [u8],
    /// When liblcm received it, in microseconds since the Unix epoch.
    pub recv_utime: i64,
}

/// The C instance and the dispatch state shared by an [`Lcm`] and its [`Subscription`]s.
struct Inner {
    raw: NonNull<lcm_sys::lcm_t>,
    url: String,
    /// True while liblcm is dispatching (inside `lcm_handle*`).
    dispatching: Cell<bool>,
    /// Subscriptions dropped during a dispatch, unsubscribed when it returns. The handler cell
    /// stays alive until then because liblcm may still hold its pointer.
    deferred: RefCell<Vec<(NonNull<lcm_sys::lcm_subscription_t>, Box<HandlerCell>)>>,
    /// The first panic caught in a handler during the current dispatch.
    panic: RefCell<Option<PanicPayload>>,
}

impl Inner {
    fn flush_deferred(&self) {
        let list = std::mem::take(&mut *self.deferred.borrow_mut());
        for (sub, cell) in list {
            // SAFETY: `raw` is alive (we hold `self`), `sub` was returned by lcm_subscribe on it
            // and has not been unsubscribed; we are outside any dispatch.
            unsafe { lcm_sys::lcm_unsubscribe(self.raw.as_ptr(), sub.as_ptr()) };
            drop(cell);
        }
    }
}

impl Drop for Inner {
    fn drop(&mut self) {
        // Every subscription holds an `Rc<Inner>`, so none is left here.
        // SAFETY: `raw` came from lcm_create and is destroyed exactly once.
        unsafe { lcm_sys::lcm_destroy(self.raw.as_ptr()) };
    }
}

/// What liblcm's `userdata` points at: the handler and its link to the dispatch state.
struct HandlerCell {
    /// The `Inner` of the owning `Lcm`; valid while the cell lives (the subscription, or the
    /// deferred list, holds an `Rc<Inner>` for at least as long).
    inner: *const Inner,
    /// False once the subscription was dropped: liblcm may still call us in this dispatch.
    active: Cell<bool>,
    handler: RefCell<Box<Handler>>,
}

/// The callback liblcm calls for every message: runs the Rust handler inside `catch_unwind`.
unsafe extern "C" fn trampoline(
    rbuf: *const lcm_sys::lcm_recv_buf_t,
    channel: *const c_char,
    user: *mut c_void,
) {
    // SAFETY: `user` is the `HandlerCell` registered with this subscription; it lives until
    // lcm_unsubscribe, which happens only outside a dispatch.
    let cell = unsafe { &*(user as *const HandlerCell) };
    if !cell.active.get() {
        return;
    }
    // SAFETY: see `HandlerCell::inner`.
    let inner = unsafe { &*cell.inner };
    if inner.panic.borrow().is_some() {
        return; // an earlier handler of this dispatch panicked: stop running user code
    }
    let result = panic::catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: liblcm passes a valid receive buffer and NUL-terminated channel for the
        // duration of the callback.
        let rbuf = unsafe { &*rbuf };
        let data: &[u8] = if rbuf.data.is_null() || rbuf.data_size == 0 {
            &[]
        } else {
            // SAFETY: liblcm guarantees `data_size` readable bytes at `data`.
            unsafe { std::slice::from_raw_parts(rbuf.data.cast::<u8>(), rbuf.data_size as usize) }
        };
        let channel: Cow<'_, str> = if channel.is_null() {
            Cow::Borrowed("")
        } else {
            // SAFETY: see above.
            unsafe { CStr::from_ptr(channel) }.to_string_lossy()
        };
        let msg = ReceivedMessage {
            channel: &channel,
            data,
            recv_utime: rbuf.recv_utime,
        };
        // A re-entrant call is impossible (`handle` refuses it); be defensive anyway.
        if let Ok(mut handler) = cell.handler.try_borrow_mut() {
            handler(&msg);
        }
    }));
    if let Err(payload) = result {
        *inner.panic.borrow_mut() = Some(payload);
    }
}

/// An LCM instance: publishes, subscribes and dispatches received messages to handlers.
///
/// Neither `Send` nor `Sync` (see the crate docs): create it on the thread that uses it.
pub struct Lcm {
    inner: Rc<Inner>,
}

impl fmt::Debug for Lcm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Lcm").field("url", &self.inner.url).finish()
    }
}

static RECV_BUF_WARNED: AtomicBool = AtomicBool::new(false);

impl Lcm {
    /// Creates an instance on `url`, or, when `None` (or empty), on `$LCM_DEFAULT_URL`, or on
    /// liblcm's default [`DEFAULT_URL`].
    ///
    /// When a `udpm://` URL asks for a `recv_buf_size` larger than the kernel allows, a warning
    /// with the fix is logged (`tracing::warn!`, once per process).
    ///
    /// The URL is checked first ([`url::check`], then [`url::LcmUrl::check_reachable`]): liblcm
    /// only warns about options it cannot read and aborts the process on a `tcpq` URL with no
    /// server, so such URLs never reach it.
    ///
    /// # Errors
    /// [`Error::InvalidUrl`] for a URL refused by those checks, [`Error::Create`] when liblcm
    /// refuses it (most often: the multicast socket cannot be set up), [`Error::Nul`] for a URL
    /// with a NUL byte.
    pub fn new(url: Option<&str>) -> Result<Lcm, Error> {
        let url = match url {
            Some(u) if !u.is_empty() => u.to_owned(),
            _ => std::env::var(URL_ENV)
                .ok()
                .filter(|u| !u.is_empty())
                .unwrap_or_else(|| DEFAULT_URL.to_owned()),
        };
        let c_url = CString::new(url.as_str()).map_err(|_| Error::Nul {
            what: "URL",
            value: url.clone(),
        })?;
        url::check(&url)?.check_reachable(url::TCPQ_CONNECT_TIMEOUT)?;
        if let Some(requested) = udpm::requested_recv_buf(&url)
            && let Some(warning) = udpm::check_receive_buffer(requested)
            && !RECV_BUF_WARNED.swap(true, Ordering::Relaxed)
        {
            tracing::warn!(url = %url, "{warning}");
        }
        // SAFETY: `c_url` is a valid NUL-terminated string for the duration of the call.
        let raw = unsafe { lcm_sys::lcm_create(c_url.as_ptr()) };
        let Some(raw) = NonNull::new(raw) else {
            return Err(Error::Create {
                reason: diagnose_create_failure(&url),
                url,
            });
        };
        Ok(Lcm {
            inner: Rc::new(Inner {
                raw,
                url,
                dispatching: Cell::new(false),
                deferred: RefCell::new(Vec::new()),
                panic: RefCell::new(None),
            }),
        })
    }

    /// The URL this instance was created with (after applying the defaults).
    pub fn url(&self) -> &str {
        &self.inner.url
    }

    /// Publishes `data` on `channel`.
    ///
    /// # Errors
    /// An invalid channel name ([`Error::Nul`], [`Error::ChannelTooLong`]), a message over
    /// [`MAX_MESSAGE_SIZE`], or liblcm's failure to send ([`Error::Call`]).
    pub fn publish(&self, channel: &str, data: &[u8]) -> Result<(), Error> {
        let c_channel = channel_cstring(channel)?;
        if data.len() > MAX_MESSAGE_SIZE {
            return Err(Error::MessageTooLarge {
                channel: channel.to_owned(),
                size: data.len(),
                max: MAX_MESSAGE_SIZE,
            });
        }
        // SAFETY: valid instance, NUL-terminated channel, `data.len()` readable bytes
        // (at most MAX_MESSAGE_SIZE, so it fits in c_uint).
        let rc = unsafe {
            lcm_sys::lcm_publish(
                self.inner.raw.as_ptr(),
                c_channel.as_ptr(),
                data.as_ptr().cast(),
                data.len() as c_uint,
            )
        };
        check(rc, || {
            format!("lcm_publish on channel {channel:?} ({} bytes)", data.len())
        })?;
        Ok(())
    }

    /// Encodes `msg` (with its fingerprint) and publishes it on `channel`.
    ///
    /// # Errors
    /// [`Error::Encode`] when the message cannot be encoded, else as [`Lcm::publish`].
    pub fn publish_msg<M: Message>(&self, channel: &str, msg: &M) -> Result<(), Error> {
        let data = msg.encode().map_err(|source| Error::Encode {
            channel: channel.to_owned(),
            source,
        })?;
        self.publish(channel, &data)
    }

    /// Subscribes `handler` to every channel whose whole name matches `channel_regex` (a POSIX
    /// extended regex, implicitly anchored by liblcm). The subscription ends when the returned
    /// [`Subscription`] is dropped.
    ///
    /// # Errors
    /// [`Error::Nul`], or [`Error::Subscribe`] when liblcm refuses the regex.
    pub fn subscribe<F>(&self, channel_regex: &str, handler: F) -> Result<Subscription, Error>
    where
        F: FnMut(&ReceivedMessage<'_>) + 'static,
    {
        let c_regex = CString::new(channel_regex).map_err(|_| Error::Nul {
            what: "channel regex",
            value: channel_regex.to_owned(),
        })?;
        let cell = Box::new(HandlerCell {
            inner: Rc::as_ptr(&self.inner),
            active: Cell::new(true),
            handler: RefCell::new(Box::new(handler)),
        });
        let user = (&*cell as *const HandlerCell).cast_mut().cast::<c_void>();
        // SAFETY: valid instance and regex; `user` points at the boxed cell, which outlives
        // the C subscription (see `Subscription::drop`).
        let raw = unsafe {
            lcm_sys::lcm_subscribe(
                self.inner.raw.as_ptr(),
                c_regex.as_ptr(),
                Some(trampoline),
                user,
            )
        };
        let raw = NonNull::new(raw).ok_or_else(|| Error::Subscribe {
            regex: channel_regex.to_owned(),
        })?;
        Ok(Subscription {
            inner: Rc::clone(&self.inner),
            raw,
            cell: Some(cell),
            regex: channel_regex.to_owned(),
        })
    }

    /// Subscribes a typed handler: each message is decoded as `M` (fingerprint checked) and the
    /// handler gets the channel, the decode result (an `Err` for foreign or damaged data: count
    /// it, never panic on it) and the raw message.
    ///
    /// # Errors
    /// As [`Lcm::subscribe`].
    pub fn subscribe_msg<M, F>(
        &self,
        channel_regex: &str,
        mut handler: F,
    ) -> Result<Subscription, Error>
    where
        M: Message,
        F: FnMut(&str, Result<M, DecodeError>, &ReceivedMessage<'_>) + 'static,
    {
        self.subscribe(channel_regex, move |m: &ReceivedMessage<'_>| {
            handler(m.channel, M::decode(m.data), m)
        })
    }

    /// Waits for a message and dispatches it to the matching handlers (blocks indefinitely).
    ///
    /// # Errors
    /// [`Error::Call`] when liblcm fails, [`Error::Interrupted`] when a signal interrupted the
    /// wait, [`Error::Reentrant`] inside a handler.
    ///
    /// # Panics
    /// Resumes a panic raised by a handler during this dispatch.
    pub fn handle(&self) -> Result<(), Error> {
        // SAFETY: valid instance.
        let (rc, interrupted) = self.dispatch(|raw| unsafe { lcm_sys::lcm_handle(raw) })?;
        if interrupted {
            return Err(Error::Interrupted);
        }
        check(rc, || "lcm_handle".to_owned())?;
        Ok(())
    }

    /// Like [`Lcm::handle`], but waits at most `timeout` (rounded up to whole milliseconds; zero
    /// only dispatches what is already there). `Ok(true)` when a message was handled, `Ok(false)`
    /// on timeout, and also when a signal interrupted the wait (so a loop can check its
    /// Ctrl-C flag).
    ///
    /// # Errors
    /// [`Error::Call`] when liblcm fails, [`Error::Reentrant`] inside a handler.
    ///
    /// # Panics
    /// Resumes a panic raised by a handler during this dispatch.
    pub fn handle_timeout(&self, timeout: Duration) -> Result<bool, Error> {
        let millis = timeout.as_micros().div_ceil(1000).min(c_int::MAX as u128) as c_int;
        // SAFETY: valid instance, non-negative timeout.
        let (rc, interrupted) =
            self.dispatch(|raw| unsafe { lcm_sys::lcm_handle_timeout(raw, millis) })?;
        if interrupted {
            return Ok(false);
        }
        let rc = check(rc, || format!("lcm_handle_timeout({millis} ms)"))?;
        Ok(rc > 0)
    }

    /// The file descriptor that becomes readable when a message is waiting, for a `poll` loop
    /// (then call [`Lcm::handle`]).
    pub fn fileno(&self) -> RawFd {
        // SAFETY: valid instance.
        unsafe { lcm_sys::lcm_get_fileno(self.inner.raw.as_ptr()) }
    }

    /// Runs one liblcm dispatch call with the bookkeeping around it: refuse re-entry, run the
    /// deferred unsubscribes, resume a handler's panic. Returns the C result and whether it
    /// failed because a signal interrupted the wait (`EINTR`).
    fn dispatch(
        &self,
        call: impl FnOnce(*mut lcm_sys::lcm_t) -> c_int,
    ) -> Result<(c_int, bool), Error> {
        let inner = &*self.inner;
        if inner.dispatching.replace(true) {
            return Err(Error::Reentrant);
        }
        let rc = call(inner.raw.as_ptr()); // never unwinds: the trampoline catches panics
        let interrupted =
            rc < 0 && std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted;
        inner.dispatching.set(false);
        inner.flush_deferred();
        let payload = inner.panic.borrow_mut().take();
        if let Some(payload) = payload {
            panic::resume_unwind(payload);
        }
        Ok((rc, interrupted))
    }
}

/// A live subscription. Dropping it unsubscribes (deferred until the dispatch returns when
/// dropped inside a handler).
pub struct Subscription {
    inner: Rc<Inner>,
    raw: NonNull<lcm_sys::lcm_subscription_t>,
    /// `Some` until `drop`.
    cell: Option<Box<HandlerCell>>,
    regex: String,
}

impl fmt::Debug for Subscription {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Subscription")
            .field("channel_regex", &self.regex)
            .field("url", &self.inner.url)
            .finish()
    }
}

impl Subscription {
    /// The channel regex this subscription was made with.
    pub fn channel_regex(&self) -> &str {
        &self.regex
    }

    /// Sets how many received messages may wait for this handler (liblcm's default: 30); `0`
    /// means no limit. When the queue is full, liblcm 1.3.1 drops the newly arriving messages
    /// silently and keeps the old ones (measured on udpm: capacity `n` lets `n` or `n + 1` of a
    /// burst through). `memq://` does not enforce the capacity.
    ///
    /// # Errors
    /// [`Error::OutOfRange`] above `i32::MAX`, [`Error::Call`] when liblcm refuses.
    pub fn set_queue_capacity(&self, n: usize) -> Result<(), Error> {
        let num = c_int::try_from(n).map_err(|_| Error::OutOfRange {
            what: "queue capacity",
            value: n as u64,
            reason: "at most i32::MAX messages",
        })?;
        // SAFETY: `raw` is a live subscription of a live instance.
        let rc = unsafe { lcm_sys::lcm_subscription_set_queue_capacity(self.raw.as_ptr(), num) };
        check(rc, || {
            format!(
                "lcm_subscription_set_queue_capacity({n}) for {:?}",
                self.regex
            )
        })?;
        Ok(())
    }
}

impl Drop for Subscription {
    fn drop(&mut self) {
        let Some(cell) = self.cell.take() else { return };
        cell.active.set(false);
        if self.inner.dispatching.get() {
            self.inner.deferred.borrow_mut().push((self.raw, cell));
        } else {
            // SAFETY: live instance and subscription, outside a dispatch.
            unsafe { lcm_sys::lcm_unsubscribe(self.inner.raw.as_ptr(), self.raw.as_ptr()) };
            drop(cell);
        }
    }
}

fn channel_cstring(channel: &str) -> Result<CString, Error> {
    if channel.len() > MAX_CHANNEL_LEN {
        return Err(Error::ChannelTooLong {
            channel: channel.to_owned(),
            len: channel.len(),
            max: MAX_CHANNEL_LEN,
        });
    }
    CString::new(channel).map_err(|_| Error::Nul {
        what: "channel",
        value: channel.to_owned(),
    })
}

/// Our best explanation of why `lcm_create` returned NULL for `url` (which passed
/// [`url::check`]).
fn diagnose_create_failure(url: &str) -> String {
    match url.split_once("://").map(|(p, _)| p) {
        Some("udpm" | "mpudpm") => match url.parse::<udpm::UdpmUrl>() {
            Ok(u) => format!(
                "liblcm could not set up a multicast socket on {}:{} (no route for \
                 multicast, the port is unusable, or the group cannot be joined). Without a \
                 network route for multicast, add one on loopback: `sudo ip link set lo \
                 multicast on && sudo ip route add 224.0.0.0/4 dev lo`",
                u.group, u.port
            ),
            Err(e) => e.reason,
        },
        Some("file") => {
            "liblcm could not open the log file (unreadable, or its folder is missing)".to_owned()
        }
        Some("tcpq") => "liblcm could not reach the tcpq server".to_owned(),
        _ => "liblcm refused it".to_owned(),
    }
}

// `Lcm` and `Subscription` must stay `!Send` and `!Sync` (handlers need not be `Send`): this
// fails to compile if either ever implements one of them (the impls below become ambiguous).
#[allow(dead_code)]
trait AmbiguousIfImpl<A> {
    fn check() {}
}
impl<T: ?Sized> AmbiguousIfImpl<()> for T {}
#[allow(dead_code)]
struct IsSend;
#[allow(dead_code)]
struct IsSync;
impl<T: ?Sized + Send> AmbiguousIfImpl<IsSend> for T {}
impl<T: ?Sized + Sync> AmbiguousIfImpl<IsSync> for T {}
const _: fn() = || {
    let _ = <Lcm as AmbiguousIfImpl<_>>::check;
    let _ = <Subscription as AmbiguousIfImpl<_>>::check;
};
