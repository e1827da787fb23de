//! The trench profile: the ground surface along the dig direction r as 256 bins (the thesis
//! stored the final trench as 256 × u8 depth, Appendix D), cut by the bucket tip and refilled
//! by spilled soil.
//!
//! The surface is a height field: bin i covers `[r_start + i·Δr, r_start + (i+1)·Δr)` and holds
//! one height. The tip cuts every bin it crosses down to its path (never below a buried
//! object's top — the floor), and the swept volume (height × Δr × bucket width) is what goes
//! into the bucket, so removed = bucket + pile holds to rounding at all times.

use crate::PROFILE_BINS;

/// The 256-bin surface with its initial shape, the floor set by buried objects, and the
/// reference surface of the current cutting pass.
#[derive(Debug, Clone)]
pub struct TrenchProfile {
    r_start_m: f64,
    bin_m: f64,
    width_m: f64,
    initial: [f64; PROFILE_BINS],
    surface: [f64; PROFILE_BINS],
    floor: [f64; PROFILE_BINS],
    pass_ref: [f64; PROFILE_BINS],
}

impl TrenchProfile {
    /// A profile from `r_start_m` to `r_end_m` with the given initial heights; `width_m` is the
    /// bucket width (the width of the cut).
    pub(crate) fn new(r_start_m: f64, r_end_m: f64, width_m: f64, initial: [f64; PROFILE_BINS]) -> Self {
        Self {
            r_start_m,
            bin_m: (r_end_m - r_start_m) / PROFILE_BINS as f64,
            width_m,
            initial,
            surface: initial,
            floor: [f64::NEG_INFINITY; PROFILE_BINS],
            pass_ref: initial,
        }
    }

    /// Raise the floor of bin `i` to `z` (soil below a buried object cannot be removed).
    pub(crate) fn raise_floor(&mut self, i: usize, z: f64) {
        if z > self.floor[i] {
            self.floor[i] = z;
        }
    }

    /// Back to the initial surface.
    pub(crate) fn reset(&mut self) {
        self.surface = self.initial;
        self.pass_ref = self.initial;
    }

    /// Start a cutting pass: the surface now is what the tip cuts against until it leaves.
    pub(crate) fn begin_pass(&mut self) {
        self.pass_ref = self.surface;
    }

    /// Bin width Δr (m).
    pub fn bin_m(&self) -> f64 {
        self.bin_m
    }

    /// First radius covered (m).
    pub fn r_start_m(&self) -> f64 {
        self.r_start_m
    }

    /// Last radius covered (m).
    pub fn r_end_m(&self) -> f64 {
        self.r_start_m + self.bin_m * PROFILE_BINS as f64
    }

    /// Centre radius of bin `i` (m).
    pub fn bin_centre_m(&self, i: usize) -> f64 {
        self.r_start_m + (i as f64 + 0.5) * self.bin_m
    }

    /// The bin containing `r`, if inside the profile.
    pub fn bin_of(&self, r_m: f64) -> Option<usize> {
        let x = (r_m - self.r_start_m) / self.bin_m;
        if x >= 0.0 && x < PROFILE_BINS as f64 { Some(x as usize) } else { None }
    }

    /// Current surface heights (m).
    pub fn surface(&self) -> &[f64; PROFILE_BINS] {
        &self.surface
    }

    /// Initial surface heights (m).
    pub fn initial(&self) -> &[f64; PROFILE_BINS] {
        &self.initial
    }

    /// Floor heights (m): the top of a buried object over that bin, −∞ where there is none.
    pub fn floor(&self) -> &[f64; PROFILE_BINS] {
        &self.floor
    }

    fn interp(h: &[f64; PROFILE_BINS], r_start: f64, bin: f64, r_m: f64) -> f64 {
        let x = (r_m - r_start) / bin - 0.5;
        if x <= 0.0 {
            return h[0];
        }
        let last = (PROFILE_BINS - 1) as f64;
        if x >= last {
            return h[PROFILE_BINS - 1];
        }
        let i = x as usize;
        let f = x - i as f64;
        h[i] + f * (h[i + 1] - h[i])
    }

    /// Current surface height at `r` (m), linear between bin centres, flat beyond the ends.
    pub fn surface_at(&self, r_m: f64) -> f64 {
        Self::interp(&self.surface, self.r_start_m, self.bin_m, r_m)
    }

    /// Surface of the current cutting pass at `r` (m).
    pub(crate) fn pass_surface_at(&self, r_m: f64) -> f64 {
        Self::interp(&self.pass_ref, self.r_start_m, self.bin_m, r_m)
    }

