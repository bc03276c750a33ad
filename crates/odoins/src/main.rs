//! The `odoins` command-line tool.

fn main() {
    eprintln!("odoins: not built yet (the pipeline lands with its own issue)");
    std::process::exit(1);
}
