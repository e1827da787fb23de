//! Linear least squares for the gravity and friction parameters: the **sequential** LLS
//! bucket → stick → boom (Eq. 5.12–5.32: each joint's fit subtracts the gravity of the distal
//! links found before it, so errors add up towards the base) and the **concurrent** LLS (one
//! stacked system over all 18 parameters, Eq. 5.33–5.35), with the evaluation of Table 5.1
//! (MSE of F̂_hydr per degree of freedom, N²) and the parameter table of Table 5.2.
//!
//! The solver scales every column to unit norm and uses the SVD (`W \ B` of the thesis); a
//! column with no excitation (e.g. no retracting samples for b_v⁻) is reported as unidentified
//! and its parameter left at 0 instead of producing a huge value.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::ForceError;
use crate::params::{ArmJoint, ForceParams, JointParams, PARAM_NAMES};
use crate::regressor::{IdentSample, PARAMS_PER_JOINT, distal_links, gravity_columns, link_angle, own_row};

/// Which LLS.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LlsMethod {
    /// Bucket, then stick, then boom (Eq. 5.12–5.32).
    Sequential,
    /// All joints in one stacked system (Eq. 5.33–5.35).
    Concurrent,
}

impl LlsMethod {
    pub const fn name(self) -> &'static str {
        match self {
            LlsMethod::Sequential => "sequential",
            LlsMethod::Concurrent => "concurrent",
        }
    }
}

/// Result of one identification.
#[derive(Clone, Debug, PartialEq)]
pub struct Identification {
    pub method: LlsMethod,
    pub params: ForceParams,
    /// Table 5.1: MSE of F̂_hydr against F_hydr per DOF `[boom, stick, bucket]` (N²).
    pub mse_n2: [f64; 3],
    /// Number of samples ("sets") per DOF `[boom, stick, bucket]`.
    pub samples: [usize; 3],
    /// Parameters without excitation in the data (left at 0), as `joint.parameter`.
    pub unidentified: Vec<String>,
    /// Sum of squared torque residuals over every sample (N²·m²): what the concurrent LLS
    /// minimises.
    pub torque_sse: f64,
}

/// Relative singular-value threshold below which a direction counts as unexcited.
const RANK_TOL: f64 = 1e-9;

/// Solves min ‖W Φ − B‖ with column scaling; returns Φ and which columns had data.
fn solve(w: &DMatrix<f64>, b: &DVector<f64>) -> Result<(DVector<f64>, Vec<bool>), ForceError> {
    let cols = w.ncols();
    let mut scaled = w.clone();
    let mut scale = vec![0.0; cols];
    let mut excited = vec![false; cols];
    for k in 0..cols {
        let n = w.column(k).norm();
        if n > 0.0 && n.is_finite() {
            scale[k] = 1.0 / n;
            excited[k] = true;
            scaled.column_mut(k).scale_mut(scale[k]);
        } else {
            scaled.column_mut(k).fill(0.0);
        }
    }
    let svd = scaled.svd(true, true);
    let smax = svd.singular_values.max();
    if !(smax > 0.0) {
        return Err(ForceError::NoExcitation);
    }
    let x = svd.solve(b, smax * RANK_TOL).map_err(|e| ForceError::Solver(e.to_string()))?;
    let mut phi = DVector::zeros(cols);
    for k in 0..cols {
        phi[k] = x[k] * scale[k];
    }
    if !phi.iter().all(|v| v.is_finite()) {
        return Err(ForceError::Solver("non-finite solution".into()));
    }
    Ok((phi, excited))
}

fn samples_of(samples: &[IdentSample], j: ArmJoint) -> Vec<&IdentSample> {
    samples.iter().filter(|s| s.joint == j && s.is_usable()).collect()
}

fn count(samples: &[IdentSample]) -> [usize; 3] {
    let mut n = [0; 3];
    for s in samples.iter().filter(|s| s.is_usable()) {
        n[s.joint.index()] += 1;
    }
    n
}

