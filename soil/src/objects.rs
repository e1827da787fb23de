//! Buried objects (thesis §6.2, §7.3.4): planes of limited extent, modelled as rigid slabs in
//! the swing plane, touching the bucket at its tip and its heel with the measured backhoe
//! stiffness of 120 000 N/m lumped into the object.
//!
//! Contact law (ours; the thesis gives only the stiffness): when a contact point enters a slab
//! the face it came through is latched, and while the point is behind that face (within its
//! extent) the force is along the face's outward normal, `F = max(0, k δ + c δ δ̇)` (Hunt–Crossley:
//! δ penetration, δ̇ its rate). The spring part is conservative for a latched face and the
//! damping part only dissipates, so an object never does net work on the bucket; latching stops
//! the normal from flipping inside the slab (no pop-through, no energy from switching faces),
//! and a latched face keeps pushing however deep the point goes, so the bucket cannot pass
//! through. Objects are static: the soil over them is dug, they are not (the profile floor).
//!
//! Contact episodes (one per hit, ended after `episode_gap_s` without contact) keep the peak
//! force, the numbers of the study metrics (SPEC §7.1: hits per trench, force peaks on objects,
//! time of first nick and of the hardest hit).

use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::config::BuriedPlaneConfig;

/// A buried plane in task-space coordinates (r, z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BuriedPlane {
    /// Centre of the top face (r, z) (m).
    pub top_centre_m: [f64; 2],
    /// Unit vector along the plane (rising with r for a positive angle).
    pub along: [f64; 2],
    /// Unit outward normal of the top face (upward).
    pub normal: [f64; 2],
    /// Half the extent along the plane (m).
    pub half_length_m: f64,
    /// Thickness below the top face (m).
    pub thickness_m: f64,
}

/// Faces of a slab.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Face {
    Top,
    Bottom,
    EndPlus,
    EndMinus,
}

const FACES: [Face; 4] = [Face::Top, Face::Bottom, Face::EndPlus, Face::EndMinus];

impl BuriedPlane {
    /// The plane of `cfg`, with `surface_z_m` the initial surface height at `cfg.r_m`.
    pub fn from_config(cfg: &BuriedPlaneConfig, surface_z_m: f64) -> Self {
        let (s, c) = cfg.angle_rad.sin_cos();
        Self {
            top_centre_m: [cfg.r_m, surface_z_m - cfg.depth_m],
            along: [c, s],
            normal: [-s, c],
            half_length_m: 0.5 * cfg.length_m,
            thickness_m: cfg.thickness_m,
        }
    }

    /// Coordinates of `p` along the plane and along its normal, from the top-face centre.
    fn local(&self, p: [f64; 2]) -> (f64, f64) {
        let d = [p[0] - self.top_centre_m[0], p[1] - self.top_centre_m[1]];
        (d[0] * self.along[0] + d[1] * self.along[1], d[0] * self.normal[0] + d[1] * self.normal[1])
    }

    /// Penetration behind `face` for local coordinates (a, b) (positive: behind it).
    fn penetration(&self, face: Face, a: f64, b: f64) -> f64 {
        match face {
            Face::Top => -b,
            Face::Bottom => b + self.thickness_m,
            Face::EndPlus => self.half_length_m - a,
            Face::EndMinus => a + self.half_length_m,
        }
    }

    /// The point (a, b) is within the lateral extent of `face`.
    fn within_face(&self, face: Face, a: f64, b: f64) -> bool {
        match face {
            Face::Top | Face::Bottom => a.abs() <= self.half_length_m,
            Face::EndPlus | Face::EndMinus => b <= 0.0 && b >= -self.thickness_m,
        }
    }

    fn outward(&self, face: Face) -> [f64; 2] {
        match face {
            Face::Top => self.normal,
            Face::Bottom => [-self.normal[0], -self.normal[1]],
            Face::EndPlus => self.along,
            Face::EndMinus => [-self.along[0], -self.along[1]],
        }
    }

