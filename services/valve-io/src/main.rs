//! `henre-valve-io`: the process wrapper (not yet wired).

fn main() {
    eprintln!("henre-valve-io: not wired yet");
    std::process::exit(2);
}
