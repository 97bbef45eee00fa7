//! Heap memory kept from one frame to the next.
//!
//! A detector allocates a few megabytes per frame (the cloud in range, the voxel grid's and
//! DBSCAN's arrays) and frees them when the frame is judged. glibc's allocator gives freed memory
//! back to the kernel when the free space at the top of its heap exceeds a threshold, and serves
//! large blocks from fresh `mmap`s below another; both thresholds move with the program's history
//! (the mmap threshold rises to the largest block freed so far). Whether a frame's memory is
//! returned, and its pages faulted in again by the next frame, thus depends on the order of the
//! program's first allocations: on this kind of machine the same detector took about 1 or about
//! 580 page faults per frame from one run to the next, at about 2 us each (1.2 ms per frame).
//!
//! [`retain_heap`] fixes both thresholds through glibc's tunables ([`TUNABLES`]): the heap is
//! never trimmed and blocks up to 32 MiB (glibc's largest mmap threshold) come from it, so the
//! memory of one frame serves the next. The process keeps its high-water mark of heap memory.
//! glibc reads `GLIBC_TUNABLES` once, at start-up, so the program executes itself again with the
//! variable extended (same process id, arguments and open files). This is what real-time Linux
//! programs do with `mallopt(M_TRIM_THRESHOLD)` and `mallopt(M_MMAP_THRESHOLD)`, without calling
//! into C.

use std::os::unix::process::CommandExt;
use std::process::Command;

/// The environment variable glibc reads its tunables from (`key=value` pairs separated by `:`).
pub const VAR: &str = "GLIBC_TUNABLES";

/// The tunables [`retain_heap`] sets: never trim the heap's top (the threshold is beyond any
/// heap this program grows), and serve blocks below 32 MiB from the heap (a fixed threshold, no
/// longer the dynamic one).
pub const TUNABLES: [(&str, &str); 2] = [
    ("glibc.malloc.trim_threshold", "1099511627776"),
    ("glibc.malloc.mmap_threshold", "33554432"),
];

/// `current` (a `GLIBC_TUNABLES` value, or `None` when unset) with every key of [`TUNABLES`]
/// that it does not set appended; `None` when it sets them all already (a value the user gave
/// is kept as it is).
pub fn with_retention(current: Option<&str>) -> Option<String> {
    let current = current.unwrap_or("");
    let has = |key: &str| {
        current
            .split(':')
            .any(|kv| kv.split_once('=').is_some_and(|(k, _)| k == key))
    };
    let missing: Vec<String> = TUNABLES
        .iter()
        .filter(|(k, _)| !has(k))
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    if missing.is_empty() {
        return None;
    }
    let mut out = current.to_owned();
    for kv in missing {
        if !out.is_empty() {
            out.push(':');
        }
        out.push_str(&kv);
    }
    Some(out)
}

/// Puts [`TUNABLES`] into effect: returns at once when `GLIBC_TUNABLES` already sets them (or
/// holds bytes that are not UTF-8: left alone), else executes this program again with them and
/// does not return. Call it first thing in `main`, before any thread is started. On an error
/// (the executable cannot be found or executed) the program goes on with glibc's defaults; the
/// caller should say so.
pub fn retain_heap() -> std::io::Result<()> {
    let current = match std::env::var_os(VAR) {
        None => None,
        Some(v) => match v.into_string() {
            Ok(s) => Some(s),
            Err(_) => return Ok(()),
        },
    };
    let Some(value) = with_retention(current.as_deref()) else {
        return Ok(());
    };
    let exe = std::env::current_exe()?;
    let mut args = std::env::args_os();
    let arg0 = args.next().unwrap_or_else(|| exe.clone().into_os_string());
    Err(Command::new(&exe)
        .arg0(arg0)
        .args(args)
        .env(VAR, value)
        .exec())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_tunables_are_added_and_the_users_are_kept() {
        let all = "glibc.malloc.trim_threshold=1099511627776:glibc.malloc.mmap_threshold=33554432";
        assert_eq!(with_retention(None).as_deref(), Some(all));
        assert_eq!(with_retention(Some("")).as_deref(), Some(all));
        assert_eq!(with_retention(Some(all)), None);
        // Other tunables stay; ours come after them.
        assert_eq!(
            with_retention(Some("glibc.malloc.arena_max=1")).as_deref(),
            Some(&*format!("glibc.malloc.arena_max=1:{all}"))
        );
        // A key the user set keeps the user's value; only the other one is added.
        assert_eq!(
            with_retention(Some("glibc.malloc.trim_threshold=0")).as_deref(),
            Some("glibc.malloc.trim_threshold=0:glibc.malloc.mmap_threshold=33554432")
        );
        // A key is matched whole, not as a prefix of another.
        assert_eq!(
            with_retention(Some(
                "glibc.malloc.mmap_threshold_x=1:glibc.malloc.trim_threshold=5"
            ))
            .as_deref(),
            Some(
                "glibc.malloc.mmap_threshold_x=1:glibc.malloc.trim_threshold=5:glibc.malloc.mmap_threshold=33554432"
            )
        );
    }
}
