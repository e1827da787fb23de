//! The safety service: heartbeat/freshness deadlines, safe hold (spools centred, relief minimum, enable line dropped), dead-node cleanup.
