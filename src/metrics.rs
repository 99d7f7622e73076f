//! Performance indexes of one run and their names (docs/model.md, sections 5 and 8).
//!
//! A metric is addressed by a [`MetricId`] resolved once from its name when a scan is
//! validated; evaluation never looks names up. "Not reached" is `None`, never a number;
//! objectives turn it into a documented finite penalty ([`Metrics::penalised`]).

use crate::model::energy::CycleMetrics;
use crate::model::{Config, TopSpeedLimit, steady_top_speed};
use crate::sim::{MAX_CYCLES, MAX_DISTANCE_TARGETS, MAX_SPEED_TARGETS, Outcome, SimSettings};

/// Seconds of penalty per m/s by which a speed target was missed.
pub const PENALTY_S_PER_M_S: f64 = 10.0;
/// Seconds of penalty per metre by which a distance target was missed.
pub const PENALTY_S_PER_M: f64 = 0.1;

/// What an objective counts for a cycle the car did not follow (some interval missed): at
/// least this consumption [Wh/km] — several times any production car's, so a missed cycle
/// never scores better than a driven one — plus [`PENALTY_WH_PER_KM_PER_MISSED_S`] per second
/// missed (so that the search is steered towards following it). `grid.csv` keeps the
/// computed values; only objectives see these.
pub const MISSED_CYCLE_WH_PER_KM: f64 = 1000.0;
/// See [`MISSED_CYCLE_WH_PER_KM`].
pub const PENALTY_WH_PER_KM_PER_MISSED_S: f64 = 10.0;

/// Cells per block where every metric of a block is read at once (the grid's columns, the
/// metrics' spans): 1024 cells' metrics, about 400 KB, stay in a core's L2 cache.
pub const CELL_BLOCK: usize = 1024;

/// Which quantity a metric name refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MetricId {
    /// Time to speed target j [s] (j = 0: `t100_s`).
    SpeedTime(usize),
    /// Time to distance target j [s] (j = 0: `t_quarter_s`).
    DistanceTime(usize),
    /// Speed at distance target j [m/s] (j = 0: `v_quarter_m_s`).
    DistanceSpeed(usize),
    /// Steady top speed [m/s].
    Vmax,
    /// Speed at `t_end` [m/s].
    VEnd,
    /// Distance at `t_end` [m].
    SEnd,
    /// Highest speed reached [m/s].
    VPeak,
    /// Speed cap `w_max d_w/(2i)` [m/s].
    VCap,
    PN,
    M1,
    M2,
    M3,
    MTotal,
    MaxTorque,
    GearRatio,
    FrictionTorque,
    /// Speed at the first upshift [m/s] (multi-speed gearboxes).
    ShiftSpeed,
    /// Lowest speed where the battery's discharge limit sets the full-throttle torque [m/s].
    BatteryLimitedFrom,
    /// Steepest grade held from a standing start [%].
    MaxGrade,
    /// Steepest grade held at 100 km/h [%].
    MaxGrade100,
    /// Sustained top speed on the motor's continuous rating [m/s].
    VmaxContinuous,
    /// Two motors: the second motor's ratio, peak torque [Nm] and rated power [W] (the
    /// first motor's are `gear_ratio`, `max_torque_nm`; `p_n_w` is both motors').
    Motor1GearRatio,
    Motor1MaxTorque,
    Motor1Power,
    /// 80–120 km/h elasticity [s]: the times of speed targets `hi` (120 km/h) and `lo`
    /// (80 km/h) of the full-throttle run, apart.
    Elasticity {
        lo: usize,
        hi: usize,
    },
    /// A quantity of drive cycle j.
    Cycle(usize, CycleQuantity),
    /// The EPA label's combined consumption at the wall [Wh/km], from the UDDS and HWFET
    /// cycles (their indexes): `(0.55 udds + 0.45 hwfet) / 0.7`.
    EpaCombinedWall {
        udds: usize,
        hwfet: usize,
    },
    /// The EPA label's range [km]: `0.7 (0.55 R_udds + 0.45 R_hwfet)`.
    EpaLabelRange {
        udds: usize,
        hwfet: usize,
    },
}

/// The EPA's city/highway weighting (40 CFR 600: 55 % city, UDDS; 45 % highway, HWFET).
pub const EPA_CITY_SHARE: f64 = 0.55;
/// The EPA's derived 5-cycle adjustment of a battery EV's unadjusted dynamometer results
/// (consumption divided by it, range multiplied by it).
pub const EPA_ADJUSTMENT: f64 = 0.7;

/// The unit a metric's name ends in, as people read it: `(suffix, factor from SI, decimals,
/// unit)`; speeds in km/h and powers in kW. The first suffix that matches applies.
pub const NAME_UNITS: [(&str, f64, usize, &str); 11] = [
    ("_wh_per_km", 1.0, 1, "Wh/km"),
    ("_m_s", 3.6, 1, "km/h"),
    ("_km", 1.0, 1, "km"),
    ("_wh", 1.0, 0, "Wh"),
    ("_percent", 1.0, 1, "%"),
    ("_kg", 1.0, 0, "kg"),
    ("_nm", 1.0, 0, "Nm"),
    ("_w", 1e-3, 1, "kW"),
    ("_a", 1.0, 0, "A"),
    ("_v", 1.0, 1, "V"),
    ("_s", 1.0, 2, "s"),
];

