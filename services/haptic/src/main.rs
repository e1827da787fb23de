//! `henre-haptic`: the process wrapper (not yet wired).

fn main() {
    eprintln!("henre-haptic: not wired yet");
    std::process::exit(2);
}
