//! The `mpeds` binary. All the work happens in the library ([`mpeds::cli::main`]
//! parses, runs the verb and prints errors as one line); src/cli/ holds one file per verb.

fn main() {
    default_sigpipe();
    std::process::exit(mpeds::cli::main(std::env::args_os().skip(1)));
}

/// Rust starts programs with SIGPIPE ignored, so `mpeds inspect DIR | head` would
/// panic on the closed pipe; a command-line tool ends quietly instead, as coreutils do.
#[cfg(unix)]
fn default_sigpipe() {
    unsafe extern "C" {
        fn signal(signum: i32, handler: usize) -> usize;
    }
    const SIGPIPE: i32 = 13; // the same number on Linux and macOS
    const SIG_DFL: usize = 0;
    // SAFETY: signal(2) with SIG_DFL, before any other thread exists.
    unsafe {
        signal(SIGPIPE, SIG_DFL);
    }
}

#[cfg(not(unix))]
fn default_sigpipe() {}
