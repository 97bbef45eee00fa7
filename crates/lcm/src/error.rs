//! The one error type of the crate, and the one place where C return codes become errors.

use std::os::raw::c_int;

/// What went wrong in a call to LCM.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The URL was refused before liblcm saw it: unknown provider, unknown option or a value
    /// liblcm cannot read, a network it cannot use, a `tcpq` server that does not answer
    /// (see [`crate::url`]).
    #[error("{0}")]
    InvalidUrl(#[from] crate::url::UrlError),
    /// `lcm_create` returned NULL: a malformed URL, an unknown provider, or (udpm) a socket that
    /// could not be set up, most often because there is no route for multicast.
    #[error(
        "cannot create an LCM instance for `{url}`: {reason} (liblcm's own details, if any, are on stderr)"
    )]
    Create {
        /// The URL that was passed to `lcm_create`.
        url: String,
        /// What we could tell about the cause.
        reason: String,
    },
    /// A string passed to LCM (URL, channel, regex) contains a NUL byte.
    #[error("{what} {value:?} contains a NUL byte")]
    Nul {
        /// Which argument: "URL", "channel" or "channel regex".
        what: &'static str,
        /// The argument.
        value: String,
    },
    /// A channel name longer than LCM accepts.
    #[error("channel name {channel:?} is {len} bytes long; LCM allows at most {max}")]
    ChannelTooLong {
        /// The channel.
        channel: String,
        /// Its length in bytes.
        len: usize,
        /// LCM's limit (`LCM_MAX_CHANNEL_NAME_LENGTH`).
        max: usize,
    },
    /// A message larger than LCM can carry.
    #[error("message of {size} bytes on channel {channel:?} exceeds LCM's limit of {max} bytes")]
    MessageTooLarge {
        /// The channel.
        channel: String,
        /// The message size in bytes.
        size: usize,
        /// LCM's limit (`LCM_MAX_MESSAGE_SIZE`).
        max: usize,
    },
    /// A typed message could not be encoded.
    #[error("cannot encode message for channel {channel:?}")]
    Encode {
        /// The channel.
        channel: String,
        /// Why encoding failed.
        #[source]
        source: lcm_codec::EncodeError,
    },
    /// A C function of liblcm reported failure.
    #[error("{op} failed (liblcm returned {code})")]
    Call {
        /// What was attempted, e.g. `lcm_publish on channel "X"`.
        op: String,
        /// The C return code.
        code: i32,
    },
    /// `lcm_subscribe` returned NULL, most often because the channel regex is not a valid POSIX
    /// extended regular expression.
    #[error("cannot subscribe to {regex:?}: liblcm refused it (is it a valid POSIX regex?)")]
    Subscribe {
        /// The channel regex.
        regex: String,
    },
    /// An argument outside the range LCM accepts.
    #[error("{what}: {value} is out of range ({reason})")]
    OutOfRange {
        /// The argument.
        what: &'static str,
        /// Its value.
        value: u64,
        /// The allowed range.
        reason: &'static str,
    },
    /// A signal (e.g. Ctrl-C) interrupted `handle` while it waited; nothing was dispatched.
    #[error("interrupted by a signal while waiting for messages")]
    Interrupted,
    /// `handle` or `handle_timeout` was called from inside a message handler of the same `Lcm`.
    #[error("handle() called from inside a message handler of the same Lcm instance")]
    Reentrant,
}

/// Converts a C return code to a `Result`: negative codes are errors (LCM's convention),
/// anything else is returned. `op` names the call for the error message.
pub(crate) fn check(code: c_int, op: impl FnOnce() -> String) -> Result<c_int, Error> {
    if code < 0 {
        Err(Error::Call { op: op(), code })
    } else {
        Ok(code)
    }
}
