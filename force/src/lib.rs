//! Bucket force from pressures (thesis Ch. 5): identification regressors, sequential and concurrent LLS for gravity and friction, the online estimate F̂_e = J^{-T} τ̂_e, and the load-cell model.
