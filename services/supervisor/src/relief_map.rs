//! Relief-valve map (§4.3.4, Fig. 4.13–4.14): the measured steady-state surface
//! P_s(V_p, Q_bypass) of the electro-proportional relief valve, fitted from calibration points
//! and inverted for control, V_p = f(P_sd, Q_bypass = Q_min).
//!
//! **Model choice: a monotone 2-D table with bilinear interpolation**, not a small parametric
//! model or a neural network (the thesis trained one offline). Reasons:
//! - the surface has two regimes — above ≈ 10 L/min the pressure depends mainly on V_p and
//!   rises slightly with flow, below it drops off sharply (Fig. 4.14) — which a low-order model
//!   captures poorly while a table follows whatever the sweep measured;
//! - the calibration (`henre calibrate relief`) sweeps V_p × bypass flow, i.e. it produces
//!   points that already lie near a grid, so a table is the direct summary of the data;
//! - monotonicity in V_p can be *enforced* (a pool-adjacent-violators projection along V_p in
//!   every bypass row), which makes the inverse exist and be unique, and bilinear interpolation
//!   of rows that are non-decreasing in V_p is non-decreasing in V_p at any bypass flow;
//! - the inverse is exact and cheap (a search over ≤ a few dozen nodes, no iteration), and the
//!   fitted table is plain numbers that a person can read in the deployment TOML.
//!
//! Fitting is a lattice regression: the node pressures minimise
//! Σ_points (P_s − bilinear(V, Q))² + λ Σ (second differences along V and along Q)², so cells
//! without data are filled smoothly, then every row is projected to be non-decreasing in V_p.
//! Held-out points report the forward error (Pa) and the inverse error (V).
//!
//! In the loop the bypass flow is **not** measured (flow-meter spikes destabilise the pressure
//! control, §4.3.4): the supervisor inverts at Q_min, the bypass the flow limiter guarantees,
//! so the pump pressure is not lower than requested.

use serde::{Deserialize, Serialize};

/// One steady-state calibration point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReliefPoint {
    /// Relief-valve input V_p (V).
    pub voltage_v: f64,
    /// Flow through the relief valve Q_bypass (m³/s).
    pub bypass_m3s: f64,
    /// Measured supply pressure P_s (Pa).
    pub pressure_pa: f64,
}

/// Grid and smoothing of a fit.
#[derive(Clone, Debug, PartialEq)]
pub struct ReliefGrid {
    /// V_p nodes (V), strictly increasing, ≥ 2.
    pub voltage_nodes_v: Vec<f64>,
    /// Q_bypass nodes (m³/s), strictly increasing, ≥ 2.
    pub bypass_nodes_m3s: Vec<f64>,
    /// λ of the second-difference penalty, relative to one data point (≥ 0; > 0 needed when some
    /// cells have no data).
    pub smoothing: f64,
}

const LPM: f64 = 1e-3 / 60.0;

impl Default for ReliefGrid {
    /// 0–10 V in 1 V steps × 0–35 L/min, denser below 10 L/min where the surface bends.
    fn default() -> Self {
        Self {
            voltage_nodes_v: (0..=10).map(f64::from).collect(),
            bypass_nodes_m3s: [0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0]
                .iter()
                .map(|q| q * LPM)
                .collect(),
            smoothing: 1e-3,
        }
    }
}

/// Why a map could not be built, fitted or read (the field is named).
#[derive(Debug, thiserror::Error)]
pub enum ReliefMapError {
    #[error("relief map: `{field}` {problem}")]
    Invalid { field: &'static str, problem: &'static str },
    #[error("relief map: calibration point {index} is not finite")]
    PointNotFinite { index: usize },
    #[error("relief map: {0} calibration points are too few for the grid (need ≥ 4, spread over V_p and Q_bypass)")]
    TooFewPoints(usize),
    #[error("relief map: the fit is singular (points do not constrain the grid; add smoothing or points)")]
    Singular,
    #[error("relief map TOML: {0}")]
    Toml(String),
}