    /// The slab's four corners (r, z).
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let c = self.top_centre_m;
        let (l, t) = (self.half_length_m, self.thickness_m);
        let at = |a: f64, b: f64| {
            [c[0] + a * self.along[0] + b * self.normal[0], c[1] + a * self.along[1] + b * self.normal[1]]
        };
        [at(-l, 0.0), at(l, 0.0), at(l, -t), at(-l, -t)]
    }

    /// The point `p` is inside the slab.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let (a, b) = self.local(p);
        a.abs() < self.half_length_m && b < 0.0 && b > -self.thickness_m
    }

    /// Highest z of the slab over the strip `r_lo ≤ r ≤ r_hi`, if it overlaps the strip.
    pub fn top_over(&self, r_lo: f64, r_hi: f64) -> Option<f64> {
        let k = self.corners();
        let mut best: Option<f64> = None;
        let mut take = |z: f64| best = Some(best.map_or(z, |b: f64| b.max(z)));
        for p in &k {
            if p[0] >= r_lo && p[0] <= r_hi {
                take(p[1]);
            }
        }
        for e in 0..4 {
            let (p, q) = (k[e], k[(e + 1) % 4]);
            for r in [r_lo, r_hi] {
                let (lo, hi) = if p[0] <= q[0] { (p, q) } else { (q, p) };
                if r >= lo[0] && r <= hi[0] && hi[0] > lo[0] {
                    take(lo[1] + (hi[1] - lo[1]) * (r - lo[0]) / (hi[0] - lo[0]));
                }
            }
        }
        best
    }
}

/// Width of the band around an object in which a point's history is kept (m).
const NEAR_BAND_M: f64 = 0.05;

/// Latched contact of one point with one object.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Latch {
    face: Option<Face>,
    prev_local: Option<(f64, f64)>,
}

impl Latch {
    /// Contact force on a point at `p` moving with `v` (N, in r, z). Updates the latch.
    pub(crate) fn step(&mut self, plane: &BuriedPlane, p: [f64; 2], v: [f64; 2], k: f64, c: f64) -> Option<[f64; 2]> {
        if self.face.is_none() {
            // Far from an object it is not touching: nothing to do (history restarts in the
            // band around it, which no point crosses in one step).
            let d = [p[0] - plane.top_centre_m[0], p[1] - plane.top_centre_m[1]];
            let reach = plane.half_length_m + plane.thickness_m + NEAR_BAND_M;
            if d[0] * d[0] + d[1] * d[1] > reach * reach {
                self.prev_local = None;
                return None;
            }
        }
        let (a, b) = plane.local(p);
        let prev = self.prev_local.replace((a, b));
        if let Some(face) = self.face
            && !(plane.penetration(face, a, b) > 0.0 && plane.within_face(face, a, b))
        {
            self.face = None;
        }
        if self.face.is_none() && plane.contains(p) {
            // The face the point came through: among those it was outside of before, the one
            // it is least behind now; without history, the least penetrated face.
            let mut best: Option<(Face, f64)> = None;
            for &f in &FACES {
                let was_outside = prev.is_none_or(|(pa, pb)| plane.penetration(f, pa, pb) <= 0.0);
                let d = plane.penetration(f, a, b);
                if was_outside && best.is_none_or(|(_, bd)| d < bd) {
                    best = Some((f, d));
                }
            }
            if best.is_none() {
                // Previous point already inside without a latch (e.g. first step after reset).
                for &f in &FACES {
                    let d = plane.penetration(f, a, b);
                    if best.is_none_or(|(_, bd)| d < bd) {
                        best = Some((f, d));
                    }
                }
            }
            self.face = best.map(|(f, _)| f);
        }
        let face = self.face?;
        let n = plane.outward(face);
        let delta = plane.penetration(face, a, b);
        let delta_dot = -(v[0] * n[0] + v[1] * n[1]);
        let mag = (k * delta + c * delta * delta_dot).max(0.0);
        Some([mag * n[0], mag * n[1]])
    }

