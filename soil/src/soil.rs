//! [`Soil`]: the DiMaio model, the trench profile, the bucket fill, the pile and the buried
//! objects stepped together once per plant step.

use henre_machine::{BucketGeometry, Machine};

use crate::PROFILE_BINS;
use crate::config::{SoilConfig, SoilError};
use crate::dimaio::{self, CutState, StiffnessCentre, wrap_pi};
use crate::objects::{BuriedPlane, ContactEpisode, EpisodeLog, Latch, ObjectContactStats};
use crate::profile::TrenchProfile;
use crate::types::{SoilWrench, TipKinematics, Wrench};

/// Longest step accepted (s); a longer one is treated as invalid input.
pub const MAX_STEP_S: f64 = 0.1;

/// The soil, the trench and the buried objects of one virtual work site.
///
/// Built once (allocates), then [`Soil::step`] runs with no allocation and never panics.
#[derive(Debug, Clone)]
pub struct Soil {
    cfg: SoilConfig,
    bucket: BucketGeometry,
    profile: TrenchProfile,
    planes: Vec<BuriedPlane>,
    latches: Vec<[Latch; 2]>,
    stats: Vec<ObjectContactStats>,
    log: EpisodeLog,
    centre: Option<StiffnessCentre>,
    v_load_m3: f64,
    v_pile_m3: f64,
    prev_rz: Option<[f64; 2]>,
    time_s: f64,
    faults: u64,
    shears: u64,
    last: SoilWrench,
    cos_open: f64,
}

impl Soil {
    /// Validate `cfg` and build the soil at its initial surface, for the bucket of `machine`
    /// (the machine file's `[bucket]`: width, capacity, heel; checked again against its a4).
    pub fn new(cfg: &SoilConfig, machine: &Machine) -> Result<Self, SoilError> {
        cfg.validate()?;
        let bucket = machine.bucket;
        bucket.validate(machine.dh.a4_m).map_err(SoilError::Bucket)?;
        let g = &cfg.ground;
        let initial: [f64; PROFILE_BINS] = match &g.initial_surface_z_m {
            Some(h) => core::array::from_fn(|i| h[i]),
            None => [g.surface_z_m; PROFILE_BINS],
        };
        let mut profile = TrenchProfile::new(g.r_start_m, g.r_end_m, bucket.width_m, initial);
        let planes: Vec<BuriedPlane> =
            cfg.objects.planes.iter().map(|p| BuriedPlane::from_config(p, profile.surface_at(p.r_m))).collect();
        for plane in &planes {
            for i in 0..PROFILE_BINS {
                let lo = g.r_start_m + i as f64 * profile.bin_m();
                if let Some(z) = plane.top_over(lo, lo + profile.bin_m()) {
                    profile.raise_floor(i, z);
                }
            }
        }
        let n = planes.len();
        Ok(Self {
            cfg: cfg.clone(),
            bucket,
            profile,
            planes,
            latches: vec![[Latch::default(); 2]; n],
            stats: vec![ObjectContactStats::default(); n],
            log: EpisodeLog::new(),
            centre: None,
            v_load_m3: 0.0,
            v_pile_m3: 0.0,
            prev_rz: None,
            time_s: 0.0,
            faults: 0,
            shears: 0,
            last: SoilWrench { lambda: 1.0, valid_input: true, ..SoilWrench::default() },
            cos_open: cfg.dump.phi_open_rad.cos(),
        })
    }

    /// Back to the initial surface, an empty bucket and pile, no contacts, time 0.
    pub fn reset(&mut self) {
        self.profile.reset();
        for l in &mut self.latches {
            l[0].clear();
            l[1].clear();
        }
        for s in &mut self.stats {
            *s = ObjectContactStats::default();
        }
        self.log.clear();
        self.centre = None;
        self.v_load_m3 = 0.0;
        self.v_pile_m3 = 0.0;
        self.prev_rz = None;
        self.time_s = 0.0;
        self.faults = 0;
        self.shears = 0;
        self.last = SoilWrench { lambda: 1.0, valid_input: true, ..SoilWrench::default() };
    }

