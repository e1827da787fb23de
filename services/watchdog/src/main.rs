//! `henre-watchdog`: the process wrapper (not yet wired).

fn main() {
    eprintln!("henre-watchdog: not wired yet");
    std::process::exit(2);
}
