//! Valve I/O: the only process that touches actuators; validates commands, goes neutral on stale/invalid input, hardware backends.
