//! How a loop process starts and ends: its stop flag, its settings, its exit code.

use crate::sched::{RtGuard, RtOptions};

/// What a loop process does before its loop, once its arguments are checked: take the stop
/// flag of SIGINT and SIGTERM, apply `options` and say on stderr (`name: warning: ...`) what
/// could not be applied. Keep the guard for as long as the loop runs.
pub fn enter_loop(
    name: &str,
    options: &RtOptions,
) -> (RtGuard, std::sync::Arc<std::sync::atomic::AtomicBool>) {
    let stop = stop_on_signals();
    let (guard, warnings) = options.apply();
    for warning in warnings {
        crate::say!("{name}: warning: {warning}");
    }
    (guard, stop)
}

/// The exit code of a loop process that a signal stopped in the middle of a run: the plant
/// before the end of its scenario, the controller in the middle of a run it was serving. However
/// cleanly it left, it did not do what it was started for. A launcher on another host than the
/// plant takes the controller's word for it; beside the plant the monitor's verdict on the
/// flight it recorded (incomplete) is the launch's.
pub const EXIT_STOPPED_MID_RUN: u8 = 3;

/// How a loop's run ended: its closing line, and the exit code (0 unless the run says it did
/// not do what it was started for).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Closing {
    pub line: String,
    pub code: u8,
}

impl From<String> for Closing {
    fn from(line: String) -> Closing {
        Closing { line, code: 0 }
    }
}

/// The `main` of a loop process once its command line is parsed. `config` is what the
/// arguments' checks made of them: an error is a usage error (exit code 2). `check` (`--check`)
/// ends the process there, with success. Otherwise [`enter_loop`] with the options `options`
/// picks for the configuration, then `run` the loop: its closing line (with its exit code), or
/// its error (exit code 1), goes to stderr as `name: ...`, with the settings still held.
pub fn loop_process_main<C, E: std::fmt::Display>(
    name: &str,
    config: Result<C, impl std::fmt::Display>,
    check: bool,
    options: impl FnOnce(&C) -> RtOptions,
    run: impl FnOnce(&C, &std::sync::Arc<std::sync::atomic::AtomicBool>) -> Result<Closing, E>,
) -> std::process::ExitCode {
    use std::process::ExitCode;
    let config = match config {
        Ok(c) => c,
        Err(e) => {
            crate::say!("{name}: {e}");
            return ExitCode::from(2);
        }
    };
    if check {
        return ExitCode::SUCCESS;
    }
    let (_guard, stop) = enter_loop(name, &options(&config));
    match run(&config, &stop) {
        Ok(closing) => {
            crate::say!("{name}: {}", closing.line);
            ExitCode::from(closing.code)
        }
        Err(e) => {
            crate::say!("{name}: {e}");
            ExitCode::FAILURE
        }
    }
}

/// [`stop_on_signals`], for a process whose waits do not all look at the flag (the tuner, while
/// its threads fly a swarm): the second SIGINT or SIGTERM ends the process as the signal would
/// by default, so that a user is never left without a way out but SIGKILL. The first writes
/// `notice` to stderr, so that the user knows it was heard and what a second one would do.
pub fn stop_on_signals_or_die_on_the_second(
    notice: &'static str,
) -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    use std::sync::Arc;
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // Registered before the flag's own handler: it acts only once the flag is set.
        signal_hook::flag::register_conditional_default(signal, Arc::clone(&stop))
            .expect("a signal handler");
        signal_hook::flag::register(signal, Arc::clone(&stop)).expect("a signal handler");
        // SAFETY: the handler makes one write(2) of a static string, which is async-signal-safe.
        unsafe {
            signal_hook::low_level::register(signal, move || {
                libc::write(2, notice.as_ptr().cast(), notice.len());
            })
        }
        .expect("a signal handler");
    }
    stop
}

/// A flag set by SIGINT or SIGTERM: a process's loops poll it and end through their own
/// teardown (leaving the bus, writing their files) instead of dying mid-period.
pub fn stop_on_signals() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    use std::sync::{Arc, atomic::AtomicBool};
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop)).expect("a signal handler");
    }
    stop
}
