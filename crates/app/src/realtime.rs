//! Real-time scheduling: a detector that must answer within milliseconds should not wait behind a
//! logger, a viewer or a build. `realtime_priority` in a detector's configuration puts its threads
//! under the kernel's SCHED_FIFO policy at that priority (1-99; 0 = the normal scheduler).

use anyhow::{Result, anyhow, bail};
use thread_priority::{
    RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
    set_thread_priority_and_policy, thread_native_id,
};

/// Highest SCHED_FIFO priority on Linux.
pub const MAX_PRIORITY: u8 = 99;

/// Checks a configured priority: 0 (normal scheduling) or 1-99.
pub fn validate(priority: u8, key: &str) -> Result<()> {
    if priority > MAX_PRIORITY {
        bail!(
            "{key} = {priority}: a SCHED_FIFO priority is 1-{MAX_PRIORITY} (0 = normal scheduling)"
        );
    }
    Ok(())
}

/// Puts the calling thread under SCHED_FIFO at `priority`; the threads it starts afterwards
/// (LCM's, the signal handler's) inherit it, so call it before creating them. `0` leaves the
/// normal scheduler and does nothing. An error (no permission, a bad value) names `key` and how
/// to grant the permission: a detector that was asked to run in real time does not quietly run
/// without.
pub fn apply(priority: u8, key: &str) -> Result<()> {
    validate(priority, key)?;
    if priority == 0 {
        return Ok(());
    }
    let value =
        ThreadPriorityValue::try_from(priority).map_err(|e| anyhow!("{key} = {priority}: {e}"))?;
    set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(|e| {
        anyhow!(
            "cannot run at SCHED_FIFO priority {priority} ({key}): {e:?}; run as root, give the \
             program CAP_SYS_NICE (`setcap cap_sys_nice+ep PROGRAM`) or an rtprio limit \
             (`ulimit -r`, limits.conf), or set {key} = 0"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scheduling policy of the calling thread, from /proc (1 = SCHED_FIFO, 0 = normal).
    fn policy_of_this_thread() -> (u32, u32) {
        let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap();
        // Fields after the command name (which may contain spaces) ...: priority fields 40, 41.
        let rest = &stat[stat.rfind(')').unwrap() + 2..];
        let f: Vec<&str> = rest.split_whitespace().collect();
        // `rest` starts at field 3 (state): field n is f[n - 3].
        (f[40 - 3].parse().unwrap(), f[41 - 3].parse().unwrap())
    }

    #[test]
    fn zero_is_normal_scheduling_and_above_99_is_refused() {
        assert!(apply(0, "timing.realtime_priority").is_ok());
        assert_eq!(policy_of_this_thread().1, 0);
        let e = apply(100, "timing.realtime_priority")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("timing.realtime_priority = 100") && e.contains("1-99"),
            "{e}"
        );
        assert!(validate(99, "k").is_ok() && validate(1, "k").is_ok());
    }

    #[test]
    fn a_priority_is_applied_or_refused_with_the_fix() {
        // In its own thread, so that the test harness's threads keep their scheduling.
        std::thread::spawn(|| match apply(7, "program.realtime_priority") {
            // Root or CAP_SYS_NICE (CI runs as root): the thread now runs under SCHED_FIFO 7.
            Ok(()) => assert_eq!(policy_of_this_thread(), (7, 1)),
            // Without the permission: an error that says how to grant it.
            Err(e) => {
                let e = e.to_string();
                assert!(
                    e.contains("program.realtime_priority") && e.contains("CAP_SYS_NICE"),
                    "{e}"
                );
                assert_eq!(policy_of_this_thread().1, 0);
            }
        })
        .join()
        .unwrap();
    }
}
