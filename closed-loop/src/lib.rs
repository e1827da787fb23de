//! In-process closed loop (operator/script → planner → supervisor → plant) for batch scenarios and studies, deterministic for a seed.