/// A metric's display unit from its name alone: `(factor from SI, decimals, unit)`.
pub fn unit_of_name(name: &str) -> Option<(f64, usize, &'static str)> {
    NAME_UNITS.iter().find(|u| name.ends_with(u.0)).map(|&(_, f, d, u)| (f, d, u))
}

/// What a drive-cycle metric measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CycleQuantity {
    /// Net battery energy [Wh] (`<cycle>_wh`).
    Energy,
    /// Consumption [Wh/km] (`<cycle>_wh_per_km`).
    Consumption,
    /// Time the car could not follow the trace [s] (`<cycle>_miss_s`).
    Missed,
    /// Energy returned to the battery [Wh] (`<cycle>_regen_wh`).
    Regen,
    /// Range to the reserve, driving the cycle repeatedly from full [km] (`<cycle>_range_km`).
    Range,
    /// Usable energy over the one cycle's consumption [km] (`<cycle>_range_estimate_km`).
    RangeEstimate,
    /// With a battery circuit: the highest discharge current [A] (`<cycle>_peak_current_a`).
    PeakCurrent,
    /// With a battery circuit: the lowest terminal voltage [V] (`<cycle>_min_voltage_v`).
    MinVoltage,
    /// Consumption at the wall, charger included [Wh/km] (`<cycle>_wall_wh_per_km`).
    WallConsumption,
    /// Share of the cycle's distance driven in gear k+1 [-] (`<cycle>_gear<k+1>_share`).
    GearShare(usize),
    /// Two motors: the front axle's share of the traction energy at the wheels [-]
    /// (`<cycle>_front_share`).
    FrontShare,
}

impl CycleQuantity {
    pub const ALL: [(CycleQuantity, &'static str, &'static str); 7] = [
        (CycleQuantity::Energy, "wh", "cycle energy [Wh]"),
        (CycleQuantity::Consumption, "wh_per_km", "cycle consumption [Wh/km]"),
        (CycleQuantity::Missed, "miss_s", "time the trace is missed [s]"),
        (CycleQuantity::Regen, "regen_wh", "regenerated energy [Wh]"),
        (CycleQuantity::Range, "range_km", "range to reserve, repeated cycles [km]"),
        (CycleQuantity::RangeEstimate, "range_estimate_km", "usable energy / consumption [km]"),
        (CycleQuantity::WallConsumption, "wall_wh_per_km", "consumption at the wall [Wh/km]"),
    ];
    /// The quantities of a battery circuit (`with_circuit`).
    pub const CIRCUIT: [(CycleQuantity, &'static str, &'static str); 2] = [
        (CycleQuantity::PeakCurrent, "peak_current_a", "peak battery current [A]"),
        (CycleQuantity::MinVoltage, "min_voltage_v", "lowest terminal voltage [V]"),
    ];
}

impl MetricId {
    /// Whether a scan draws the metric's map by default (`scan.maps` left out): the
    /// performance indexes, the rated power and total mass the couplings give, grades,
    /// shift speed and the cycles' consumption, range, misses, currents, voltages and gear
    /// shares. Left out: the masses and friction the couplings derive (the total mass shows
    /// them), the speed cap, the axes' own values, and the cycle quantities another map
    /// repeats (energy is consumption times a fixed distance, the wall consumption a fixed
    /// factor of it, the range estimate a proxy of the range).
    pub fn drawn_by_default(self) -> bool {
        use CycleQuantity as Q;
        match self {
            MetricId::M1
            | MetricId::M2
            | MetricId::M3
            | MetricId::MaxTorque
            | MetricId::GearRatio
            | MetricId::FrictionTorque
            | MetricId::Motor1GearRatio
            | MetricId::Motor1MaxTorque
            | MetricId::Motor1Power
            | MetricId::VCap => false,
            MetricId::Cycle(_, q) => !matches!(q, Q::Energy | Q::Regen | Q::WallConsumption | Q::RangeEstimate),
            _ => true,
        }
    }

    /// Whether the metric needs the run to go on to `t_end`.
    pub fn needs_full_run(self) -> bool {
        matches!(self, MetricId::VEnd | MetricId::SEnd | MetricId::VPeak)
    }

    /// Whether the metric comes from the time integration (vs derived from the config).
    pub fn is_event(self) -> bool {
        matches!(
            self,
            MetricId::SpeedTime(_)
                | MetricId::DistanceTime(_)
                | MetricId::DistanceSpeed(_)
                | MetricId::Elasticity { .. }
        )
    }
}

/// Names for every metric of a scan, in output order.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricNames {
    pub entries: Vec<(String, MetricId, &'static str)>,
}

impl MetricNames {
    /// Each entry's metric where it is shown, `None` where hidden: a quantity that needs the
    /// run to go on to `t_end` when the cells stopped early (`full_run` false).
    pub fn shown(&self, full_run: bool) -> Vec<Option<MetricId>> {
        self.entries.iter().map(|(_, id, _)| (full_run || !id.needs_full_run()).then_some(*id)).collect()
    }

