//! The bench launcher: spawns, reaps and restarts services with back-off, runs iceoryx2 dead-node cleanup, live status.