/// The fitted surface P_s(V_p, Q_bypass) on a grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReliefMap {
    /// V_p nodes (V), strictly increasing.
    pub voltage_nodes_v: Vec<f64>,
    /// Q_bypass nodes (m³/s), strictly increasing.
    pub bypass_nodes_m3s: Vec<f64>,
    /// P_s (Pa): one row per bypass node, one entry per voltage node; rows non-decreasing.
    pub pressure_pa: Vec<Vec<f64>>,
}

/// Errors of a map against points.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize)]
pub struct MapError {
    /// Points evaluated.
    pub n: usize,
    /// Forward error P_map(V, Q) − P_meas: RMS and max |·| (Pa).
    pub pressure_rmse_pa: f64,
    pub pressure_max_abs_pa: f64,
    /// Inverse error V_map(P_meas, Q) − V_meas over the points with Q ≥ the regulating bypass
    /// flow (below it the surface is too flat in V_p for the inverse to mean anything).
    pub n_inverse: usize,
    pub voltage_rmse_v: f64,
    pub voltage_max_abs_v: f64,
    /// Forward error over the same points as the inverse error (Q ≥ the regulating bypass
    /// flow, where the supervisor reads the map): RMS and max |·| (Pa).
    pub pressure_rmse_regulating_pa: f64,
    pub pressure_max_abs_regulating_pa: f64,
}

/// Errors on the training part and the held-out part of a calibration set.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FitReport {
    pub train: MapError,
    pub held_out: MapError,
}

fn strictly_increasing(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite()) && v.windows(2).all(|w| w[1] > w[0])
}

/// Index i and fraction t with nodes[i] ≤ x ≤ nodes[i+1] (x clamped to the node range).
#[inline]
fn locate(nodes: &[f64], x: f64) -> (usize, f64) {
    let n = nodes.len();
    if x <= nodes[0] {
        return (0, 0.0);
    }
    if x >= nodes[n - 1] {
        return (n - 2, 1.0);
    }
    let mut i = 0;
    while i + 2 < n && nodes[i + 1] <= x {
        i += 1;
    }
    (i, (x - nodes[i]) / (nodes[i + 1] - nodes[i]))
}

/// Pool-adjacent-violators: the closest (least squares) non-decreasing sequence.
fn make_non_decreasing(row: &mut [f64]) {
    // Blocks of (sum, count), merged while their means decrease.
    let mut blocks: Vec<(f64, usize)> = Vec::with_capacity(row.len());
    for &x in row.iter() {
        blocks.push((x, 1));
        while blocks.len() > 1 {
            let (s1, c1) = blocks[blocks.len() - 1];
            let (s0, c0) = blocks[blocks.len() - 2];
            if s0 / c0 as f64 > s1 / c1 as f64 {
                blocks.pop();
                let last = blocks.len() - 1;
                blocks[last] = (s0 + s1, c0 + c1);
            } else {
                break;
            }
        }
    }
    let mut k = 0;
    for (s, c) in blocks {
        for _ in 0..c {
            row[k] = s / c as f64;
            k += 1;
        }
    }
}

impl ReliefMap {
    /// The nominal surface read off the thesis's Fig. 4.13–4.14 (V_p = 3, 5, 7, 10 V give
    /// ≈ 2, 5, 8.5, 13 MPa above 10 L/min, rising slightly with flow; sharp drop below it) —
    /// the default until `henre calibrate relief` has measured the real valve.
    pub fn nominal() -> Self {
        let grid = ReliefGrid::default();
        let pressure_pa = grid
            .bypass_nodes_m3s
            .iter()
            .map(|&q| grid.voltage_nodes_v.iter().map(|&v| nominal_surface_pa(v, q)).collect())
            .collect();
        Self { voltage_nodes_v: grid.voltage_nodes_v, bypass_nodes_m3s: grid.bypass_nodes_m3s, pressure_pa }
    }

