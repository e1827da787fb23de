//! The "real" log prepared for a replay: read from the CSV run log (docs/runlog.md) or an MCAP
//! recording (exported by tick with `henre_runlog::mcap::export_csv`), checked (required
//! columns, plausible units, NaN runs) and put on the plant's 1 ms tick grid.
//!
//! Conventions (as the batch runner writes them): row k holds the sensor frame read at the end
//! of tick k and the `PlantInputs` applied during that tick. A log at a lower rate (100 Hz, …)
//! is replayed at 1 kHz: the inputs of row k are held over every tick since row k−1 (zero-order
//! hold, as a logger that samples the command it sent) and the residual is compared at the log's
//! own sample times only.

use std::path::Path;

use henre_machine::{CylinderId, Machine};
use henre_runlog::csv::{RunLog, RunLogError, read_log};
use henre_shared_types::{PlantInputs, SensorFrame, sensor_bits, valve_limits};

use crate::GapError;

/// Measured channels compared by the diagnosis, `[θ1, y2, y3, y4]` then their rates, the work
/// ports, P_s, the pump flow and the four main-spool positions (PVES LVDT).
pub const N_CHANNELS: usize = 22;

/// Kind of a channel (the location is stated within one kind).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ChannelKind {
    Position,
    Velocity,
    Pressure,
    Flow,
    Spool,
}

impl ChannelKind {
    pub fn name(self) -> &'static str {
        match self {
            Self::Position => "position",
            Self::Velocity => "velocity",
            Self::Pressure => "pressure",
            Self::Flow => "flow",
            Self::Spool => "spool",
        }
    }
}

/// Channel names (stable: the JSON `location.channel` uses them).
pub const CHANNEL_NAMES: [&str; N_CHANNELS] = [
    "swing_angle",
    "boom_position",
    "stick_position",
    "bucket_position",
    "swing_velocity",
    "boom_velocity",
    "stick_velocity",
    "bucket_velocity",
    "swing_p_a",
    "boom_p_cap",
    "stick_p_cap",
    "bucket_p_cap",
    "swing_p_b",
    "boom_p_rod",
    "stick_p_rod",
    "bucket_p_rod",
    "p_s",
    "pump_flow",
    "swing_spool",
    "boom_spool",
    "stick_spool",
    "bucket_spool",
];

/// Kind of channel `c`.
pub fn channel_kind(c: usize) -> ChannelKind {
    match c {
        0..=3 => ChannelKind::Position,
        4..=7 => ChannelKind::Velocity,
        8..=16 => ChannelKind::Pressure,
        17 => ChannelKind::Flow,
        _ => ChannelKind::Spool,
    }
}

/// Actuator a channel belongs to (`None` for P_s and the pump flow).
pub fn channel_actuator(c: usize) -> Option<usize> {
    match c {
        0..=15 => Some(c % 4),
        18..=21 => Some(c - 18),
        _ => None,
    }
}

/// Lower bound of each channel's normalisation scale (SI): 2 mm / 2 mrad, 5 mm/s / 5 mrad/s,
/// 0.3 MPa, 2 L/min, 0.2 mm of spool.
pub fn scale_floor(c: usize) -> f64 {
    match channel_kind(c) {
        ChannelKind::Position => 2.0e-3,
        ChannelKind::Velocity => 5.0e-3,
        ChannelKind::Pressure => 0.3e6,
        ChannelKind::Flow => 2.0 / 60_000.0,
        ChannelKind::Spool => 0.2e-3,
    }
}

/// A log on the tick grid.
#[derive(Clone, Debug)]
pub struct Trace {
    /// Row times (s) from the first row.
    pub t: Vec<f64>,
    /// Tick index of each row from the first row (strictly increasing).
    pub tick: Vec<u64>,
    /// Inputs applied during the ticks that end at each row.
    pub inputs: Vec<PlantInputs>,
    /// Measured frame of each row (`valid` = what the log measures).
    pub sensors: Vec<SensorFrame>,
    /// Measured actuator rates ([`differentiate`]).
    pub rates: Vec<[f64; 4]>,
    /// Flow-limiter gain γ from the log (NaN if absent).
    pub gamma: Vec<f64>,
    /// Soil / object contact flags (truth columns or load cell; false if unknown).
    pub soil: Vec<bool>,
    pub object: Vec<bool>,
    /// The logged per-actuator reference (reference group), if the log has it.
    pub reference: Option<Vec<henre_shared_types::CylinderCommand>>,
    /// Rows usable for the replay (commands and positions finite).
    pub ok: Vec<bool>,
    /// Channels the log measures.
    pub measured: [bool; N_CHANNELS],
    /// Median sample rate (Hz).
    pub rate_hz: f64,
    /// What was excluded or substituted, in words.
    pub notes: Vec<String>,
}

