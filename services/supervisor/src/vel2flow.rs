//! vel2flow (Fig. 4.30): cylinder velocity → the flow the pump must deliver to the valve
//! section, chosen by direction.
//!
//! - Boom, stick, bucket (one cylinder each): extending fills the cap side, Q = A_c · v;
//!   retracting fills the rod side, Q = A_r · v (signed: + extends).
//! - Swing (two cylinders on one section, SPEC §2): θ1 is measured and controlled, and the
//!   Jacobian of *both* cylinder lengths, ∂y1a/∂θ1 and ∂y1b/∂θ1, turns the joint rate ω into
//!   cylinder speeds ẏ = (∂y/∂θ1)·ω. Each cylinder draws pump flow into its growing chamber
//!   (A_c ẏ when it extends, A_r |ẏ| when it retracts); the section flow is the sum, signed
//!   with ω (+ feeds the port that turns θ1 positive, work port A). Near a singular alignment
//!   one derivative passes through zero and that cylinder's share goes to zero smoothly.

/// Cap and rod annulus areas of one cylinder (m²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CylinderAreas {
    pub cap_m2: f64,
    pub rod_m2: f64,
}

impl CylinderAreas {
    /// Pump-fed flow for cylinder speed `v` (m/s): signed, + extends.
    #[inline]
    pub fn flow_for_velocity(&self, v: f64) -> f64 {
        if v >= 0.0 { self.cap_m2 * v } else { self.rod_m2 * v }
    }

    /// Inverse of [`Self::flow_for_velocity`].
    #[inline]
    pub fn velocity_for_flow(&self, q: f64) -> f64 {
        if q >= 0.0 { q / self.cap_m2 } else { q / self.rod_m2 }
    }

    /// Unsigned pump-fed flow of one cylinder moving at `v`.
    #[inline]
    fn pump_flow(&self, v: f64) -> f64 {
        if v >= 0.0 { self.cap_m2 * v } else { -self.rod_m2 * v }
    }
}

/// How one valve section's flow relates to its actuator's rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Vel2Flow {
    /// One cylinder, rate in m/s.
    Cylinder(CylinderAreas),
    /// Twin swing cylinders `[a, b]`, rate in rad/s; needs the swing Jacobian per cycle.
    Swing([CylinderAreas; 2]),
}

impl Vel2Flow {
    /// Signed section flow for actuator rate `rate`. `dy_dtheta` = (∂y1a/∂θ1, ∂y1b/∂θ1) (m/rad) is
    /// used by the swing only.
    #[inline]
    pub fn flow(&self, rate: f64, dy_dtheta: (f64, f64)) -> f64 {
        match self {
            Vel2Flow::Cylinder(a) => a.flow_for_velocity(rate),
            Vel2Flow::Swing([a, b]) => {
                let q = a.pump_flow(dy_dtheta.0 * rate) + b.pump_flow(dy_dtheta.1 * rate);
                if rate >= 0.0 { q } else { -q }
            }
        }
    }

    /// Section flow per unit rate in the direction of `rate`'s sign (m³ per m or per rad):
    /// the factor that turns a rated flow into a rated speed.
    pub fn gain(&self, positive: bool, dy_dtheta: (f64, f64)) -> f64 {
        let r = if positive { 1.0 } else { -1.0 };
        self.flow(r, dy_dtheta).abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // 3.0 in bore × 1.5 in rod (SPEC §1.2 estimate).
    fn boom() -> CylinderAreas {
        let d = 0.0762_f64;
        let r = 0.0381_f64;
        let cap = std::f64::consts::PI * d * d / 4.0;
        CylinderAreas { cap_m2: cap, rod_m2: cap - std::f64::consts::PI * r * r / 4.0 }
    }

    #[test]
    fn direction_chooses_the_area() {
        let a = boom();
        let v2f = Vel2Flow::Cylinder(a);
        assert!((v2f.flow(0.05, (0.0, 0.0)) - a.cap_m2 * 0.05).abs() < 1e-15);
        assert!((v2f.flow(-0.05, (0.0, 0.0)) + a.rod_m2 * 0.05).abs() < 1e-15);
        assert_eq!(v2f.flow(0.0, (0.0, 0.0)), 0.0);
        // Same speed, less flow retracting (rod annulus).
        assert!(v2f.flow(-0.05, (0.0, 0.0)).abs() < v2f.flow(0.05, (0.0, 0.0)));
        assert!((a.velocity_for_flow(a.flow_for_velocity(-0.03)) + 0.03).abs() < 1e-15);
    }

    #[test]
    fn swing_sums_both_cylinders_growing_chambers() {
        let a = CylinderAreas { cap_m2: 3.2e-3, rod_m2: 2.4e-3 };
        let v2f = Vel2Flow::Swing([a, a]);
        let j = (0.12, -0.10);
        // ω > 0: cylinder a extends (cap fed), b retracts (rod fed).
        let q = v2f.flow(0.5, j);
        assert!((q - (a.cap_m2 * 0.06 + a.rod_m2 * 0.05)).abs() < 1e-15);
        // ω < 0: a retracts (rod), b extends (cap).
        let q = v2f.flow(-0.5, j);
        assert!((q + (a.rod_m2 * 0.06 + a.cap_m2 * 0.05)).abs() < 1e-15);
        // At an alignment of cylinder b (∂y1b/∂θ1 = 0) only a contributes.
        assert!((v2f.flow(0.5, (0.12, 0.0)) - a.cap_m2 * 0.06).abs() < 1e-15);
        assert!((v2f.gain(true, j) - (a.cap_m2 * 0.12 + a.rod_m2 * 0.10)).abs() < 1e-15);
    }
}
