//! `henre-supervisor`: the process wrapper (not yet wired).

fn main() {
    eprintln!("henre-supervisor: not wired yet");
    std::process::exit(2);
}