    /// Cut the surface along the tip path from `(r0, z0)` to `(r1, z1)`: every bin whose centre
    /// the path crosses, and the bin holding the end point, is lowered to the path height there
    /// (not below its floor), taking at most `room_m3` of soil. Returns the volume removed (m³).
    pub(crate) fn cut(&mut self, r0: f64, z0: f64, r1: f64, z1: f64, room_m3: f64) -> f64 {
        let mut room = room_m3.max(0.0);
        let mut removed = 0.0;
        let area = self.bin_m * self.width_m;
        let cut_bin = |surface: &mut f64, floor: f64, z_cut: f64, room: &mut f64| -> f64 {
            let target = z_cut.max(floor);
            if *surface <= target || *room <= 0.0 {
                return 0.0;
            }
            let mut dh = *surface - target;
            let mut dv = dh * area;
            if dv > *room {
                dv = *room;
                dh = dv / area;
            }
            *surface -= dh;
            *room -= dv;
            dv
        };
        let end_bin = self.bin_of(r1);
        // Bins whose centres lie strictly between the two ends of the path.
        let (lo, hi) = if r0 <= r1 { (r0, r1) } else { (r1, r0) };
        let first = ((lo - self.r_start_m) / self.bin_m - 0.5).ceil().max(0.0);
        let last = ((hi - self.r_start_m) / self.bin_m - 0.5).floor().min((PROFILE_BINS - 1) as f64);
        if first <= last && hi > lo {
            for i in first as usize..=last as usize {
                if Some(i) == end_bin {
                    continue;
                }
                let rc = self.bin_centre_m(i);
                let z = z0 + (z1 - z0) * (rc - r0) / (r1 - r0);
                removed += cut_bin(&mut self.surface[i], self.floor[i], z, &mut room);
            }
        }
        if let Some(i) = end_bin {
            removed += cut_bin(&mut self.surface[i], self.floor[i], z1, &mut room);
        }
        removed
    }

    /// Spread `volume_m3` of soil evenly over the bins within ± `half_width_m` of `r_m` (at
    /// least the bin holding `r_m`). Returns false (and changes nothing) when `r_m` is outside
    /// the profile.
    pub(crate) fn spill(&mut self, r_m: f64, half_width_m: f64, volume_m3: f64) -> bool {
        let Some(centre) = self.bin_of(r_m) else { return false };
        let lo = self.bin_of(r_m - half_width_m).unwrap_or(0).min(centre);
        let hi = self.bin_of(r_m + half_width_m).unwrap_or(PROFILE_BINS - 1).max(centre);
        let n = (hi - lo + 1) as f64;
        let dh = volume_m3 / (n * self.bin_m * self.width_m);
        for h in &mut self.surface[lo..=hi] {
            *h += dh;
        }
        true
    }

    /// Volume dug out of the profile so far (m³): Σ (initial − surface)·Δr·w (spilled soil
    /// counts negative).
    pub fn removed_m3(&self) -> f64 {
        let dug: f64 = self.initial.iter().zip(self.surface.iter()).map(|(a, b)| a - b).sum();
        dug * self.bin_m * self.width_m
    }

    /// Dug depth below the initial surface per bin, quantised to u8 with 255 = `full_scale_m`
    /// (the thesis's 256 × u8 trench shape, Appendix D). Soil above the initial surface reads 0.
    pub fn depth_u8(&self, full_scale_m: f64) -> [u8; PROFILE_BINS] {
        let mut out = [0u8; PROFILE_BINS];
        for (o, (a, b)) in out.iter_mut().zip(self.initial.iter().zip(self.surface.iter())) {
            let q = ((a - b) / full_scale_m * 255.0).round();
            *o = q.clamp(0.0, 255.0) as u8;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat() -> TrenchProfile {
        // 256 bins of 1 cm from r = 1 m, 0.5 m wide cut.
        TrenchProfile::new(1.0, 3.56, 0.5, [0.0; PROFILE_BINS])
    }

    #[test]
    fn a_long_step_cuts_every_bin_it_crosses_along_its_path() {
        let mut p = flat();
        // One step from r = 1.1 (z = −0.1) to r = 1.2 (z = −0.2): ten bins, a sloped cut.
        let v = p.cut(1.1, -0.1, 1.2, -0.2, 1.0);
        for i in 10..20 {
            let rc = p.bin_centre_m(i);
            let z = if i == 19 { -0.2 } else { -0.1 - (rc - 1.1) };
            assert!((p.surface()[i] - z).abs() < 1e-12, "bin {i}: {} vs {z}", p.surface()[i]);
        }
        assert_eq!(p.surface()[9], 0.0);
        assert_eq!(p.surface()[20], 0.0);
        assert!((v - p.removed_m3()).abs() < 1e-15);
    }

    #[test]
    fn the_cut_stops_at_the_room_left_and_at_the_floor() {
        let mut p = flat();
        p.raise_floor(50, -0.05);
        let v = p.cut(1.505, -0.3, 1.505, -0.3, 1.0);
        assert!((p.surface()[50] + 0.05).abs() < 1e-15, "floor holds");
        assert!((v - 0.05 * 0.01 * 0.5).abs() < 1e-15);
        let room = 0.1 * 0.01 * 0.5 * 0.25;
        let v = p.cut(1.515, -0.1, 1.515, -0.1, room);
        assert_eq!(v, room);
        assert!((p.surface()[51] + 0.025).abs() < 1e-12);
        // Never raises the surface, however high the floor.
        p.raise_floor(60, 0.3);
        p.cut(1.605, -0.2, 1.605, -0.2, 1.0);
        assert_eq!(p.surface()[60], 0.0);
    }

    #[test]
    fn spill_spreads_and_refuses_outside() {
        let mut p = flat();
        assert!(!p.spill(0.5, 0.1, 0.01));
        assert!(p.spill(2.0, 0.05, 0.01));
        assert!((p.removed_m3() + 0.01).abs() < 1e-15);
        assert_eq!(p.bin_of(0.999), None);
        assert_eq!(p.bin_of(1.0), Some(0));
        assert_eq!(p.bin_of(3.56), None);
    }
}
