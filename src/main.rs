//! The `mpeds` binary: parses the command line and maps errors to one line on stderr.
//! All the work happens in the library; src/cli/ holds one file per verb.

use clap::Parser;
use mpeds::cli;

fn main() {
    let started = std::time::SystemTime::now();
    let args = match cli::Cli::try_parse() {
        Ok(args) => args,
        Err(e) if !e.use_stderr() => e.exit(), // --help, --version
        Err(e) => {
            // clap's error, its usage and tips, folded onto one line like ours.
            let text = e.render().to_string();
            let msg = text
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with("For more information"))
                .map(|l| l.strip_prefix("error: ").unwrap_or(l))
                .collect::<Vec<_>>()
                .join("; ");
            eprintln!("mpeds: error: {msg}");
            std::process::exit(2);
        }
    };
    let result = cli::run(args);
    log_step(started, result.is_ok());
    if let Err(e) = result {
        // One line: what failed, with its causes joined on the same line.
        let msg = e
            .chain()
            .map(|c| c.to_string())
            .collect::<Vec<_>>()
            .join(": ");
        // Some library errors (polars, arrow) span lines: fold them onto this one.
        let msg = msg
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect::<Vec<_>>()
            .join(" ");
        eprintln!("mpeds: error: {msg}");
        std::process::exit(1);
    }
}

/// With MPEDS_STEP_LOG=FILE, appends one tab-separated line per run: start and end (Unix
/// seconds), wall and CPU seconds, `ok` or `failed`, and the command line. The Makefile
/// sets it, so the time of an experiment that make resumed across sessions still adds up
/// (`make times`). A log that cannot be written is reported and does not fail the step.
fn log_step(started: std::time::SystemTime, ok: bool) {
    let Some(path) = std::env::var_os("MPEDS_STEP_LOG").filter(|p| !p.is_empty()) else {
        return;
    };
    let unix = |t: std::time::SystemTime| {
        t.duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64())
    };
    let ended = std::time::SystemTime::now();
    let wall = ended
        .duration_since(started)
        .map_or(0.0, |d| d.as_secs_f64());
    let cpu = cpu_seconds().map_or(String::new(), |s| format!("{s:.2}"));
    let command: Vec<String> = std::env::args()
        .map(|a| a.replace(['\t', '\n'], " "))
        .collect();
    let line = format!(
        "{:.3}\t{:.3}\t{wall:.3}\t{cpu}\t{}\t{}\n",
        unix(started),
        unix(ended),
        if ok { "ok" } else { "failed" },
        command.join(" ")
    );
    // One write of one line in append mode: lines of steps run side by side stay whole.
    let written = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .and_then(|mut f| std::io::Write::write_all(&mut f, line.as_bytes()));
    if let Err(e) = written {
        eprintln!(
            "mpeds: warning: cannot append to the step log {}: {e}",
            std::path::Path::new(&path).display()
        );
    }
}

/// User + system CPU seconds of this process so far (Linux: /proc/self/stat, in clock
/// ticks of 1/100 s); `None` elsewhere.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The command name (field 2) may hold spaces; the fields after its ')' do not.
    let rest = &stat[stat.rfind(')')? + 1..];
    let mut fields = rest.split_whitespace().skip(11); // fields 14 (utime) and 15 (stime)
    let utime: f64 = fields.next()?.parse().ok()?;
    let stime: f64 = fields.next()?.parse().ok()?;
    Some((utime + stime) / 100.0)
}