impl Trace {
    pub fn len(&self) -> usize {
        self.t.len()
    }
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
    pub fn duration_s(&self) -> f64 {
        self.t.last().copied().unwrap_or(0.0)
    }

    /// Measured value of channel `c` at row `k` (NaN if not measured).
    #[inline]
    pub fn value(&self, k: usize, c: usize) -> f64 {
        if !self.measured[c] {
            return f64::NAN;
        }
        channel_value(&self.sensors[k], &self.rates[k], c)
    }

    /// Rows `[a, b)` as a new trace (times and ticks re-based).
    pub fn slice(&self, a: usize, b: usize) -> Trace {
        let t0 = self.t[a];
        let k0 = self.tick[a];
        Trace {
            t: self.t[a..b].iter().map(|t| t - t0).collect(),
            tick: self.tick[a..b].iter().map(|k| k - k0).collect(),
            inputs: self.inputs[a..b].to_vec(),
            sensors: self.sensors[a..b].to_vec(),
            rates: self.rates[a..b].to_vec(),
            gamma: self.gamma[a..b].to_vec(),
            soil: self.soil[a..b].to_vec(),
            object: self.object[a..b].to_vec(),
            reference: self.reference.as_ref().map(|r| r[a..b].to_vec()),
            ok: self.ok[a..b].to_vec(),
            measured: self.measured,
            rate_hz: self.rate_hz,
            notes: self.notes.clone(),
        }
    }

    /// Compares only channels of the given kinds (the others are treated as not measured).
    pub fn restrict(&mut self, kinds: &[ChannelKind]) {
        let mut dropped = Vec::new();
        for c in 0..N_CHANNELS {
            if self.measured[c] && !kinds.contains(&channel_kind(c)) {
                self.measured[c] = false;
                dropped.push(CHANNEL_NAMES[c]);
            }
        }
        if !dropped.is_empty() {
            self.notes.push(format!("restricted by the user: not compared {}", dropped.join(", ")));
        }
    }

    /// Normalisation scale per channel: the measured standard deviation, at least
    /// [`scale_floor`].
    pub fn scales(&self) -> [f64; N_CHANNELS] {
        std::array::from_fn(|c| {
            let (mut n, mut s, mut s2) = (0.0, 0.0, 0.0);
            for k in 0..self.len() {
                let v = self.value(k, c);
                if self.ok[k] && v.is_finite() {
                    n += 1.0;
                    s += v;
                    s2 += v * v;
                }
            }
            let sd = if n > 1.0 { ((s2 - s * s / n) / (n - 1.0)).max(0.0).sqrt() } else { 0.0 };
            sd.max(scale_floor(c))
        })
    }
}

/// Value of channel `c` in a frame with actuator rates `rates`.
#[inline]
pub fn channel_value(f: &SensorFrame, rates: &[f64; 4], c: usize) -> f64 {
    match c {
        0..=3 => f.position[c],
        4..=7 => rates[c - 4],
        8..=11 => f.cap_pressure_pa[c - 8],
        12..=15 => f.rod_pressure_pa[c - 12],
        16 => f.supply_pressure_pa,
        17 => f.pump_flow_m3s,
        _ => f.spool_position_m[c - 18],
    }
}

