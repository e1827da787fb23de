//! Service runtime: iceoryx2 node per deployment prefix, real-time and lockstep cycle loops, heartbeats, signals, tracing and the deployment file.