    /// Standard names plus the scan's extra targets: `speed_names[j]` names speed target
    /// j+1, `distance_names[j]` (time, speed) distance target j+1.
    pub fn new(speed_names: &[String], distance_names: &[(String, Option<String>)], cycle_names: &[String]) -> Self {
        let mut e: Vec<(String, MetricId, &'static str)> = vec![
            ("t100_s".into(), MetricId::SpeedTime(0), "0-100 km/h time t100 [s]"),
            ("t_quarter_s".into(), MetricId::DistanceTime(0), "quarter-mile time [s]"),
            ("v_quarter_m_s".into(), MetricId::DistanceSpeed(0), "quarter-mile speed [m/s]"),
        ];
        for (j, n) in speed_names.iter().enumerate() {
            e.push((n.clone(), MetricId::SpeedTime(j + 1), "time to speed target [s]"));
        }
        for (j, (t, v)) in distance_names.iter().enumerate() {
            e.push((t.clone(), MetricId::DistanceTime(j + 1), "time to distance target [s]"));
            if let Some(v) = v {
                e.push((v.clone(), MetricId::DistanceSpeed(j + 1), "speed at distance target [m/s]"));
            }
        }
        let rest: [(&str, MetricId, &'static str); 12] = [
            ("vmax_m_s", MetricId::Vmax, "top speed vmax [m/s]"),
            ("v_end_m_s", MetricId::VEnd, "speed at t_end [m/s]"),
            ("s_end_m", MetricId::SEnd, "distance at t_end [m]"),
            ("v_peak_m_s", MetricId::VPeak, "peak speed [m/s]"),
            ("v_cap_m_s", MetricId::VCap, "speed cap [m/s]"),
            ("p_n_w", MetricId::PN, "rated power P_N [W]"),
            ("m1_kg", MetricId::M1, "rotor mass m1 [kg]"),
            ("m2_kg", MetricId::M2, "body mass m2 [kg]"),
            ("m3_kg", MetricId::M3, "rotating mass m3 [kg]"),
            ("m_total_kg", MetricId::MTotal, "total mass m [kg]"),
            ("max_torque_nm", MetricId::MaxTorque, "peak torque M_max [Nm]"),
            ("friction_torque_nm", MetricId::FrictionTorque, "friction torque M_mu [Nm]"),
        ];
        e.extend(rest.iter().map(|(n, id, l)| (n.to_string(), *id, *l)));
        e.push(("gear_ratio".into(), MetricId::GearRatio, "gear ratio i [-]"));
        e.push(("max_grade_percent".into(), MetricId::MaxGrade, "steepest grade from standstill [%]"));
        e.push(("max_grade_100kmh_percent".into(), MetricId::MaxGrade100, "steepest grade at 100 km/h [%]"));
        for (j, c) in cycle_names.iter().enumerate() {
            for (q, suffix, label) in CycleQuantity::ALL {
                e.push((format!("{c}_{suffix}"), MetricId::Cycle(j, q), label));
            }
        }
        let find = |n: &str| cycle_names.iter().position(|c| c == n);
        if let (Some(udds), Some(hwfet)) = (find("udds"), find("hwfet")) {
            e.push((
                "epa_combined_wall_wh_per_km".into(),
                MetricId::EpaCombinedWall { udds, hwfet },
                "EPA label consumption at the wall [Wh/km]",
            ));
            e.push(("epa_label_range_km".into(), MetricId::EpaLabelRange { udds, hwfet }, "EPA label range [km]"));
        }
        MetricNames { entries: e }
    }

    /// The scan's cycles: index and name.
    fn cycles(&self) -> Vec<(usize, String)> {
        self.entries
            .iter()
            .filter_map(|(n, id, _)| match id {
                MetricId::Cycle(j, CycleQuantity::Energy) => Some((*j, n.trim_end_matches("_wh").to_string())),
                _ => None,
            })
            .collect()
    }

    /// With the metrics of a gearbox of `gears` gears (none for one): the first upshift's
    /// speed, and per cycle the share of its distance in each gear.
    pub fn with_gears(mut self, gears: usize) -> Self {
        if gears <= 1 {
            return self;
        }
        let cycles = self.cycles();
        self.entries.push(("shift_speed_m_s".into(), MetricId::ShiftSpeed, "first upshift speed [m/s]"));
        for (j, c) in cycles {
            for k in 0..gears.min(crate::model::MAX_GEARS) {
                self.entries.push((
                    format!("{c}_gear{}_share", k + 1),
                    MetricId::Cycle(j, CycleQuantity::GearShare(k)),
                    "share of the cycle distance in this gear [-]",
                ));
            }
        }
        self
    }

    /// With the first upshift's speed alone (two motors with a gearbox; see
    /// [`MetricNames::with_gears`] for one motor's, which adds the gear shares).
    pub fn with_shift_speed(mut self, on: bool) -> Self {
        if on && !self.entries.iter().any(|e| e.1 == MetricId::ShiftSpeed) {
            self.entries.push(("shift_speed_m_s".into(), MetricId::ShiftSpeed, "first upshift speed [m/s]"));
        }
        self
    }

    /// With the metrics of two motors: the second motor's ratio, peak torque and rated
    /// power, and per cycle the front axle's share of the traction energy.
    pub fn with_two_motors(mut self, two: bool) -> Self {
        if !two {
            return self;
        }
        for (n, id, l) in [
            ("motor1_gear_ratio", MetricId::Motor1GearRatio, "motor 1 gear ratio [-]"),
            ("motor1_max_torque_nm", MetricId::Motor1MaxTorque, "motor 1 peak torque [Nm]"),
            ("motor1_p_n_w", MetricId::Motor1Power, "motor 1 rated power [W]"),
        ] {
            self.entries.push((n.into(), id, l));
        }
        for (j, c) in self.cycles() {
            self.entries.push((
                format!("{c}_front_share"),
                MetricId::Cycle(j, CycleQuantity::FrontShare),
                "front axle's share of the traction energy [-]",
            ));
        }
        self
    }

    /// With the metrics of a battery circuit (a nominal voltage or an OCV table): per cycle
    /// the peak current and the lowest terminal voltage.
    pub fn with_circuit(mut self, circuit: bool) -> Self {
        if !circuit {
            return self;
        }
        let cycles = self.cycles();
        for (j, c) in cycles {
            for (q, suffix, label) in CycleQuantity::CIRCUIT {
                self.entries.push((format!("{c}_{suffix}"), MetricId::Cycle(j, q), label));
            }
        }
        self
    }

    /// With the metric of a battery discharge limit (where the scan gives one): the lowest
    /// speed from which the battery, not the motor, sets the full-throttle torque.
    pub fn with_battery_limit(mut self, limit: bool) -> Self {
        if limit {
            self.entries.push((
                "battery_limited_from_m_s".into(),
                MetricId::BatteryLimitedFrom,
                "battery-limited from [m/s]",
            ));
        }
        self
    }

    /// With the 80–120 km/h elasticity, from speed targets `lo` (80 km/h) and `hi` (120 km/h),
    /// where the scan asks for it.
    pub fn with_elasticity(mut self, targets: Option<(usize, usize)>) -> Self {
        if let Some((lo, hi)) = targets {
            self.entries.push(("t80_120_s".into(), MetricId::Elasticity { lo, hi }, "80-120 km/h elasticity [s]"));
        }
        self
    }

    /// With the sustained top speed on the motor's continuous rating (where the scan gives one).
    pub fn with_continuous_rating(mut self, rated: bool) -> Self {
        if rated {
            self.entries.push((
                "vmax_continuous_m_s".into(),
                MetricId::VmaxContinuous,
                "sustained top speed on the continuous rating [m/s]",
            ));
        }
        self
    }

    pub fn find(&self, name: &str) -> Option<MetricId> {
        self.entries.iter().find(|e| e.0 == name).map(|e| e.1)
    }

    pub fn name_of(&self, id: MetricId) -> &str {
        self.entries.iter().find(|e| e.1 == id).map(|e| e.0.as_str()).unwrap_or("?")
    }

    pub fn label_of(&self, id: MetricId) -> &'static str {
        self.entries.iter().find(|e| e.1 == id).map(|e| e.2).unwrap_or("?")
    }