/// Identify Φ2, Φ3, Φ4 from identification samples with the chosen LLS.
pub fn identify(samples: &[IdentSample], method: LlsMethod) -> Result<Identification, ForceError> {
    let n = count(samples);
    for j in ArmJoint::ALL {
        if n[j.index()] < PARAMS_PER_JOINT {
            return Err(ForceError::TooFewSamples { joint: j.name(), found: n[j.index()], needed: PARAMS_PER_JOINT });
        }
    }
    let (params, unidentified) = match method {
        LlsMethod::Sequential => sequential(samples)?,
        LlsMethod::Concurrent => concurrent(samples)?,
    };
    let mse_n2 = mse_per_dof(&params, samples);
    let torque_sse = torque_sse(&params, samples);
    Ok(Identification { method, params, mse_n2, samples: n, unidentified, torque_sse })
}

fn unidentified_names(j: ArmJoint, excited: &[bool]) -> Vec<String> {
    excited.iter().zip(PARAM_NAMES).filter(|(e, _)| !**e).map(|(_, n)| format!("{}.{}", j.name(), n)).collect()
}

fn sequential(samples: &[IdentSample]) -> Result<(ForceParams, Vec<String>), ForceError> {
    let mut params = ForceParams { description: "sequential LLS (Eq. 5.12-5.32)".into(), ..ForceParams::default() };
    let mut missing = Vec::new();
    for j in ArmJoint::SEQUENTIAL_ORDER {
        let rows = samples_of(samples, j);
        let mut w = DMatrix::zeros(rows.len(), PARAMS_PER_JOINT);
        let mut b = DVector::zeros(rows.len());
        for (i, s) in rows.iter().enumerate() {
            let r = own_row(s);
            for k in 0..PARAMS_PER_JOINT {
                w[(i, k)] = r[k];
            }
            // B of Eq. 5.18, 5.25, 5.32: the distal gravity found so far is subtracted
            let mut bi = s.hydraulic_torque_nm();
            for &d in distal_links(j) {
                bi -= params.joint(d).gravity_term_nm(link_angle(d, &s.joints));
            }
            b[i] = bi;
        }
        let (phi, excited) = solve(&w, &b)?;
        let mut v = [0.0; 6];
        v.copy_from_slice(phi.as_slice());
        *params.joint_mut(j) = JointParams::from_vector(v);
        missing.extend(unidentified_names(j, &excited));
    }
    Ok((params, missing))
}

/// Column block of a joint's Φ in the stacked vector Φ24 = [Φ4; Φ3; Φ2] (Eq. 5.34).
const fn block(j: ArmJoint) -> usize {
    match j {
        ArmJoint::Bucket => 0,
        ArmJoint::Stick => PARAMS_PER_JOINT,
        ArmJoint::Boom => 2 * PARAMS_PER_JOINT,
    }
}

fn concurrent(samples: &[IdentSample]) -> Result<(ForceParams, Vec<String>), ForceError> {
    let rows: Vec<&IdentSample> = samples.iter().filter(|s| s.is_usable()).collect();
    let cols = 3 * PARAMS_PER_JOINT;
    let mut w = DMatrix::zeros(rows.len(), cols);
    let mut b = DVector::zeros(rows.len());
    for (i, s) in rows.iter().enumerate() {
        let r = own_row(s);
        let o = block(s.joint);
        for k in 0..PARAMS_PER_JOINT {
            w[(i, o + k)] = r[k];
        }
        // the distal links' gravity columns (Eq. 5.33)
        for &d in distal_links(s.joint) {
            let g = gravity_columns(d, &s.joints);
            w[(i, block(d))] = g[0];
            w[(i, block(d) + 1)] = g[1];
        }
        b[i] = s.hydraulic_torque_nm();
    }
    let (phi, excited) = solve(&w, &b)?;
    let mut params = ForceParams { description: "concurrent LLS (Eq. 5.33-5.35)".into(), ..ForceParams::default() };
    let mut missing = Vec::new();
    for j in ArmJoint::ALL {
        let o = block(j);
        let mut v = [0.0; 6];
        v.copy_from_slice(&phi.as_slice()[o..o + PARAMS_PER_JOINT]);
        *params.joint_mut(j) = JointParams::from_vector(v);
        missing.extend(unidentified_names(j, &excited[o..o + PARAMS_PER_JOINT]));
    }
    Ok((params, missing))
}

