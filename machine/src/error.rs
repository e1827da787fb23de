//! Errors of the machine model: loading/validating a machine file ([`MachineError`]) and
//! inverse kinematics ([`IkError`]). Each names the field or value that was wrong and why.

/// A machine file that cannot be used, or an actuator/joint value outside what the linkage allows.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MachineError {
    /// The TOML could not be parsed into the machine-file schema (missing or unknown field,
    /// wrong type). The message from the parser names the field and the line.
    #[error("machine file: {0}")]
    Parse(String),
    /// The file could not be read.
    #[error("machine file {path}: {message}")]
    Io { path: String, message: String },
    /// A value parsed but is not physical or not consistent with the rest of the machine.
    #[error("machine file: `{field}` {reason}")]
    Invalid { field: String, reason: String },
    /// A value handed to a kinematic map is NaN or infinite.
    #[error("`{field}` is not finite ({value})")]
    NonFinite { field: &'static str, value: f64 },
    /// An actuator value the linkage cannot take (the triangle/four-bar does not close).
    #[error("`{field}` = {value} is outside the range the linkage can assemble in [{min}, {max}]")]
    OutOfRange { field: &'static str, value: f64, min: f64, max: f64 },
}

impl MachineError {
    pub(crate) fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        MachineError::Invalid { field: field.into(), reason: reason.into() }
    }
}

/// Why an inverse-kinematics request has no answer.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum IkError {
    /// A commanded task coordinate is NaN or infinite.
    #[error("task coordinate `{field}` is not finite ({value})")]
    NonFinite { field: &'static str, value: f64 },
    /// The wrist P03 is outside the annulus the boom and stick can reach (unconstrained IK only:
    /// the constrained IK maps such points to the edge of the workspace).
    #[error("wrist distance from the boom pin d = {d_m} m is outside the reachable [{min_m}, {max_m}] m")]
    Unreachable { d_m: f64, min_m: f64, max_m: f64 },
}
