//! `henre-sim-plant`: the process wrapper (not yet wired).

fn main() {
    eprintln!("henre-sim-plant: not wired yet");
    std::process::exit(2);
}
