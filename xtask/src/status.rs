//! How a launched binary ended, in words: a binary killed by a signal is said so (with the
//! signal's name), not just "exit 1". Shared with the experiments' hostile-input tests.

use std::process::ExitStatus;

/// The name of a common POSIX signal, with what usually sends it.
fn signal_name(sig: i32) -> &'static str {
    match sig {
        1 => "SIGHUP, the terminal closed",
        2 => "SIGINT, Ctrl-C",
        6 => "SIGABRT, an abort (e.g. an allocation that failed)",
        9 => "SIGKILL, e.g. the out-of-memory killer or `kill -9`",
        11 => "SIGSEGV, a crash",
        15 => "SIGTERM, asked to stop",
        _ => "a signal",
    }
}

/// A line saying that `bin` was killed by a signal, or `None` when it exited (successfully or
/// with an error code, which the binary explains itself).
pub fn killed_by_signal(bin: &str, status: &ExitStatus) -> Option<String> {
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        if let Some(sig) = status.signal() {
            return Some(format!(
                "xtask: `{bin}` was killed by signal {sig} ({}); what it finished is kept: rerun the \
                 command to resume (`train`: with --resume)",
                signal_name(sig)
            ));
        }
    }
    let _ = (bin, status, signal_name);
    None
}

/// Wait for `child` (the release binary, through `cargo run`, which becomes it) while it handles
/// the stop signals: Ctrl-C's SIGINT reaches the child from the terminal itself, so this process
/// only does not die of it (and so waits while a long study writes its checkpoints, then reports);
/// a SIGTERM sent to this process alone is passed on to the child.
pub fn wait_passing_signals(child: &mut std::process::Child) -> std::io::Result<ExitStatus> {
    #[cfg(unix)]
    {
        use signal_hook::consts::{SIGINT, SIGTERM};
        use std::sync::Arc;
        use std::sync::atomic::{AtomicBool, Ordering};
        let (int, term) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicBool::new(false)));
        let ids = [
            signal_hook::flag::register(SIGINT, int)?,
            signal_hook::flag::register(SIGTERM, Arc::clone(&term))?,
        ];
        let pid = child.id().to_string();
        let status = loop {
            if let Some(st) = child.try_wait()? {
                break st;
            }
            if term.swap(false, Ordering::Relaxed) {
                // (`kill`, not a libc call: this crate stays dependency-light)
                std::process::Command::new("kill").args(["-TERM", &pid]).status().ok();
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        };
        for id in ids {
            signal_hook::low_level::unregister(id);
        }
        Ok(status)
    }
    #[cfg(not(unix))]
    child.wait()
}