    /// One step: the bucket tip is at `tip` now; returns the wrench on the bucket to apply over
    /// the next `dt_s`. A non-finite tip state or a step outside (0, [`MAX_STEP_S`]] returns the
    /// zero wrench with `valid_input = false`, counts a fault and leaves the state unchanged.
    pub fn step(&mut self, tip: &TipKinematics, dt_s: f64) -> SoilWrench {
        if !(dt_s.is_finite() && dt_s > 0.0 && dt_s <= MAX_STEP_S && tip.is_finite()) {
            self.faults += 1;
            self.last = SoilWrench { lambda: 1.0, valid_input: false, ..SoilWrench::default() };
            return self.last;
        }
        self.time_s += dt_s;
        let [theta, r, z, phi] = tip.pose;
        let rate = tip.rate;
        let g = &self.cfg.ground;
        let in_sector = wrap_pi(theta - g.trench_swing_rad).abs() <= g.trench_half_angle_rad;
        let diggable = in_sector && self.profile.bin_of(r).is_some();

        // Heel (rear end of the cutting face) in (r, z), from the chord frame.
        let (sp, cp) = phi.sin_cos();
        let [hu, hv] = self.bucket.heel_in_chord_m;
        let d_heel = [hu * cp - hv * sp, hu * sp + hv * cp];
        let heel = [r + d_heel[0], z + d_heel[1]];

        // Cutting pass: enter below the current surface, leave above the pass's surface.
        if self.centre.is_some() {
            if !diggable || z >= self.profile.pass_surface_at(r) {
                self.centre = None;
            }
        } else if diggable && z < self.profile.surface_at(r) {
            self.profile.begin_pass();
            self.centre = Some(dimaio::centre_at(r, z, dimaio::alpha_of(phi, self.cfg.impedance.delta_rad)));
        }

        let mut out = SoilWrench { lambda: 1.0, valid_input: true, ..SoilWrench::default() };
        if let Some(centre) = &mut self.centre {
            let depth = (self.profile.pass_surface_at(r) - z).max(0.0);
            let heel_depth = self.profile.pass_surface_at(heel[0]) - heel[1];
            let engaged = if heel_depth >= 0.0 { 1.0 } else { depth / (depth - heel_depth) };
            let face_len = (d_heel[0] * d_heel[0] + d_heel[1] * d_heel[1]).sqrt();
            let area = self.bucket.width_m * face_len * engaged;
            let cut = CutState {
                depth_m: depth,
                area_m2: area,
                v_load_m3: self.v_load_m3,
                v_max_m3: self.bucket.capacity_m3,
                width_m: self.bucket.width_m,
            };
            let d = dimaio::step(&self.cfg.impedance, centre, &tip.pose, &rate, &cut, dt_s);
            if d.sheared {
                self.shears += 1;
            }
            out.soil = d.wrench;
            out.sheared = d.sheared;
            out.lambda = d.lambda;
            out.in_soil = true;
            out.depth_m = depth;
            out.cutting_area_m2 = area;
            // The tip's swept volume goes into the bucket, up to its capacity.
            let [r0, z0] = self.prev_rz.unwrap_or([r, z]);
            let room = self.bucket.capacity_m3 - self.v_load_m3;
            self.v_load_m3 += self.profile.cut(r0, z0, r, z, room);
        }

        // Buried objects, touched by the tip and by the heel.
        let o = &self.cfg.objects;
        let v_tip = [rate[1], rate[2]];
        let v_heel = [rate[1] - rate[3] * d_heel[1], rate[2] + rate[3] * d_heel[0]];
        for (k, plane) in self.planes.iter().enumerate() {
            let mut f_obj = [0.0f64; 2];
            let mut touching = false;
            if in_sector {
                if let Some(f) = self.latches[k][0].step(plane, [r, z], v_tip, o.stiffness_n_per_m, o.damping_ns_per_m2)
                {
                    out.object.f_r_n += f[0];
                    out.object.f_z_n += f[1];
                    f_obj = [f_obj[0] + f[0], f_obj[1] + f[1]];
                    touching = true;
                }
                if let Some(f) = self.latches[k][1].step(plane, heel, v_heel, o.stiffness_n_per_m, o.damping_ns_per_m2)
                {
                    out.object.f_r_n += f[0];
                    out.object.f_z_n += f[1];
                    out.object.tau_phi_nm += d_heel[0] * f[1] - d_heel[1] * f[0];
                    f_obj = [f_obj[0] + f[0], f_obj[1] + f[1]];
                    touching = true;
                }
            } else {
                self.latches[k][0].clear();
                self.latches[k][1].clear();
            }
            if touching {
                out.object_contact_mask |= 1 << k;
            }
            let force = if touching { (f_obj[0] * f_obj[0] + f_obj[1] * f_obj[1]).sqrt() } else { 0.0 };
            if let Some(ep) = self.stats[k].update(k, touching, force, self.time_s, o.episode_gap_s) {
                self.log.push(ep);
            }
        }

        // Dumping: curled open out of the soil, the load leaves the bucket.
        if self.centre.is_none() && self.v_load_m3 > 0.0 && cp <= self.cos_open {
            let dv = self.v_load_m3.min(self.bucket.capacity_m3 / self.cfg.dump.time_s * dt_s);
            let spilled_back = in_sector && self.profile.spill(r, self.cfg.dump.spill_half_width_m, dv);
            if !spilled_back {
                self.v_pile_m3 += dv;
            }
            self.v_load_m3 -= dv;
        }

        self.prev_rz = Some([r, z]);
        // Finite but absurd input (a tip teleported 1e300 m into an object at 1e300 m/s) can
        // overflow a product: never hand out a non-finite force.
        if !(out.soil.as_array().iter().chain(out.object.as_array().iter()).all(|v| v.is_finite())) {
            self.faults += 1;
            out.soil = Wrench::ZERO;
            out.object = Wrench::ZERO;
        }
        self.last = out;
        out
    }

