//! The recorder: subscribes to every topic and writes MCAP at full rate.
