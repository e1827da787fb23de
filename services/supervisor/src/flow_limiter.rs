//! Flow limiter (§4.3.3, Fig. 4.15–4.20): the electro-proportional relief valve regulates only
//! while enough oil bypasses it (Fig. 4.13–4.14: above ≈ 10 L/min), so the flow sent to the
//! valves is capped at Q_pump − Q_min by one gain γ ∈ [0, 1] shared by every cylinder:
//!
//! γ = min(1, max(0, Q_pump − Q_min) / Σ_i |Q_req,i|),   Q_cmd,i = γ · Q_req,i.
//!
//! Sharing γ scales the whole cylinder-space velocity vector, so the task-space velocity
//! J·(γ v) = γ·(J v) keeps its direction while its speed drops ("better to proportionally scale
//! back all the commands", §4.3.3).
//!
//! **Which flows count.** Every Q_req,i is the flow *from the pump* into the growing chamber
//! (vel2flow by direction: cap area extending, rod annulus retracting). That includes
//! gravity-assisted lowering of the boom: on a PVG-32 section with a standard spool the growing
//! chamber is always metered from the supply gallery (there is no regeneration path from the
//! shrinking chamber), and the thesis's Fig. 4.15 shows exactly this case — the boom lowering
//! "bleeding off the flow/pressure" — as the one the limiter exists for. A section whose spool
//! did regenerate would report only its net pump draw here; none of HEnRE's does.

/// γ from the requested flows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlowLimiter {
    q_min_m3s: f64,
}

impl FlowLimiter {
    /// `q_min_m3s`: the bypass flow to keep through the relief valve (≥ 0, finite).
    pub fn new(q_min_m3s: f64) -> Option<Self> {
        (q_min_m3s.is_finite() && q_min_m3s >= 0.0).then_some(Self { q_min_m3s })
    }

    pub fn q_min_m3s(&self) -> f64 {
        self.q_min_m3s
    }

    /// γ ∈ [0, 1] for the pump-fed flow requests `q_req` (signed; magnitudes count) and the
    /// current pump flow. Non-finite inputs give γ = 0 (no flow), never NaN.
    #[inline]
    pub fn gamma(&self, q_req: &[f64; 4], pump_flow_m3s: f64) -> f64 {
        let total = q_req[0].abs() + q_req[1].abs() + q_req[2].abs() + q_req[3].abs();
        let available = (pump_flow_m3s - self.q_min_m3s).max(0.0);
        if !(total.is_finite() && available.is_finite()) {
            return 0.0;
        }
        if total <= available { 1.0 } else { (available / total).clamp(0.0, 1.0) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const LPM: f64 = 1e-3 / 60.0;

    #[test]
    fn no_limiting_with_enough_pump_flow() {
        let l = FlowLimiter::new(10.0 * LPM).unwrap();
        assert_eq!(l.gamma(&[0.0, 5.0 * LPM, -5.0 * LPM, 0.0], 35.0 * LPM), 1.0);
        assert_eq!(l.gamma(&[0.0; 4], 15.0 * LPM), 1.0);
    }

    #[test]
    fn low_pump_flow_scales_to_keep_q_min() {
        let l = FlowLimiter::new(10.0 * LPM).unwrap();
        let q = [0.0, 12.0 * LPM, -6.0 * LPM, 2.0 * LPM];
        let g = l.gamma(&q, 15.0 * LPM);
        assert!((g - 5.0 / 20.0).abs() < 1e-12);
        // Below Q_min nothing may go to the valves.
        assert_eq!(l.gamma(&q, 8.0 * LPM), 0.0);
        assert_eq!(l.gamma(&q, f64::NAN), 0.0);
        assert_eq!(l.gamma(&[f64::INFINITY, 0.0, 0.0, 0.0], 30.0 * LPM), 0.0);
    }

    proptest! {
        /// Bypass stays ≥ Q_min whenever the pump can deliver it, and the commanded flows keep
        /// the requested direction (every ratio Q_cmd,i/Q_req,i is the same γ).
        #[test]
        fn keeps_bypass_and_direction(
            q in proptest::array::uniform4(-40.0f64..40.0),
            pump in 0.0f64..40.0,
        ) {
            let q: [f64; 4] = q.map(|v| v * LPM);
            let pump = pump * LPM;
            let l = FlowLimiter::new(10.0 * LPM).unwrap();
            let g = l.gamma(&q, pump);
            prop_assert!((0.0..=1.0).contains(&g));
            let sent: f64 = q.iter().map(|v| (g * v).abs()).sum();
            if pump >= 10.0 * LPM {
                prop_assert!(pump - sent >= 10.0 * LPM - 1e-12);
            } else {
                prop_assert_eq!(sent, 0.0);
            }
            // Direction: the commanded vector is γ times the requested one.
            let cmd: Vec<f64> = q.iter().map(|v| g * v).collect();
            let dot: f64 = cmd.iter().zip(&q).map(|(a, b)| a * b).sum();
            let n1: f64 = cmd.iter().map(|a| a * a).sum::<f64>().sqrt();
            let n2: f64 = q.iter().map(|a| a * a).sum::<f64>().sqrt();
            if n1 > 0.0 { prop_assert!((dot / (n1 * n2) - 1.0).abs() < 1e-12); }
        }
    }
}