    /// The configuration this soil was built from.
    pub fn config(&self) -> &SoilConfig {
        &self.cfg
    }

    /// The bucket this soil was built for (the machine's, [`Machine::bucket`]).
    pub fn bucket(&self) -> &BucketGeometry {
        &self.bucket
    }

    /// Soil in the bucket, V_load (m³).
    pub fn bucket_m3(&self) -> f64 {
        self.v_load_m3
    }

    /// Bucket capacity V_max (m³).
    pub fn capacity_m3(&self) -> f64 {
        self.bucket.capacity_m3
    }

    /// Soil dumped on the pile (m³).
    pub fn pile_m3(&self) -> f64 {
        self.v_pile_m3
    }

    /// Soil dug out of the trench (m³), from the profile: Σ (initial − surface)·Δr·w.
    pub fn removed_m3(&self) -> f64 {
        self.profile.removed_m3()
    }

    /// removed − bucket − pile (m³): zero to rounding.
    pub fn volume_balance_error_m3(&self) -> f64 {
        self.removed_m3() - self.v_load_m3 - self.v_pile_m3
    }

    /// The trench profile (surface heights, initial surface, floors, bin geometry).
    pub fn profile(&self) -> &TrenchProfile {
        &self.profile
    }

    /// Current surface heights per bin (m, task-space z).
    pub fn surface_z_m(&self) -> &[f64; PROFILE_BINS] {
        self.profile.surface()
    }

    /// The trench shape as the thesis stored it: 256 × u8, linear in dug depth, 255 at
    /// `ground.depth_full_scale_m`.
    pub fn depth_u8(&self) -> [u8; PROFILE_BINS] {
        self.profile.depth_u8(self.cfg.ground.depth_full_scale_m)
    }

    /// The buried planes.
    pub fn objects(&self) -> &[BuriedPlane] {
        &self.planes
    }

    /// Contact statistics of object `i` (None if there is no such object).
    pub fn object_stats(&self, i: usize) -> Option<&ObjectContactStats> {
        self.stats.get(i)
    }

    /// Finished contact episodes, oldest first (the log keeps the last
    /// [`crate::EPISODE_LOG_LEN`]; see [`Soil::episodes_dropped`]).
    pub fn episodes(&self) -> impl Iterator<Item = &ContactEpisode> + '_ {
        self.log.iter()
    }

    /// Episodes that fell out of the full log.
    pub fn episodes_dropped(&self) -> u64 {
        self.log.dropped()
    }

    /// Finished and running episodes, for a study metric at the end of a trench.
    pub fn all_episodes(&self) -> impl Iterator<Item = ContactEpisode> + '_ {
        self.log.iter().copied().chain(self.stats.iter().filter_map(|s| s.current))
    }

    /// The tip is in a cutting pass.
    pub fn in_soil(&self) -> bool {
        self.centre.is_some()
    }

    /// The stiffness centre (r_c, z_c, α_c) while in the soil.
    pub fn stiffness_centre(&self) -> Option<StiffnessCentre> {
        self.centre
    }

    /// Shear-off events so far.
    pub fn shear_count(&self) -> u64 {
        self.shears
    }

    /// Steps rejected for invalid input so far.
    pub fn fault_count(&self) -> u64 {
        self.faults
    }

    /// Soil time: the sum of the valid steps (s).
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// What the last step returned.
    pub fn last(&self) -> &SoilWrench {
        &self.last
    }

    /// Height of the surface under the tip of the last step (m); `None` before the first step.
    pub fn ground_under_last_tip_m(&self) -> Option<f64> {
        self.prev_rz.map(|[r, _]| self.profile.surface_at(r))
    }
}
