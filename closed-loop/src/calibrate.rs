//! Relief-valve calibration (see issue 5).