    /// How a person reads the metric: its label in engineering units (km/h for m/s, kW for
    /// W) and the factor from SI to them. Files and JSON stay in SI.
    pub fn display_of(&self, id: MetricId) -> (String, f64) {
        let label = self.label_of(id);
        let (text, scale) = if let Some(l) = label.strip_suffix("[m/s]") {
            (format!("{l}[km/h]"), 3.6)
        } else if let Some(l) = label.strip_suffix("[W]") {
            (format!("{l}[kW]"), 1e-3)
        } else {
            (label.to_string(), 1.0)
        };
        let mut c = text.chars();
        let text = match c.next() {
            Some(f) => f.to_uppercase().collect::<String>() + c.as_str(),
            None => text,
        };
        // A gear's share says which gear.
        let text = match id {
            MetricId::Cycle(_, CycleQuantity::GearShare(k)) => text.replace("this gear", &format!("gear {}", k + 1)),
            _ => text,
        };
        // A cycle's metric says which cycle ("WLTC3B: cycle consumption [Wh/km]").
        let text = match id {
            MetricId::Cycle(j, _) => match self.cycle_name(j) {
                Some(cycle) => format!("{}: {text}", cycle.to_uppercase()),
                None => text,
            },
            _ => text,
        };
        (text, scale)
    }

    /// The name of cycle `j` (from its energy metric `<cycle>_wh`).
    pub fn cycle_name(&self, j: usize) -> Option<&str> {
        self.entries.iter().find_map(|(n, id, _)| match id {
            MetricId::Cycle(k, CycleQuantity::Energy) if *k == j => n.strip_suffix("_wh"),
            _ => None,
        })
    }

    pub fn names(&self) -> Vec<&str> {
        self.entries.iter().map(|e| e.0.as_str()).collect()
    }
}

