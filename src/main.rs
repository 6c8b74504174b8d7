//! The `actionspot` command line: one file per command in `cli/`, arguments turned into the
//! library's checked types once, every error's exit code decided in `cli::exit_code`.

mod bench;
mod cli;

fn main() {
    std::process::exit(cli::main());
}