    /// Structural checks: node vectors strictly increasing, table sized, finite, rows monotone.
    pub fn validate(&self) -> Result<(), ReliefMapError> {
        let bad = |field, problem| Err(ReliefMapError::Invalid { field, problem });
        if self.voltage_nodes_v.len() < 2 || !strictly_increasing(&self.voltage_nodes_v) {
            return bad("voltage_nodes_v", "must be ≥ 2 finite, strictly increasing values");
        }
        if self.bypass_nodes_m3s.len() < 2 || !strictly_increasing(&self.bypass_nodes_m3s) {
            return bad("bypass_nodes_m3s", "must be ≥ 2 finite, strictly increasing values");
        }
        if self.pressure_pa.len() != self.bypass_nodes_m3s.len()
            || self.pressure_pa.iter().any(|r| r.len() != self.voltage_nodes_v.len())
        {
            return bad("pressure_pa", "must have one row per bypass node and one entry per voltage node");
        }
        if self.pressure_pa.iter().flatten().any(|p| !p.is_finite()) {
            return bad("pressure_pa", "must be finite");
        }
        if self.pressure_pa.iter().any(|r| r.windows(2).any(|w| w[1] < w[0])) {
            return bad("pressure_pa", "rows must be non-decreasing in voltage (the map must be invertible)");
        }
        Ok(())
    }

    /// Forward map P_s(V_p, Q_bypass) (Pa), bilinear, inputs clamped to the grid.
    pub fn pressure_pa(&self, voltage_v: f64, bypass_m3s: f64) -> f64 {
        let (i, t) = locate(&self.voltage_nodes_v, voltage_v);
        let (j, u) = locate(&self.bypass_nodes_m3s, bypass_m3s);
        let p = &self.pressure_pa;
        (1.0 - u) * ((1.0 - t) * p[j][i] + t * p[j][i + 1]) + u * ((1.0 - t) * p[j + 1][i] + t * p[j + 1][i + 1])
    }

    /// The pressure row at one bypass flow, interpolated between rows (non-decreasing in V).
    #[inline]
    fn row_at(&self, j: usize, u: f64, i: usize) -> f64 {
        (1.0 - u) * self.pressure_pa[j][i] + u * self.pressure_pa[j + 1][i]
    }

    /// Inverse: the lowest V_p whose steady pressure at `bypass_m3s` reaches `p_sd_pa`, clamped
    /// to the voltage nodes' range. Allocation-free (a scan over the voltage nodes).
    pub fn voltage_for(&self, p_sd_pa: f64, bypass_m3s: f64) -> f64 {
        let v = &self.voltage_nodes_v;
        let (j, u) = locate(&self.bypass_nodes_m3s, bypass_m3s);
        let n = v.len();
        if !p_sd_pa.is_finite() || p_sd_pa <= self.row_at(j, u, 0) {
            return v[0];
        }
        let mut lo = self.row_at(j, u, 0);
        for i in 0..n - 1 {
            let hi = self.row_at(j, u, i + 1);
            if hi >= p_sd_pa {
                let span = hi - lo;
                return if span > 0.0 { v[i] + (p_sd_pa - lo) / span * (v[i + 1] - v[i]) } else { v[i + 1] };
            }
            lo = hi;
        }
        v[n - 1]
    }

    /// The highest pressure the map can deliver at `bypass_m3s` (Pa).
    pub fn max_pressure_pa(&self, bypass_m3s: f64) -> f64 {
        let (j, u) = locate(&self.bypass_nodes_m3s, bypass_m3s);
        self.row_at(j, u, self.voltage_nodes_v.len() - 1)
    }