    pub(crate) fn clear(&mut self) {
        *self = Self::default();
    }
}

/// One finished contact episode with a buried object.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ContactEpisode {
    /// Index of the object in the config.
    pub object: usize,
    /// Soil time of the first contact of the episode (s).
    pub start_s: f64,
    /// Soil time of the last contact of the episode (s).
    pub end_s: f64,
    /// Largest contact force magnitude during the episode (N).
    pub peak_force_n: f64,
    /// Soil time of that peak (s).
    pub peak_time_s: f64,
}

/// Running contact statistics of one object since the last reset.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectContactStats {
    /// Contact episodes begun ("hits").
    pub episodes: u32,
    /// Touching the bucket now.
    pub in_contact: bool,
    /// Time of the first contact (s), if any ("first nick").
    pub first_contact_s: Option<f64>,
    /// Largest contact force so far (N) and when (s) ("hardest hit").
    pub max_peak_n: f64,
    /// Time of `max_peak_n` (s).
    pub max_peak_time_s: f64,
    /// Episode in progress (not yet ended by the gap), if any.
    pub current: Option<ContactEpisode>,
}

/// Fixed-capacity log of finished episodes (oldest first, oldest dropped when full).
#[derive(Debug, Clone)]
pub(crate) struct EpisodeLog {
    buf: [ContactEpisode; EPISODE_LOG_LEN],
    head: usize,
    len: usize,
    dropped: u64,
}

/// How many finished episodes the log keeps.
pub const EPISODE_LOG_LEN: usize = 256;

impl EpisodeLog {
    pub(crate) fn new() -> Self {
        Self { buf: [ContactEpisode::default(); EPISODE_LOG_LEN], head: 0, len: 0, dropped: 0 }
    }

    pub(crate) fn push(&mut self, e: ContactEpisode) {
        let idx = (self.head + self.len) % EPISODE_LOG_LEN;
        self.buf[idx] = e;
        if self.len < EPISODE_LOG_LEN {
            self.len += 1;
        } else {
            self.head = (self.head + 1) % EPISODE_LOG_LEN;
            self.dropped += 1;
        }
    }

    pub(crate) fn iter(&self) -> impl Iterator<Item = &ContactEpisode> + '_ {
        (0..self.len).map(move |k| &self.buf[(self.head + k) % EPISODE_LOG_LEN])
    }

    pub(crate) fn dropped(&self) -> u64 {
        self.dropped
    }

    pub(crate) fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
        self.dropped = 0;
    }
}

impl ObjectContactStats {
    /// Account for one step: `force_n` is the contact force magnitude (0 without contact).
    /// Returns a finished episode when the gap has passed.
    pub(crate) fn update(
        &mut self,
        index: usize,
        touching: bool,
        force_n: f64,
        now_s: f64,
        gap_s: f64,
    ) -> Option<ContactEpisode> {
        self.in_contact = touching;
        let mut finished = None;
        if touching {
            match &mut self.current {
                Some(ep) => {
                    ep.end_s = now_s;
                    if force_n > ep.peak_force_n {
                        ep.peak_force_n = force_n;
                        ep.peak_time_s = now_s;
                    }
                }
                None => {
                    self.episodes += 1;
                    self.first_contact_s.get_or_insert(now_s);
                    self.current = Some(ContactEpisode {
                        object: index,
                        start_s: now_s,
                        end_s: now_s,
                        peak_force_n: force_n,
                        peak_time_s: now_s,
                    });
                }
            }
            if force_n > self.max_peak_n {
                self.max_peak_n = force_n;
                self.max_peak_time_s = now_s;
            }
        } else if let Some(ep) = self.current
            && now_s - ep.end_s >= gap_s
        {
            finished = Some(ep);
            self.current = None;
        }
        finished
    }
}

