//! The documented CSV run-log format (columns with units): writer and tolerant reader.