    /// Fit the grid to calibration points (lattice regression + monotone projection).
    pub fn fit(points: &[ReliefPoint], grid: &ReliefGrid) -> Result<Self, ReliefMapError> {
        let bad = |field, problem| Err(ReliefMapError::Invalid { field, problem });
        if grid.voltage_nodes_v.len() < 2 || !strictly_increasing(&grid.voltage_nodes_v) {
            return bad("voltage_nodes_v", "must be ≥ 2 finite, strictly increasing values");
        }
        if grid.bypass_nodes_m3s.len() < 2 || !strictly_increasing(&grid.bypass_nodes_m3s) {
            return bad("bypass_nodes_m3s", "must be ≥ 2 finite, strictly increasing values");
        }
        if !(grid.smoothing.is_finite() && grid.smoothing >= 0.0) {
            return bad("smoothing", "must be finite and ≥ 0");
        }
        if let Some(index) = points
            .iter()
            .position(|p| !(p.voltage_v.is_finite() && p.bypass_m3s.is_finite() && p.pressure_pa.is_finite()))
        {
            return Err(ReliefMapError::PointNotFinite { index });
        }
        if points.len() < 4 {
            return Err(ReliefMapError::TooFewPoints(points.len()));
        }
        let (nv, nq) = (grid.voltage_nodes_v.len(), grid.bypass_nodes_m3s.len());
        let n = nv * nq;
        let idx = |j: usize, i: usize| j * nv + i;
        let mut ata = nalgebra::DMatrix::<f64>::zeros(n, n);
        let mut atb = nalgebra::DVector::<f64>::zeros(n);
        // Pressures in MPa for conditioning.
        for p in points {
            let (i, t) = locate(&grid.voltage_nodes_v, p.voltage_v);
            let (j, u) = locate(&grid.bypass_nodes_m3s, p.bypass_m3s);
            let w = [
                (idx(j, i), (1.0 - u) * (1.0 - t)),
                (idx(j, i + 1), (1.0 - u) * t),
                (idx(j + 1, i), u * (1.0 - t)),
                (idx(j + 1, i + 1), u * t),
            ];
            for &(a, wa) in &w {
                atb[a] += wa * p.pressure_pa * 1e-6;
                for &(b, wb) in &w {
                    ata[(a, b)] += wa * wb;
                }
            }
        }
        // Second differences (scaled to unit node spacing) along V and along Q.
        let lam = grid.smoothing.max(1e-9);
        let mut add_diff = |a: usize, b: usize, c: usize| {
            let r = [(a, 1.0), (b, -2.0), (c, 1.0)];
            for &(x, wx) in &r {
                for &(y, wy) in &r {
                    ata[(x, y)] += lam * wx * wy;
                }
            }
        };
        for j in 0..nq {
            for i in 1..nv - 1 {
                add_diff(idx(j, i - 1), idx(j, i), idx(j, i + 1));
            }
        }
        for i in 0..nv {
            for j in 1..nq - 1 {
                add_diff(idx(j - 1, i), idx(j, i), idx(j + 1, i));
            }
        }
        let chol = ata.cholesky().ok_or(ReliefMapError::Singular)?;
        let sol = chol.solve(&atb);
        if sol.iter().any(|x| !x.is_finite()) {
            return Err(ReliefMapError::Singular);
        }
        let mut pressure_pa: Vec<Vec<f64>> = (0..nq).map(|j| (0..nv).map(|i| sol[idx(j, i)] * 1e6).collect()).collect();
        for row in &mut pressure_pa {
            make_non_decreasing(row);
        }
        let map = Self {
            voltage_nodes_v: grid.voltage_nodes_v.clone(),
            bypass_nodes_m3s: grid.bypass_nodes_m3s.clone(),
            pressure_pa,
        };
        map.validate()?;
        Ok(map)
    }

    /// Fit on all points but every `every`-th (deterministic split), report train and held-out
    /// errors. `regulating_bypass_m3s`: the inverse error counts points at or above it.
    pub fn fit_with_holdout(
        points: &[ReliefPoint],
        grid: &ReliefGrid,
        every: usize,
        regulating_bypass_m3s: f64,
    ) -> Result<(Self, FitReport), ReliefMapError> {
        if every < 2 {
            return Err(ReliefMapError::Invalid {
                field: "every", problem: "must be ≥ 2 (hold out every k-th point)"
            });
        }
        let (mut train, mut test) = (Vec::new(), Vec::new());
        for (k, p) in points.iter().enumerate() {
            if k % every == every - 1 { test.push(*p) } else { train.push(*p) }
        }
        let map = Self::fit(&train, grid)?;
        let report = FitReport {
            train: map.error_on(&train, regulating_bypass_m3s),
            held_out: map.error_on(&test, regulating_bypass_m3s),
        };
        Ok((map, report))
    }