/// All metrics of one configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    pub speed_time_s: [Option<f64>; MAX_SPEED_TARGETS],
    pub distance_time_s: [Option<f64>; MAX_DISTANCE_TARGETS],
    pub distance_speed_m_s: [Option<f64>; MAX_DISTANCE_TARGETS],
    pub vmax_m_s: f64,
    pub vmax_limited_by: TopSpeedLimit,
    pub v_end_m_s: f64,
    pub s_end_m: f64,
    pub v_peak_m_s: f64,
    pub v_cap_m_s: f64,
    pub p_n_w: f64,
    pub m1_kg: f64,
    pub m2_kg: f64,
    pub m3_kg: f64,
    pub m_total_kg: f64,
    pub max_torque_nm: f64,
    pub friction_torque_nm: f64,
    pub gear_ratio: f64,
    /// Speed at the first upshift [m/s] (`None`: one gear, or no shift).
    pub shift_speed_m_s: Option<f64>,
    /// Lowest speed where the battery limits the torque [m/s] (`None`: never, or no limit).
    pub battery_limited_from_m_s: Option<f64>,
    /// Steepest grade held from a standing start and at 100 km/h [%] (`None`: 100 km/h not
    /// reached).
    pub max_grade_percent: Option<f64>,
    pub max_grade_100kmh_percent: Option<f64>,
    /// Sustained top speed on the continuous rating [m/s] (`None`: no rating given).
    pub vmax_continuous_m_s: Option<f64>,
    /// Two motors: the second motor's ratio, peak torque [Nm] and rated power [W].
    pub motor1: Option<[f64; 3]>,
    /// Per drive cycle of the scan, in its order (`None` past the last).
    pub cycles: CycleSlots,
}

/// The drive cycles' metrics of one configuration, per cycle of the scan in its order
/// (`None` past the last), held out of line: a grid holds one [`Metrics`] per cell, most
/// scans drive no cycle, and four cycles' slots inline were two thirds of a cell's
/// metrics (every pass over a grid read past them). Indexing reads `None` where nothing is
/// held; indexing mutably makes the slots.
#[derive(Debug, Clone, Default)]
pub struct CycleSlots(Option<Box<[Option<CycleMetrics>; MAX_CYCLES]>>);

/// Slot by slot: slots never made equal slots made empty.
impl PartialEq for CycleSlots {
    fn eq(&self, other: &Self) -> bool {
        self.iter().eq(other.iter())
    }
}

const NO_CYCLE: Option<CycleMetrics> = None;

impl CycleSlots {
    /// Cycle `j`'s metrics to change, where it has some (no slots are made).
    pub fn get_mut(&mut self, j: usize) -> Option<&mut CycleMetrics> {
        self.0.as_mut().and_then(|b| b[j].as_mut())
    }

    /// Every slot, in order (all `None` where none is held).
    pub fn iter(&self) -> std::slice::Iter<'_, Option<CycleMetrics>> {
        const NONE: [Option<CycleMetrics>; MAX_CYCLES] = [NO_CYCLE; MAX_CYCLES];
        self.0.as_deref().unwrap_or(&NONE).iter()
    }
}

impl std::ops::Index<usize> for CycleSlots {
    type Output = Option<CycleMetrics>;
    fn index(&self, j: usize) -> &Option<CycleMetrics> {
        match &self.0 {
            Some(b) => &b[j],
            None => {
                assert!(j < MAX_CYCLES, "cycle slot {j} of {MAX_CYCLES}");
                &NO_CYCLE
            }
        }
    }
}

impl std::ops::IndexMut<usize> for CycleSlots {
    fn index_mut(&mut self, j: usize) -> &mut Option<CycleMetrics> {
        &mut self.0.get_or_insert_with(|| Box::new([None; MAX_CYCLES]))[j]
    }
}

impl Metrics {
    /// The same metrics with the drive cycles' results.
    pub fn with_cycles(mut self, cycles: &[CycleMetrics]) -> Self {
        for (j, c) in cycles.iter().enumerate().take(MAX_CYCLES) {
            self.cycles[j] = Some(*c);
        }
        self
    }

    /// Combine a run's outcome with the configuration's derived quantities.
    pub fn new(cfg: &Config, out: &Outcome) -> Self {
        let (vmax, lim) = steady_top_speed(cfg);
        Self::with_top_speed(cfg, out, vmax, lim)
    }

