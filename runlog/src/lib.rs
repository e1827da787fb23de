//! The run log: documented CSV columns with units, writer and tolerant reader, and MCAP recording of IPC topics.