/// Reads a log: `.mcap` as a recording, anything else as the CSV run log.
pub fn load(path: &Path, machine: &Machine) -> Result<Trace, GapError> {
    let is_mcap = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
    let log = if is_mcap {
        let recs =
            henre_runlog::mcap::read_file(path).map_err(|e| GapError::Log(format!("{}: {e}", path.display())))?;
        let tmp = std::env::temp_dir().join(format!("henre-gap-{}-{}.csv", std::process::id(), unique()));
        henre_runlog::mcap::export_csv(&recs, &tmp, henre_sim_plant::TICK_S)
            .map_err(|e| GapError::Log(format!("{}: {e}", path.display())))?;
        let log = read_log(&tmp);
        let _ = std::fs::remove_file(&tmp);
        log.map_err(|e| GapError::Log(format!("{} (exported): {e}", path.display())))?
    } else {
        read_log(path).map_err(|e| GapError::Log(format!("{}: {e}", path.display())))?
    };
    from_log(&log, machine).map_err(|e| match e {
        GapError::Input(m) => GapError::Input(format!("{}: {m}", path.display())),
        other => other,
    })
}

fn unique() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    N.fetch_add(1, Ordering::Relaxed)
}

/// Prepares a run log read into memory.
pub fn from_log(log: &RunLog, machine: &Machine) -> Result<Trace, GapError> {
    log.require(henre_runlog::csv::REPLAY_COLUMNS).map_err(|e| match e {
        RunLogError::Missing(cols) => GapError::Input(format!(
            "the log lacks columns a replay needs: {} (commands v_in1_v–v_in4_v and positions theta1_rad, y2_m–y4_m)",
            cols.join(", ")
        )),
        other => GapError::Log(other.to_string()),
    })?;
    let n = log.records.len();
    if n < 20 {
        return Err(GapError::Input(format!("the log has {n} rows; at least 20 are needed")));
    }
    let mut notes = Vec::new();
    let missing = &log.report.missing;
    let has = |c: &str| !missing.iter().any(|m| *m == c);
    // measured channel groups: a group is used only if all its columns are present
    let cap: Vec<&str> = ["p_c1_pa", "p_c2_pa", "p_c3_pa", "p_c4_pa"].into_iter().filter(|c| !has(c)).collect();
    let rod: Vec<&str> = ["p_r1_pa", "p_r2_pa", "p_r3_pa", "p_r4_pa"].into_iter().filter(|c| !has(c)).collect();
    let mut measured = [true; N_CHANNELS];
    let ports_ok = cap.is_empty() && rod.is_empty();
    if !ports_ok {
        let absent: Vec<&str> = cap.iter().chain(rod.iter()).copied().collect();
        if absent.len() < 8 {
            notes.push(format!(
                "work-port pressures incomplete (missing {}): no work-port pressure is compared",
                absent.join(", ")
            ));
        } else {
            notes
                .push("no work-port pressures in the log: the diagnosis is restricted to the measured channels".into());
        }
        for m in measured.iter_mut().take(16).skip(8) {
            *m = false;
        }
    }
    if !has("p_s_pa") {
        notes
            .push("no supply pressure p_s_pa in the log: P_s is not compared and the low-P_s regime is unknown".into());
        measured[16] = false;
    }
    if !has("q_pump_m3s") {
        notes.push("no pump flow q_pump_m3s in the log: the pump flow is not compared".into());
        measured[17] = false;
    }
    if !["x_sp1_m", "x_sp2_m", "x_sp3_m", "x_sp4_m"].iter().all(|c| has(c)) {
        notes.push("spool positions x_sp1_m–x_sp4_m incomplete: the spools are not compared".into());
        for m in measured.iter_mut().skip(18) {
            *m = false;
        }
    }
    for (c, name) in [("v_p_v", "relief voltage"), ("pump_speed_frac", "pump speed"), ("enable", "enable")] {
        if !has(c) {
            notes.push(format!("no {name} column `{c}`: replayed with its documented default"));
        }
    }
    // time grid
    let t0 = log.records[0].time_s;
    let t: Vec<f64> = log.records.iter().map(|r| r.time_s - t0).collect();
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let dt = steps[steps.len() / 2];
    if !(dt >= 0.5e-3 && dt <= 0.1) {
        return Err(GapError::Input(format!(
            "median sample step {dt} s: the replay needs logs between 10 Hz and 2 kHz"
        )));
    }
    let tick_s = henre_sim_plant::TICK_S;
    let mut tick = Vec::with_capacity(n);
    for (k, &tk) in t.iter().enumerate() {
        let mut q = (tk / tick_s).round() as u64;
        if let Some(&prev) = tick.last() {
            if q <= prev {
                q = prev + 1; // sub-millisecond rows: keep the order, one tick apart
            }
        }
        let _ = k;
        tick.push(q);
    }
    let jitter = log.report.max_step_jitter;
    if jitter > 0.5 {
        notes.push(format!("time steps vary by up to {:.0} % of the median step", 100.0 * jitter));
    }
    // inputs and frames
    let relief_default = 7.0;
    let valid_bits = {
        let mut b = sensor_bits::POSITION;
        if ports_ok {
            b |= sensor_bits::CAP_PRESSURE | sensor_bits::ROD_PRESSURE;
        }
        if measured[16] {
            b |= sensor_bits::SUPPLY_PRESSURE;
        }
        if measured[17] {
            b |= sensor_bits::PUMP_FLOW;
        }
        if has("p_ls_pa") {
            b |= sensor_bits::LOAD_SENSE_PRESSURE;
        }
        if has("oil_temp_c") {
            b |= sensor_bits::OIL_TEMPERATURE;
        }
        if ["x_sp1_m", "x_sp2_m", "x_sp3_m", "x_sp4_m"].iter().all(|c| has(c)) {
            b |= sensor_bits::SPOOL_POSITION;
        }
        b
    };
    let mut inputs = Vec::with_capacity(n);
    let mut sensors = Vec::with_capacity(n);
    let mut ok = Vec::with_capacity(n);
    let mut gamma = Vec::with_capacity(n);
    let mut soil = Vec::with_capacity(n);
    let mut object = Vec::with_capacity(n);
    let has_contact = has("true_soil_contact") || has("true_object_contact");
    let has_cell = has("f_gh_n");
    for r in &log.records {
        let mut inp = r.inputs;
        if !inp.relief_voltage.is_finite() {
            inp.relief_voltage = relief_default;
        }
        if !inp.pump_speed.is_finite() {
            inp.pump_speed = 1.0;
        }
        let cmd_ok = inp.spool_voltage.iter().all(|v| v.is_finite() && (0.0..=12.0).contains(v));
        let pos_ok = r.sensors.position.iter().all(|v| v.is_finite());
        ok.push(cmd_ok && pos_ok);
        if !cmd_ok {
            inp.spool_voltage = [valve_limits::SPOOL_NEUTRAL_V; 4];
        }
        inputs.push(inp);
        let mut f = r.sensors;
        f.valid = valid_bits;
        sensors.push(f);
        gamma.push(r.valve.gamma);
        let (s, o) = if has_contact {
            (r.truth.soil_contact != 0, r.truth.object_contact != 0)
        } else if has_cell {
            (r.sensors.load_cell_n[2].abs() > 2000.0, false)
        } else {
            (false, false)
        };
        soil.push(s);
        object.push(o);
    }
    // NaN runs
    let bad = ok.iter().filter(|o| !**o).count();
    if bad == n {
        return Err(GapError::Input("no row has finite commands and positions".into()));
    }
    if bad > 0 {
        let mut runs = Vec::new();
        let mut k = 0;
        while k < n {
            if !ok[k] {
                let a = k;
                while k < n && !ok[k] {
                    k += 1;
                }
                runs.push(format!("{:.3}–{:.3} s", t[a], t[k - 1]));
            } else {
                k += 1;
            }
        }
        let shown: Vec<String> = runs.iter().take(5).cloned().collect();
        notes.push(format!(
            "excluded {bad} rows with NaN/invalid commands or positions in {} run(s): {}{}",
            runs.len(),
            shown.join(", "),
            if runs.len() > 5 { ", …" } else { "" }
        ));
    }
    // plausible units: positions inside the strokes (± 5 cm) and the swing range
    let limits = [
        (None, "theta1_rad"),
        (Some(CylinderId::Boom), "y2_m"),
        (Some(CylinderId::Stick), "y3_m"),
        (Some(CylinderId::Bucket), "y4_m"),
    ];
    for (i, (cyl, col)) in limits.iter().enumerate() {
        let (lo, hi) = match cyl {
            Some(id) => {
                let s = machine.cylinder(*id);
                (s.min_length_m - 0.05, s.max_length_m + 0.05)
            }
            None => (-std::f64::consts::PI, std::f64::consts::PI),
        };
        let outside =
            sensors.iter().zip(&ok).filter(|(f, o)| **o && !(f.position[i] >= lo && f.position[i] <= hi)).count();
        if outside * 2 > n {
            return Err(GapError::Input(format!(
                "`{col}` is outside [{lo:.3}, {hi:.3}] in {outside} of {n} rows: wrong units or another machine file?"
            )));
        }
    }
    // pressure NaNs: flagged per row by leaving them NaN (the residual skips them)
    for c in 8..N_CHANNELS {
        if measured[c] {
            let nan = sensors.iter().filter(|f| !channel_value(f, &[0.0; 4], c).is_finite()).count();
            if nan == n {
                measured[c] = false;
                notes.push(format!("`{}` is NaN throughout: not compared", CHANNEL_NAMES[c]));
            } else if nan > 0 {
                notes.push(format!("`{}`: {nan} NaN samples skipped", CHANNEL_NAMES[c]));
            }
        }
    }
    let rates = differentiate(&t, &sensors, &ok);
    let ref_cols =
        ["y_d1_rad", "y_d2_m", "y_d3_m", "y_d4_m", "v_d1_rad_s", "v_d2_m_s", "v_d3_m_s", "v_d4_m_s", "mode1"];
    let reference =
        if ref_cols.iter().all(|c| has(c)) { Some(log.records.iter().map(|r| r.reference).collect()) } else { None };
    Ok(Trace {
        t,
        tick,
        inputs,
        sensors,
        rates,
        gamma,
        soil,
        object,
        reference,
        ok,
        measured,
        rate_hz: 1.0 / dt,
        notes,
    })
}