/// Where random planes may go (for the study's "three buried planes at random places").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlacementRegion {
    /// Radius range of the top-face centre (m).
    pub r_m: [f64; 2],
    /// Depth range below the surface (m).
    pub depth_m: [f64; 2],
    /// Inclination range (rad).
    pub angle_rad: [f64; 2],
    /// Extent range (m).
    pub length_m: [f64; 2],
    /// Thickness of every plane (m).
    pub thickness_m: f64,
}

impl Default for PlacementRegion {
    fn default() -> Self {
        Self { r_m: [1.5, 2.6], depth_m: [0.25, 0.7], angle_rad: [-0.6, 0.6], length_m: [0.3, 0.8], thickness_m: 0.1 }
    }
}

/// `count` planes drawn uniformly from `region`, reproducibly from `seed`
/// (`Pcg64Mcg::seed_from_u64`, the project's generator).
pub fn random_planes(seed: u64, count: usize, region: &PlacementRegion) -> Vec<BuriedPlaneConfig> {
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    let mut draw = |r: [f64; 2]| if r[1] > r[0] { rng.random_range(r[0]..r[1]) } else { r[0] };
    (0..count)
        .map(|_| BuriedPlaneConfig {
            r_m: draw(region.r_m),
            depth_m: draw(region.depth_m),
            angle_rad: draw(region.angle_rad),
            length_m: draw(region.length_m),
            thickness_m: region.thickness_m,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn top_over_a_strip_for_flat_tilted_and_vertical_planes() {
        let flat = BuriedPlane::from_config(
            &BuriedPlaneConfig { r_m: 2.0, depth_m: 0.4, angle_rad: 0.0, length_m: 0.6, thickness_m: 0.1 },
            -0.356,
        );
        assert!((flat.top_over(1.9, 1.91).unwrap() + 0.756).abs() < 1e-12);
        assert_eq!(flat.top_over(2.31, 2.4), None);
        let tilted = BuriedPlane::from_config(
            &BuriedPlaneConfig { r_m: 2.0, depth_m: 0.4, angle_rad: 0.3, length_m: 0.6, thickness_m: 0.1 },
            -0.356,
        );
        // Over a strip on the rising side the top is the strip's outer edge.
        let z = tilted.top_over(2.1, 2.11).unwrap();
        assert!((z - (-0.756 + 0.11 * 0.3f64.tan())).abs() < 1e-9);
        let vertical = BuriedPlane::from_config(
            &BuriedPlaneConfig {
                r_m: 2.0,
                depth_m: 0.4,
                angle_rad: std::f64::consts::FRAC_PI_2,
                length_m: 0.6,
                thickness_m: 0.02,
            },
            -0.356,
        );
        // A thin vertical slab still blocks the strip it stands in (its top end is highest).
        let z = vertical.top_over(2.005, 2.015).unwrap();
        assert!((z - (-0.756 + 0.3)).abs() < 1e-9, "{z}");
        assert!(vertical.top_over(2.03, 2.04).is_none());
    }

    #[test]
    fn entering_through_the_end_latches_the_end_face() {
        let plane = BuriedPlane::from_config(
            &BuriedPlaneConfig { r_m: 2.0, depth_m: 0.4, angle_rad: 0.0, length_m: 0.6, thickness_m: 0.1 },
            -0.356,
        );
        let mut latch = Latch::default();
        let z = -0.756 - 0.05; // mid-thickness
        assert!(latch.step(&plane, [2.31, z], [-0.1, 0.0], 1e5, 0.0).is_none());
        let f = latch.step(&plane, [2.29, z], [-0.1, 0.0], 1e5, 0.0).unwrap();
        assert!((f[0] - 1e5 * 0.01).abs() < 1e-6 && f[1].abs() < 1e-9, "{f:?}");
        // Deeper along r than to the top face, it still pushes out through the end.
        let f = latch.step(&plane, [2.2, z], [-0.1, 0.0], 1e5, 0.0).unwrap();
        assert!((f[0] - 1e5 * 0.1).abs() < 1e-6 && f[1].abs() < 1e-9, "{f:?}");
    }
}
