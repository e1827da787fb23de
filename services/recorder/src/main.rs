//! `henre-recorder`: the process wrapper (not yet wired).

fn main() {
    eprintln!("henre-recorder: not wired yet");
    std::process::exit(2);
}
