//! Sim-to-real gap diagnosis: multiple-shooting replay, localisation by channel × regime, effect attribution on held-out data, synthetic evaluation.