    /// As [`Metrics::new`] with a precomputed top speed.
    pub fn with_top_speed(cfg: &Config, out: &Outcome, vmax_m_s: f64, lim: TopSpeedLimit) -> Self {
        let grades = crate::model::max_grades_percent(cfg, [0.0, crate::model::V100_M_S]);
        let mut dt = [None; MAX_DISTANCE_TARGETS];
        let mut dv = [None; MAX_DISTANCE_TARGETS];
        for j in 0..MAX_DISTANCE_TARGETS {
            dt[j] = out.distance_event(j).map(|e| e.0);
            dv[j] = out.distance_event(j).map(|e| e.1);
        }
        Metrics {
            speed_time_s: out.speed_events_s(),
            distance_time_s: dt,
            distance_speed_m_s: dv,
            vmax_m_s,
            vmax_limited_by: lim,
            v_end_m_s: out.v_end_m_s,
            s_end_m: out.s_end_m,
            v_peak_m_s: out.v_peak_m_s,
            v_cap_m_s: cfg.top_speed_cap_m_s(),
            p_n_w: cfg.total_power_w(),
            m1_kg: cfg.m1_kg,
            m2_kg: cfg.m2_kg,
            m3_kg: cfg.m3_kg,
            m_total_kg: cfg.m_total_kg,
            max_torque_nm: cfg.curve.peak_torque_nm(),
            friction_torque_nm: cfg.friction_torque_nm,
            gear_ratio: cfg.gear_ratio,
            shift_speed_m_s: out.shift_speed_m_s(),
            battery_limited_from_m_s: crate::model::battery_limited_from(cfg),
            max_grade_percent: grades[0],
            max_grade_100kmh_percent: grades[1],
            vmax_continuous_m_s: cfg.continuous_power_w.map(|p| crate::model::sustained_top_speed(cfg, p)),
            motor1: cfg.second().map(|b| [b.gear_ratio, b.curve.peak_torque_nm(), b.p_n_w]),
            cycles: CycleSlots::default(),
        }
    }

    /// Metrics with nothing reached and every quantity 0 (filled in with [`Metrics::set`]).
    pub fn blank() -> Self {
        Metrics {
            speed_time_s: [None; MAX_SPEED_TARGETS],
            distance_time_s: [None; MAX_DISTANCE_TARGETS],
            distance_speed_m_s: [None; MAX_DISTANCE_TARGETS],
            vmax_m_s: 0.0,
            vmax_limited_by: TopSpeedLimit::Power,
            v_end_m_s: 0.0,
            s_end_m: 0.0,
            v_peak_m_s: 0.0,
            v_cap_m_s: 0.0,
            p_n_w: 0.0,
            m1_kg: 0.0,
            m2_kg: 0.0,
            m3_kg: 0.0,
            m_total_kg: 0.0,
            max_torque_nm: 0.0,
            friction_torque_nm: 0.0,
            gear_ratio: 0.0,
            shift_speed_m_s: None,
            battery_limited_from_m_s: None,
            max_grade_percent: None,
            max_grade_100kmh_percent: None,
            vmax_continuous_m_s: None,
            motor1: None,
            cycles: CycleSlots::default(),
        }
    }

    /// Set a value (the inverse of [`Metrics::value`]; a cycle metric creates its cycle).
    pub fn set(&mut self, id: MetricId, x: Option<f64>) {
        let f = x.unwrap_or(f64::NAN);
        match id {
            MetricId::SpeedTime(j) => self.speed_time_s[j] = x,
            MetricId::DistanceTime(j) => self.distance_time_s[j] = x,
            MetricId::DistanceSpeed(j) => self.distance_speed_m_s[j] = x,
            MetricId::Vmax => self.vmax_m_s = f,
            MetricId::VEnd => self.v_end_m_s = f,
            MetricId::SEnd => self.s_end_m = f,
            MetricId::VPeak => self.v_peak_m_s = f,
            MetricId::VCap => self.v_cap_m_s = f,
            MetricId::PN => self.p_n_w = f,
            MetricId::M1 => self.m1_kg = f,
            MetricId::M2 => self.m2_kg = f,
            MetricId::M3 => self.m3_kg = f,
            MetricId::MTotal => self.m_total_kg = f,
            MetricId::MaxTorque => self.max_torque_nm = f,
            MetricId::FrictionTorque => self.friction_torque_nm = f,
            MetricId::GearRatio => self.gear_ratio = f,
            MetricId::ShiftSpeed => self.shift_speed_m_s = x,
            MetricId::BatteryLimitedFrom => self.battery_limited_from_m_s = x,
            MetricId::MaxGrade => self.max_grade_percent = x,
            MetricId::MaxGrade100 => self.max_grade_100kmh_percent = x,
            MetricId::VmaxContinuous => self.vmax_continuous_m_s = x,
            MetricId::Motor1GearRatio | MetricId::Motor1MaxTorque | MetricId::Motor1Power => {
                let j = match id {
                    MetricId::Motor1GearRatio => 0,
                    MetricId::Motor1MaxTorque => 1,
                    _ => 2,
                };
                match x {
                    Some(v) => self.motor1.get_or_insert([f64::NAN; 3])[j] = v,
                    None => self.motor1 = None,
                }
            }
            // Derived from the cycles' own metrics, which are set on their own.
            MetricId::EpaCombinedWall { .. } | MetricId::EpaLabelRange { .. } | MetricId::Elasticity { .. } => {}
            MetricId::Cycle(j, q) => {
                let c = self.cycles[j].get_or_insert_with(CycleMetrics::default);
                match q {
                    CycleQuantity::Energy => c.wh = f,
                    CycleQuantity::Consumption => c.wh_per_km = f,
                    CycleQuantity::Missed => c.miss_s = f,
                    CycleQuantity::Regen => c.regen_wh = f,
                    CycleQuantity::Range => c.range_km = x,
                    CycleQuantity::RangeEstimate => c.range_estimate_km = x,
                    CycleQuantity::PeakCurrent => c.peak_current_a = x,
                    CycleQuantity::MinVoltage => c.min_voltage_v = x,
                    CycleQuantity::WallConsumption => c.wall_wh_per_km = f,
                    CycleQuantity::GearShare(k) => c.gear_share[k] = f,
                    CycleQuantity::FrontShare => c.front_share = f,
                }
            }
        }
    }

