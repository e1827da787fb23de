//! MCAP recording of the IPC topics (schemas included) and reading it back.