    /// Forward and inverse errors of this map on `points`.
    pub fn error_on(&self, points: &[ReliefPoint], regulating_bypass_m3s: f64) -> MapError {
        let mut e = MapError { n: points.len(), ..MapError::default() };
        let (mut sp, mut sv, mut spr) = (0.0, 0.0, 0.0);
        for p in points {
            let dp = self.pressure_pa(p.voltage_v, p.bypass_m3s) - p.pressure_pa;
            sp += dp * dp;
            e.pressure_max_abs_pa = e.pressure_max_abs_pa.max(dp.abs());
            if p.bypass_m3s >= regulating_bypass_m3s {
                spr += dp * dp;
                e.pressure_max_abs_regulating_pa = e.pressure_max_abs_regulating_pa.max(dp.abs());
                let dv = self.voltage_for(p.pressure_pa, p.bypass_m3s) - p.voltage_v;
                sv += dv * dv;
                e.voltage_max_abs_v = e.voltage_max_abs_v.max(dv.abs());
                e.n_inverse += 1;
            }
        }
        if e.n > 0 {
            e.pressure_rmse_pa = (sp / e.n as f64).sqrt();
        }
        if e.n_inverse > 0 {
            e.voltage_rmse_v = (sv / e.n_inverse as f64).sqrt();
            e.pressure_rmse_regulating_pa = (spr / e.n_inverse as f64).sqrt();
        }
        e
    }

    /// The map as TOML (a `[relief_map]`-ready table body).
    pub fn to_toml_string(&self) -> Result<String, ReliefMapError> {
        toml::to_string(self).map_err(|e| ReliefMapError::Toml(e.to_string()))
    }

    /// Read and validate a map from TOML.
    pub fn from_toml_str(s: &str) -> Result<Self, ReliefMapError> {
        let map: Self = toml::from_str(s).map_err(|e| ReliefMapError::Toml(e.to_string()))?;
        map.validate()?;
        Ok(map)
    }

    /// The calibrated map of the default hifi plant ([`CALIBRATED_JD47_HIFI_TOML`], produced by
    /// `henre calibrate relief`): what the supervisor uses when its config has no map.
    pub fn calibrated_default() -> Self {
        // The embedded table is checked by the test `calibrated_default_is_valid`; should it
        // ever fail to parse, the nominal surface is the safe fallback.
        Self::from_toml_str(CALIBRATED_JD47_HIFI_TOML).unwrap_or_else(|_| Self::nominal())
    }

    /// `document` (a deployment TOML) with `[<section>.relief_map]` set to this map; every other
    /// table, key and comment is kept as it was. `section` is the supervisor's table name
    /// (`supervisor`).
    pub fn insert_into_toml(&self, document: &str, section: &str) -> Result<String, ReliefMapError> {
        let mut doc: toml_edit::DocumentMut =
            document.parse().map_err(|e: toml_edit::TomlError| ReliefMapError::Toml(e.to_string()))?;
        let body: toml_edit::DocumentMut =
            self.to_toml_string()?.parse().map_err(|e: toml_edit::TomlError| ReliefMapError::Toml(e.to_string()))?;
        let entry = doc.entry(section).or_insert_with(toml_edit::table);
        let Some(table) = entry.as_table_mut() else {
            return Err(ReliefMapError::Toml(format!("`{section}` is not a table in the deployment file")));
        };
        let mut map = body.as_table().clone();
        map.set_implicit(false);
        table.insert("relief_map", toml_edit::Item::Table(map));
        Ok(doc.to_string())
    }
}

/// The relief map calibrated on the default hifi plant (seed 1) by
/// `henre calibrate relief --plant hifi --map-out services/supervisor/data/relief_map_jd47_hifi.toml`.
pub const CALIBRATED_JD47_HIFI_TOML: &str = include_str!("../data/relief_map_jd47_hifi.toml");