    /// The value, or `None` where an event was not reached.
    pub fn value(&self, id: MetricId) -> Option<f64> {
        match id {
            MetricId::SpeedTime(j) => self.speed_time_s[j],
            MetricId::DistanceTime(j) => self.distance_time_s[j],
            MetricId::DistanceSpeed(j) => self.distance_speed_m_s[j],
            MetricId::Vmax => Some(self.vmax_m_s),
            MetricId::VEnd => Some(self.v_end_m_s),
            MetricId::SEnd => Some(self.s_end_m),
            MetricId::VPeak => Some(self.v_peak_m_s),
            MetricId::VCap => Some(self.v_cap_m_s),
            MetricId::PN => Some(self.p_n_w),
            MetricId::M1 => Some(self.m1_kg),
            MetricId::M2 => Some(self.m2_kg),
            MetricId::M3 => Some(self.m3_kg),
            MetricId::MTotal => Some(self.m_total_kg),
            MetricId::MaxTorque => Some(self.max_torque_nm),
            MetricId::FrictionTorque => Some(self.friction_torque_nm),
            MetricId::GearRatio => Some(self.gear_ratio),
            MetricId::ShiftSpeed => self.shift_speed_m_s,
            MetricId::BatteryLimitedFrom => self.battery_limited_from_m_s,
            MetricId::MaxGrade => self.max_grade_percent,
            MetricId::MaxGrade100 => self.max_grade_100kmh_percent,
            MetricId::VmaxContinuous => self.vmax_continuous_m_s,
            MetricId::Motor1GearRatio => self.motor1.map(|m| m[0]),
            MetricId::Motor1MaxTorque => self.motor1.map(|m| m[1]),
            MetricId::Motor1Power => self.motor1.map(|m| m[2]),
            MetricId::Elasticity { lo, hi } => Some(self.speed_time_s[hi]? - self.speed_time_s[lo]?),
            MetricId::EpaCombinedWall { udds, hwfet } => {
                let (u, h) = (self.cycles[udds]?, self.cycles[hwfet]?);
                Some(epa_combined(u.wall_wh_per_km, h.wall_wh_per_km))
            }
            MetricId::EpaLabelRange { udds, hwfet } => {
                let (u, h) = (self.cycles[udds]?, self.cycles[hwfet]?);
                Some(epa_range(u.range_km?, h.range_km?))
            }
            MetricId::Cycle(j, q) => self.cycles[j].and_then(|c| match q {
                CycleQuantity::Energy => Some(c.wh),
                CycleQuantity::Consumption => Some(c.wh_per_km),
                CycleQuantity::Missed => Some(c.miss_s),
                CycleQuantity::Regen => Some(c.regen_wh),
                CycleQuantity::Range => c.range_km,
                CycleQuantity::RangeEstimate => c.range_estimate_km,
                CycleQuantity::PeakCurrent => c.peak_current_a,
                CycleQuantity::MinVoltage => c.min_voltage_v,
                CycleQuantity::WallConsumption => Some(c.wall_wh_per_km),
                CycleQuantity::GearShare(k) => c.gear_share.get(k).copied(),
                CycleQuantity::FrontShare => Some(c.front_share),
            }),
        }
    }

