//! The hydraulic supervisor: cylinder velocity/flow control (Fig. 4.30), flow limiter, electronic load sensing with the MWMF, relief-valve map.
