//! The `mpeds` binary. All the work happens in the library ([`mpeds::cli::main`]
//! parses, runs the verb and prints errors as one line); src/cli/ holds one file per verb.

fn main() {
    std::process::exit(mpeds::cli::main(std::env::args_os().skip(1)));
}