/// The nominal surface behind [`ReliefMap::nominal`] (Pa): the regulated pressure P_reg(V_p)
/// through (0, 0.8), (3, 2.0), (5, 5.2), (7, 8.5), (10, 13.0) (V, MPa), rising 0.4 % per L/min
/// above 10 L/min, falling towards 0.8 MPa as the bypass flow vanishes (e-folding 2.5 L/min).
pub fn nominal_surface_pa(voltage_v: f64, bypass_m3s: f64) -> f64 {
    const KNOTS: [(f64, f64); 5] = [(0.0, 0.8e6), (3.0, 2.0e6), (5.0, 5.2e6), (7.0, 8.5e6), (10.0, 13.0e6)];
    let v = voltage_v.clamp(0.0, 10.0);
    let mut p_reg = KNOTS[4].1;
    for w in KNOTS.windows(2) {
        if v <= w[1].0 {
            p_reg = w[0].1 + (v - w[0].0) / (w[1].0 - w[0].0) * (w[1].1 - w[0].1);
            break;
        }
    }
    let q_lpm = (bypass_m3s / LPM).max(0.0);
    let p_min = 0.8e6;
    let rise = 1.0 + 0.004 * (q_lpm - 10.0);
    p_min + (p_reg * rise - p_min).max(0.0) * (1.0 - (-q_lpm / 2.5).exp())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A V_p × Q sweep of the nominal surface with deterministic "noise".
    fn sweep(noise_pa: f64) -> Vec<ReliefPoint> {
        let mut pts = Vec::new();
        let mut k = 0u32;
        for vi in 0..=20 {
            for qi in 0..=14 {
                let v = 0.5 * vi as f64;
                // Slightly off-grid bypass flows, as a real sweep would give.
                let q = (2.5 * qi as f64 + 0.3 * ((k * 7) % 5) as f64) * LPM;
                let wobble = ((k.wrapping_mul(2654435761u32) >> 16) as f64 / 65536.0 - 0.5) * 2.0;
                pts.push(ReliefPoint {
                    voltage_v: v,
                    bypass_m3s: q,
                    pressure_pa: nominal_surface_pa(v, q) + noise_pa * wobble,
                });
                k += 1;
            }
        }
        pts
    }

    #[test]
    fn nominal_map_is_valid_and_follows_fig_4_14() {
        let m = ReliefMap::nominal();
        m.validate().unwrap();
        let q = 15.0 * LPM;
        for (v, p_mpa) in [(3.0, 2.0), (5.0, 5.2), (7.0, 8.5), (10.0, 13.0)] {
            let p = m.pressure_pa(v, q) * 1e-6;
            assert!((p / (p_mpa * 1.02) - 1.0).abs() < 0.02, "{v} V: {p} MPa");
        }
        // Pressure drops off sharply below 10 L/min.
        assert!(m.pressure_pa(10.0, 2.0 * LPM) < 0.6 * m.pressure_pa(10.0, 10.0 * LPM));
    }

    #[test]
    fn inverse_round_trips_at_q_min() {
        let m = ReliefMap::nominal();
        let q_min = 10.0 * LPM;
        for p in [2.5e6, 3.5e6, 6.0e6, 9.0e6, 12.0e6] {
            let v = m.voltage_for(p, q_min);
            assert!((m.pressure_pa(v, q_min) - p).abs() < 1.0, "{p}: V = {v}");
        }
        // Out of range: clamped to the voltage nodes.
        assert_eq!(m.voltage_for(0.0, q_min), 0.0);
        assert_eq!(m.voltage_for(50e6, q_min), 10.0);
        assert_eq!(m.voltage_for(f64::NAN, q_min), 0.0);
        // More bypass flow → slightly more pressure → slightly less voltage for the same P.
        assert!(m.voltage_for(8e6, 30.0 * LPM) < m.voltage_for(8e6, q_min));
    }

    #[test]
    fn fit_recovers_the_surface_with_small_held_out_error() {
        let pts = sweep(0.05e6);
        let (map, report) = ReliefMap::fit_with_holdout(&pts, &ReliefGrid::default(), 5, 10.0 * LPM).unwrap();
        map.validate().unwrap();
        assert!(report.held_out.n > 50 && report.held_out.n_inverse > 20);
        // ±50 kPa of noise (≈ 29 kPa RMS): measured 58 kPa RMS / 0.08 V RMS / 0.23 V max held out.
        assert!(report.held_out.pressure_rmse_pa < 0.1e6, "{report:?}");
        assert!(report.held_out.voltage_rmse_v < 0.12, "{report:?}");
        assert!(report.held_out.voltage_max_abs_v < 0.35, "{report:?}");
        // The held-out error is an honest out-of-sample figure: larger than on the training part.
        assert!(report.held_out.pressure_rmse_pa > report.train.pressure_rmse_pa);
    }

    #[test]
    fn fit_enforces_monotone_rows() {
        // Non-monotone data (a dip at 6 V) still gives an invertible map.
        let mut pts = sweep(0.0);
        for p in &mut pts {
            if (p.voltage_v - 6.0).abs() < 0.3 {
                p.pressure_pa -= 3e6;
            }
        }
        let map = ReliefMap::fit(&pts, &ReliefGrid::default()).unwrap();
        for row in &map.pressure_pa {
            assert!(row.windows(2).all(|w| w[1] >= w[0]));
        }
    }

    #[test]
    fn fit_rejects_bad_input() {
        let g = ReliefGrid::default();
        assert!(matches!(ReliefMap::fit(&[], &g), Err(ReliefMapError::TooFewPoints(0))));
        let mut pts = sweep(0.0);
        pts[3].pressure_pa = f64::NAN;
        assert!(matches!(ReliefMap::fit(&pts, &g), Err(ReliefMapError::PointNotFinite { index: 3 })));
        let g2 = ReliefGrid { voltage_nodes_v: vec![0.0, 0.0, 1.0], ..ReliefGrid::default() };
        assert!(matches!(
            ReliefMap::fit(&sweep(0.0), &g2),
            Err(ReliefMapError::Invalid { field: "voltage_nodes_v", .. })
        ));
    }

    #[test]
    fn toml_round_trip_and_validation() {
        let m = ReliefMap::nominal();
        let s = m.to_toml_string().unwrap();
        let back = ReliefMap::from_toml_str(&s).unwrap();
        assert_eq!(back, m);
        // Unknown fields and invalid tables are rejected with the field named.
        assert!(matches!(ReliefMap::from_toml_str(&format!("{s}\nextra = 1\n")), Err(ReliefMapError::Toml(_))));
        let mut bad = m.clone();
        bad.pressure_pa[2][5] = 0.0;
        let e = ReliefMap::from_toml_str(&bad.to_toml_string().unwrap()).unwrap_err();
        assert!(e.to_string().contains("pressure_pa"), "{e}");
    }

    #[test]
    fn calibrated_default_is_valid() {
        let m = ReliefMap::from_toml_str(CALIBRATED_JD47_HIFI_TOML).expect("embedded calibrated map");
        assert_eq!(ReliefMap::calibrated_default(), m);
    }

    #[test]
    fn insert_into_toml_keeps_the_rest_of_the_file() {
        let m = ReliefMap::nominal();
        let doc = "# bench deployment\n[deployment]\nprefix = \"bench\" # keep me\n\n[supervisor]\nk_p = 5.0\n\n[supervisor.relief_map]\nvoltage_nodes_v = [0.0, 1.0]\n\n[watchdog]\ndeadline_ms = 5\n";
        let out = m.insert_into_toml(doc, "supervisor").unwrap();
        assert!(out.starts_with("# bench deployment\n[deployment]\nprefix = \"bench\" # keep me\n"), "{out}");
        assert!(out.contains("k_p = 5.0") && out.contains("[watchdog]\ndeadline_ms = 5"), "{out}");
        let v: toml::Table = toml::from_str(&out).unwrap();
        let back: ReliefMap = v["supervisor"]["relief_map"].clone().try_into().unwrap();
        assert_eq!(back, m);
        // a file without a supervisor table gets one
        let out = m.insert_into_toml("[deployment]\nprefix = \"x\"\n", "supervisor").unwrap();
        assert!(out.contains("[supervisor.relief_map]"), "{out}");
        assert!(m.insert_into_toml("supervisor = 3\n", "supervisor").is_err());
    }

    #[test]
    fn pav_is_least_squares_monotone() {
        let mut r = vec![1.0, 3.0, 2.0, 4.0, 0.0];
        make_non_decreasing(&mut r);
        assert_eq!(r, vec![1.0, 2.25, 2.25, 2.25, 2.25]);
    }
}