/// The model's hydraulic force of the moving cylinder, F̂_hydr = Ĝ_i / J_i + F̂_f(ẏ) (N).
pub fn predicted_hydraulic_force_n(params: &ForceParams, s: &IdentSample) -> f64 {
    let a = s.joint.actuator();
    let g = params.gravity_torques(&s.joints)[a];
    g / s.actuator_jacobian[a] + params.joint(s.joint).friction().force_n(s.actuator_rates[a])
}

/// Table 5.1: mean of (F_hydr − F̂_hydr)² per DOF `[boom, stick, bucket]` (N²); NaN for a DOF
/// without samples.
pub fn mse_per_dof(params: &ForceParams, samples: &[IdentSample]) -> [f64; 3] {
    let mut sum = [0.0; 3];
    let mut n = [0usize; 3];
    for s in samples.iter().filter(|s| s.is_usable()) {
        let a = s.joint.actuator();
        let e = s.hydraulic_force_n[a] - predicted_hydraulic_force_n(params, s);
        sum[s.joint.index()] += e * e;
        n[s.joint.index()] += 1;
    }
    core::array::from_fn(|i| if n[i] > 0 { sum[i] / n[i] as f64 } else { f64::NAN })
}

/// Σ (J F_hydr − Ĝ − J F̂_f)² over all usable samples (N²·m²).
pub fn torque_sse(params: &ForceParams, samples: &[IdentSample]) -> f64 {
    samples
        .iter()
        .filter(|s| s.is_usable())
        .map(|s| {
            let a = s.joint.actuator();
            let e = s.actuator_jacobian[a] * (s.hydraulic_force_n[a] - predicted_hydraulic_force_n(params, s));
            e * e
        })
        .sum()
}

/// One row of Table 5.2, in the thesis's display units.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ParameterRow {
    /// e.g. `m4 l4 cos γ4`.
    pub name: String,
    /// Field name in the TOML file, `joint.field`.
    pub key: String,
    /// kg·m, kN·s/m or kN·s²/m².
    pub unit: &'static str,
    pub sequential: f64,
    pub concurrent: f64,
    /// The true value when known (simulation), else `None`.
    pub truth: Option<f64>,
}

/// Table 5.2 layout: bucket, stick, boom; gravity then friction; friction in kN.
pub fn parameter_table(
    sequential: &ForceParams,
    concurrent: &ForceParams,
    truth: Option<&ForceParams>,
) -> Vec<ParameterRow> {
    let labels = |j: ArmJoint| -> [String; 6] {
        let (i, cos) = match j {
            ArmJoint::Bucket => (4, "m4 l4 cos γ4".to_string()),
            ArmJoint::Stick => (3, "m3 l3 cos γ3 + m4 a3".to_string()),
            ArmJoint::Boom => (2, "m2 l2 cos γ2 + (m3 + m4) a2".to_string()),
        };
        [cos, format!("m{i} l{i} sin γ{i}"), format!("b{i}v+"), format!("b{i}v-"), format!("b{i}q+"), format!("b{i}q-")]
    };
    let units = ["kg·m", "kg·m", "kN·s/m", "kN·s/m", "kN·s²/m²", "kN·s²/m²"];
    let factor = [1.0, 1.0, 1e-3, 1e-3, 1e-3, 1e-3];
    let mut out = Vec::new();
    for j in ArmJoint::SEQUENTIAL_ORDER {
        let (s, c) = (sequential.joint(j).to_vector(), concurrent.joint(j).to_vector());
        let t = truth.map(|t| t.joint(j).to_vector());
        for (k, name) in labels(j).into_iter().enumerate() {
            out.push(ParameterRow {
                name,
                key: format!("{}.{}", j.name(), PARAM_NAMES[k]),
                unit: units[k],
                sequential: s[k] * factor[k],
                concurrent: c[k] * factor[k],
                truth: t.map(|t| t[k] * factor[k]),
            });
        }
    }
    out
}
