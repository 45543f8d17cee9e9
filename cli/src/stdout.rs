//! Writing to stdout without panicking: what a command-line tool does when
//! its reader goes away (`maple envs list | head -1`) or the disk is full.
//!
//! std's `println!` panics when the write fails. The crate's `println!` is
//! routed here instead (see `main.rs`): a broken pipe ends the process
//! quietly with exit code 0, as ripgrep does (the reader asked for no more);
//! any other failure (`/dev/full`: no space left) prints one error line to
//! stderr and exits with code 1. Both are final: nothing further is written,
//! and a run folder is complete before its summary is printed.

use std::io::Write;

/// Write `args` to stdout and flush, or end the process as described above.
pub fn write(args: std::fmt::Arguments<'_>) {
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.flush()) {
        exit_on(&e);
    }
}

/// Write `args` to stderr, ignoring a failure (there is nowhere left to report it).
pub fn diagnostic(args: std::fmt::Arguments<'_>) {
    let _ = std::io::stderr().lock().write_fmt(args);
}

/// Whether an error chain holds a broken pipe (for errors that reach `main`).
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

fn exit_on(e: &std::io::Error) -> ! {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(0);
    }
    diagnostic(format_args!("error: cannot write to stdout: {e}\n"));
    std::process::exit(1);
}
