fn main() {
    std::process::exit(actionspot::cli::main());
}
