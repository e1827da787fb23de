//! The coordinated-motion planner: constrained IK, mode law (Eq. 7.1), impedance shaping (Eq. 7.9–7.11), fixtures, bucket force estimate, coupling force.
