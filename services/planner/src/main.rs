//! `henre-planner`: the process wrapper (not yet wired).

fn main() {
    eprintln!("henre-planner: not wired yet");
    std::process::exit(2);
}
