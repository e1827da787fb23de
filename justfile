# Daily shortcuts; README gives the plain cargo commands for a fresh machine.

# run the main job (bench with the sim-plant)
demo:
    cargo run --release --bin henre -- demo

# the test suite, as CI runs it
test:
    cargo test --workspace

# everything CI does
ci:
    .ci/run

# criterion benchmarks
bench:
    cargo bench --workspace

fmt:
    cargo fmt --all

clippy:
    cargo clippy --workspace --all-targets