/// Half-span of the velocity stencil (s): wide enough that sensor noise and a 12-bit position
/// sensor's quantisation do not dominate the velocity residual.
pub const VELOCITY_HALF_SPAN_S: f64 = 0.025;

/// Velocity by a boxcar differentiator: (mean of the positions over the next h rows − mean over
/// the previous h rows) / (difference of their mean times), h = [`VELOCITY_HALF_SPAN_S`] of
/// rows (at least 1); truncated at the ends (the row itself stands in for an empty side). Rows
/// not `ok` give NaN, and a stencil reaching a NaN gives NaN.
pub fn differentiate(t: &[f64], frames: &[SensorFrame], ok: &[bool]) -> Vec<[f64; 4]> {
    let n = t.len();
    let mut out = vec![[0.0; 4]; n];
    if n < 2 {
        return out;
    }
    let dt = (t[n - 1] - t[0]) / (n - 1) as f64;
    let h = ((VELOCITY_HALF_SPAN_S / dt).round() as usize).max(1);
    // prefix sums of time and of each position
    let mut pt = vec![0.0; n + 1];
    let mut px = vec![[0.0; 4]; n + 1];
    for k in 0..n {
        pt[k + 1] = pt[k] + t[k];
        for i in 0..4 {
            let x = if ok[k] { frames[k].position[i] } else { f64::NAN };
            px[k + 1][i] = px[k][i] + x;
        }
    }
    for k in 0..n {
        if !ok[k] {
            out[k] = [f64::NAN; 4];
            continue;
        }
        let (la, lb) = (k.saturating_sub(h), k); // [la, lb)
        let (ra, rb) = (k + 1, (k + 1 + h).min(n)); // [ra, rb)
        let (la, lb) = if lb > la { (la, lb) } else { (k, k + 1) };
        let (ra, rb) = if rb > ra { (ra, rb) } else { (k, k + 1) };
        let tl = (pt[lb] - pt[la]) / (lb - la) as f64;
        let tr = (pt[rb] - pt[ra]) / (rb - ra) as f64;
        let d = tr - tl;
        if !(d > 0.0) {
            continue;
        }
        for i in 0..4 {
            let xl = (px[lb][i] - px[la][i]) / (lb - la) as f64;
            let xr = (px[rb][i] - px[ra][i]) / (rb - ra) as f64;
            out[k][i] = (xr - xl) / d;
        }
    }
    out
}