    /// The value with the documented penalty for events not reached: a missed speed target
    /// counts as `t_end + 10 s per m/s` between the target and the peak speed; a missed
    /// distance `t_end + 0.1 s per m` short of it; the speed at a missed distance is the
    /// speed at `t_end`. Finite, and growing with the shortfall, so Nelder–Mead is steered
    /// back towards designs that reach it.
    ///
    /// A cycle the car did not follow never looks better than one it did: its consumption
    /// and energy count as at least [`MISSED_CYCLE_WH_PER_KM`] (plus a term in the missed
    /// time), its range as at most 0 km (less the missed time).
    pub fn penalised(&self, id: MetricId, settings: &SimSettings) -> f64 {
        if let MetricId::Cycle(j, q) = id
            && let Some(c) = self.cycles[j].filter(|c| c.miss_s > 0.0)
        {
            let km = if c.wh_per_km != 0.0 { c.wh / c.wh_per_km } else { 0.0 };
            let floor = MISSED_CYCLE_WH_PER_KM + PENALTY_WH_PER_KM_PER_MISSED_S * c.miss_s;
            match q {
                CycleQuantity::Consumption => return c.wh_per_km.max(floor),
                CycleQuantity::WallConsumption => return c.wall_wh_per_km.max(floor),
                CycleQuantity::Energy => return c.wh.max(floor * km),
                CycleQuantity::Range | CycleQuantity::RangeEstimate => return -c.miss_s,
                _ => {}
            }
        }
        // The label figures from their cycles' penalised values (a missed cycle counts as
        // above).
        match id {
            // 120 km/h not reached: its penalty, less the time to 80 km/h where that was reached.
            MetricId::Elasticity { lo, hi } => {
                return self.penalised(MetricId::SpeedTime(hi), settings) - self.speed_time_s[lo].unwrap_or(0.0);
            }
            MetricId::EpaCombinedWall { udds, hwfet } => {
                let q = CycleQuantity::WallConsumption;
                return epa_combined(
                    self.penalised(MetricId::Cycle(udds, q), settings),
                    self.penalised(MetricId::Cycle(hwfet, q), settings),
                );
            }
            MetricId::EpaLabelRange { udds, hwfet } => {
                let q = CycleQuantity::Range;
                return epa_range(
                    self.penalised(MetricId::Cycle(udds, q), settings),
                    self.penalised(MetricId::Cycle(hwfet, q), settings),
                );
            }
            _ => {}
        }
        if let Some(x) = self.value(id) {
            return x;
        }
        match id {
            MetricId::SpeedTime(j) => {
                let miss = (settings.speed_targets_m_s[j] - self.v_peak_m_s).max(0.0);
                settings.t_end_s + PENALTY_S_PER_M_S * miss
            }
            MetricId::DistanceTime(j) => {
                let miss = (settings.distance_targets_m[j] - self.s_end_m).max(0.0);
                settings.t_end_s + PENALTY_S_PER_M * miss
            }
            // No range (no usable energy given, or no net consumption): none to count.
            MetricId::Cycle(..) => 0.0,
            // No shift: the car stayed in first gear all the way (its cap is the first gear's).
            MetricId::ShiftSpeed => self.v_peak_m_s,
            // Never battery-limited: from above the speed cap.
            MetricId::BatteryLimitedFrom => self.v_cap_m_s,
            // 100 km/h not reached: no grade can be held there (the flat is the first).
            MetricId::MaxGrade | MetricId::MaxGrade100 => -100.0,
            MetricId::VmaxContinuous => 0.0,
            _ => self.v_end_m_s,
        }
    }
}

/// The label's combined consumption from the unadjusted city (UDDS) and highway (HWFET)
/// figures: `(0.55 city + 0.45 highway) / 0.7`.
pub fn epa_combined(city: f64, highway: f64) -> f64 {
    (EPA_CITY_SHARE * city + (1.0 - EPA_CITY_SHARE) * highway) / EPA_ADJUSTMENT
}

/// The label's range from the unadjusted city and highway ranges:
/// `0.7 (0.55 city + 0.45 highway)`.
pub fn epa_range(city: f64, highway: f64) -> f64 {
    EPA_ADJUSTMENT * (EPA_CITY_SHARE * city + (1.0 - EPA_CITY_SHARE) * highway)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::energy::CycleMetrics;

    /// A grid holds one per cell: the cycles' slots stay out of line.
    #[test]
    fn metrics_stay_small() {
        let size = std::mem::size_of::<Metrics>();
        assert!(size <= 448, "Metrics is {size} bytes");
        let mut m = Metrics::blank();
        assert_eq!(m.cycles[MAX_CYCLES - 1], None);
        assert_eq!(m.cycles.iter().count(), MAX_CYCLES);
        assert!(m.cycles.get_mut(1).is_none());
        let blank = m.clone();
        m.cycles[1] = None;
        assert_eq!(m, blank, "slots made empty equal slots never made");
        m.cycles[1] = Some(CycleMetrics::default());
        assert_eq!(m.cycles.iter().flatten().count(), 1);
        assert_ne!(m, blank);
        assert_eq!(m.clone(), m);
    }

    fn with_cycle(wh_per_km: f64, miss_s: f64, range_km: Option<f64>) -> Metrics {
        let mut m = Metrics::blank();
        m.cycles[0] =
            Some(CycleMetrics { wh: wh_per_km * 23.0, wh_per_km, miss_s, range_km, ..CycleMetrics::default() });
        m
    }

    /// A cycle the car cannot follow (here one that comes out at −29 Wh/km, as a car too weak
    /// for the trace's climbs does) never scores better than any driven one, and more missed
    /// time scores worse.
    #[test]
    fn a_missed_cycle_never_scores_better_than_a_driven_one() {
        let s = SimSettings::paper(30.0);
        let c = |q| MetricId::Cycle(0, q);
        let driven = with_cycle(400.0, 0.0, Some(70.0));
        let missed = with_cycle(-29.0, 0.5, None);
        let missed_more = with_cycle(-29.0, 50.0, None);
        for q in [CycleQuantity::Consumption, CycleQuantity::Energy] {
            assert!(missed.penalised(c(q), &s) > driven.penalised(c(q), &s), "{q:?}");
            assert!(missed_more.penalised(c(q), &s) > missed.penalised(c(q), &s), "{q:?}");
        }
        assert!(missed.penalised(c(CycleQuantity::Range), &s) < 0.0);
        assert!(missed_more.penalised(c(CycleQuantity::Range), &s) < missed.penalised(c(CycleQuantity::Range), &s));
        // The grid's value stays what the model computed.
        assert_eq!(missed.value(c(CycleQuantity::Consumption)), Some(-29.0));
        assert_eq!(driven.penalised(c(CycleQuantity::Consumption), &s), 400.0);
    }
}
