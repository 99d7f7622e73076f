//! Performance indexes of one run and their names (docs/model.md, sections 5 and 8).
//!
//! A metric is addressed by a [`MetricId`] resolved once from its name when a scan is
//! validated; evaluation never looks names up. "Not reached" is `None`, never a number;
//! objectives turn it into a documented finite penalty ([`Metrics::penalised`]).

use crate::model::energy::CycleMetrics;
use crate::model::registry::MAX_MOTORS;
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

/// The metrics, one row each, in output order within their gate (a grid's columns, the
/// Python result keys and every table follow it): `Variant: field kind, "name", "label"
/// ["unit"], gate, drawn, run, |r| computation [, missed |m| penalty]`.
///
/// - `kind`: `f64` (always a value) or `opt` (`None`: not reached, not given).
/// - `gate`: the feature of the scan that adds the metric ([`Gate`]).
/// - `drawn`: `map` where a scan draws its map by default, `hide` where another map or an
///   axis shows it already.
/// - `run`: `full` where the metric needs the run to go on to `t_end`, else `any`.
/// - the computation reads a [`Run`] (the configuration, its outcome, the top speed and
///   grades); `missed` is what an objective counts where the value is `None` (the speed at
///   `t_end` where it gives none).
///
/// Adding a metric is one row here (and, for a new quantity of the model, its computation
/// there): the enum variant, the [`Metrics`] field, its name, label, unit, gating, map
/// choice, value, set and penalty all come from the row.
macro_rules! scalar_metrics {
    ($( $(#[$doc:meta])* $id:ident: $field:ident $kind:ident, $name:literal, $text:literal [$unit:literal],
        $gate:ident, $drawn:ident, $run:ident, |$r:ident| $compute:expr $(, missed |$m:ident| $miss:expr)?; )*) => {
        /// Which quantity a metric name refers to: a target's event (per target), a scalar
        /// row of [`scalar_metrics!`], a derived index, or a drive cycle's quantity (per
        /// cycle, [`cycle_metrics!`]).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum MetricId {
            /// Time to speed target j [s] (j = 0: `t100_s`).
            SpeedTime(usize),
            /// Time to distance target j [s] (j = 0: `t_quarter_s`).
            DistanceTime(usize),
            /// Speed at distance target j [m/s] (j = 0: `v_quarter_m_s`).
            DistanceSpeed(usize),
            $( $(#[$doc])* $id, )*
            /// 80–120 km/h elasticity [s]: the times of speed targets `hi` (120 km/h) and `lo`
            /// (80 km/h) of the full-throttle run, apart.
            Elasticity { lo: usize, hi: usize },
            /// A quantity of motor k of a `[[motors]]` file beyond the first (`motor<k>_…`).
            Motor(usize, MotorQuantity),
            /// A quantity of drive cycle j.
            Cycle(usize, CycleQuantity),
            /// The EPA label's combined consumption at the wall [Wh/km], from the UDDS and
            /// HWFET cycles (their indexes): `(0.55 udds + 0.45 hwfet) / 0.7`.
            EpaCombinedWall { udds: usize, hwfet: usize },
            /// The EPA label's range [km]: `0.7 (0.55 R_udds + 0.45 R_hwfet)`.
            EpaLabelRange { udds: usize, hwfet: usize },
        }

        /// All metrics of one configuration.
        #[derive(Debug, Clone, PartialEq)]
        pub struct Metrics {
            pub speed_time_s: [Option<f64>; MAX_SPEED_TARGETS],
            pub distance_time_s: [Option<f64>; MAX_DISTANCE_TARGETS],
            pub distance_speed_m_s: [Option<f64>; MAX_DISTANCE_TARGETS],
            pub vmax_limited_by: TopSpeedLimit,
            $( $(#[$doc])* pub $field: metric_kind!(type $kind), )*
            /// Motors 1 and up: each [`MotorQuantity`] (`None` where the car has no such motor).
            pub motors: [[Option<f64>; MOTOR_ROWS.len()]; MAX_MOTORS - 1],
            /// Per drive cycle of the scan, in its order (`None` past the last).
            pub cycles: CycleSlots,
        }

        /// The scalar rows, in output order.
        pub const SCALAR_ROWS: &[MetricRow] = &[$(
            MetricRow {
                id: MetricId::$id,
                name: $name,
                label: concat!($text, " [", $unit, "]"),
                unit: $unit,
                gate: Gate::$gate,
                drawn: metric_kind!(drawn $drawn),
                full_run: metric_kind!(run $run),
            },
        )*];

        impl Metrics {
            /// Every scalar computed from the run (the rows' computations).
            fn scalars_of(r: &Run<'_>, out: Metrics) -> Metrics {
                Metrics { $( $field: { let $r = r; $compute }, )* ..out }
            }

            /// Metrics with nothing reached and every quantity 0 (filled in with [`Metrics::set`]).
            pub fn blank() -> Self {
                Metrics {
                    speed_time_s: [None; MAX_SPEED_TARGETS],
                    distance_time_s: [None; MAX_DISTANCE_TARGETS],
                    distance_speed_m_s: [None; MAX_DISTANCE_TARGETS],
                    vmax_limited_by: TopSpeedLimit::Power,
                    $( $field: metric_kind!(zero $kind), )*
                    motors: [[None; MOTOR_ROWS.len()]; MAX_MOTORS - 1],
                    cycles: CycleSlots::default(),
                }
            }

            /// A scalar row's value (`None` outside: not a scalar).
            fn scalar(&self, id: MetricId) -> Option<Option<f64>> {
                match id {
                    $( MetricId::$id => Some(metric_kind!(get $kind, self.$field)), )*
                    _ => None,
                }
            }

            /// Set a scalar row's value; `false` where `id` is not a scalar.
            fn set_scalar(&mut self, id: MetricId, x: Option<f64>) -> bool {
                match id {
                    $( MetricId::$id => { self.$field = metric_kind!(put $kind, x); true } )*
                    _ => false,
                }
            }

            /// A scalar row's penalty where its value is `None` (the rows' `missed`).
            fn scalar_missed(&self, id: MetricId) -> Option<f64> {
                match id {
                    $( $( MetricId::$id => { let $m = self; Some($miss) } )? )*
                    _ => None,
                }
            }
        }
    };
}

/// The per-kind parts of a metric row.
macro_rules! metric_kind {
    (type f64) => { f64 };
    (type opt) => { Option<f64> };
    (zero f64) => { 0.0 };
    (zero opt) => { None };
    (get f64, $e:expr) => { Some($e) };
    (get opt, $e:expr) => { $e };
    (put f64, $x:expr) => { $x.unwrap_or(f64::NAN) };
    (put opt, $x:expr) => { $x };
    (drawn map) => { true };
    (drawn hide) => { false };
    (run any) => { false };
    (run full) => { true };
}

/// What a scalar metric's computation reads: the configuration, the outcome of its
/// full-throttle run, its steady top speed and its grades (from standstill, at 100 km/h).
pub struct Run<'a> {
    pub cfg: &'a Config,
    pub out: &'a Outcome,
    pub vmax_m_s: f64,
    pub grades: [Option<f64>; 2],
}

scalar_metrics! {
    /// Steady top speed [m/s].
    Vmax: vmax_m_s f64, "vmax_m_s", "top speed vmax" ["m/s"], Always, map, any, |r| r.vmax_m_s;
    /// Speed at `t_end` [m/s].
    VEnd: v_end_m_s f64, "v_end_m_s", "speed at t_end" ["m/s"], Always, map, full, |r| r.out.v_end_m_s;
    /// Distance at `t_end` [m].
    SEnd: s_end_m f64, "s_end_m", "distance at t_end" ["m"], Always, map, full, |r| r.out.s_end_m;
    /// Highest speed reached [m/s].
    VPeak: v_peak_m_s f64, "v_peak_m_s", "peak speed" ["m/s"], Always, map, full, |r| r.out.v_peak_m_s;
    /// Speed cap `w_max d_w/(2i)` [m/s].
    VCap: v_cap_m_s f64, "v_cap_m_s", "speed cap" ["m/s"], Always, hide, any, |r| r.cfg.top_speed_cap_m_s();
    /// Rated power of every motor [W].
    PN: p_n_w f64, "p_n_w", "rated power P_N" ["W"], Always, map, any, |r| r.cfg.total_power_w();
    /// Rotor mass [kg].
    M1: m1_kg f64, "m1_kg", "rotor mass m1" ["kg"], Always, hide, any, |r| r.cfg.m1_kg;
    /// Body mass [kg].
    M2: m2_kg f64, "m2_kg", "body mass m2" ["kg"], Always, hide, any, |r| r.cfg.m2_kg;
    /// Rotating mass [kg].
    M3: m3_kg f64, "m3_kg", "rotating mass m3" ["kg"], Always, hide, any, |r| r.cfg.m3_kg;
    /// Total mass [kg].
    MTotal: m_total_kg f64, "m_total_kg", "total mass m" ["kg"], Always, map, any, |r| r.cfg.m_total_kg;
    /// Peak torque [Nm].
    MaxTorque: max_torque_nm f64, "max_torque_nm", "peak torque M_max" ["Nm"], Always, hide, any,
        |r| r.cfg.curve.peak_torque_nm();
    /// Friction torque [Nm].
    FrictionTorque: friction_torque_nm f64, "friction_torque_nm", "friction torque M_mu" ["Nm"], Always, hide, any,
        |r| r.cfg.friction_torque_nm;
    /// Gear ratio [-].
    GearRatio: gear_ratio f64, "gear_ratio", "gear ratio i" ["-"], Always, hide, any, |r| r.cfg.gear_ratio;
    /// Steepest grade held from a standing start [%] (`None`: none).
    MaxGrade: max_grade_percent opt, "max_grade_percent", "steepest grade from standstill" ["%"], Always, map, any,
        |r| r.grades[0], missed |_m| -100.0;
    /// Steepest grade held at 100 km/h [%] (`None`: 100 km/h not reached, so no grade can be
    /// held there).
    MaxGrade100: max_grade_100kmh_percent opt, "max_grade_100kmh_percent", "steepest grade at 100 km/h" ["%"],
        Always, map, any, |r| r.grades[1], missed |_m| -100.0;
    /// Speed at the first upshift [m/s] (multi-speed gearboxes; `None`: no shift, so the car
    /// stayed in first gear all the way: its peak speed counts).
    ShiftSpeed: shift_speed_m_s opt, "shift_speed_m_s", "first upshift speed" ["m/s"], Gears, map, any,
        |r| r.out.shift_speed_m_s(), missed |m| m.v_peak_m_s;
    /// Lowest speed where the battery's discharge limit sets the full-throttle torque [m/s]
    /// (`None`: never, or no limit; counts as the speed cap).
    BatteryLimitedFrom: battery_limited_from_m_s opt, "battery_limited_from_m_s", "battery-limited from" ["m/s"],
        BatteryLimit, map, any, |r| crate::model::battery_limited_from(r.cfg), missed |m| m.v_cap_m_s;
    /// Sustained top speed on the motor's continuous rating [m/s] (`None`: no rating given).
    VmaxContinuous: vmax_continuous_m_s opt, "vmax_continuous_m_s", "sustained top speed on the continuous rating"
        ["m/s"], ContinuousRating, map, any,
        |r| r.cfg.continuous_power_w.map(|p| crate::model::sustained_top_speed(r.cfg, p)), missed |_m| 0.0;
}

/// A scalar metric's row ([`scalar_metrics!`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricRow {
    pub id: MetricId,
    pub name: &'static str,
    /// What a person reads, with the SI unit: `"top speed vmax [m/s]"`.
    pub label: &'static str,
    /// The SI unit (`-` for ratios and shares).
    pub unit: &'static str,
    pub gate: Gate,
    /// Whether a scan draws its map by default.
    pub drawn: bool,
    /// Whether it needs the run to go on to `t_end`.
    pub full_run: bool,
}

/// The feature of a scan that adds a metric. A scan's metrics come out gate by gate in this
/// order: each gate's scalar rows, then its cycle rows per cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Gate {
    /// Every scan.
    Always,
    /// The EPA label: UDDS and HWFET both driven.
    Epa,
    /// A multi-speed gearbox (on either motor).
    Gears,
    /// A battery discharge limit.
    BatteryLimit,
    /// A battery circuit (a nominal voltage or an OCV table).
    Circuit,
    /// Two motors or more.
    Motors,
    /// A continuous rating.
    ContinuousRating,
    /// 80 and 120 km/h among the speed targets, asked for.
    Elasticity,
}

/// Which features a scan has: which gated metrics it carries.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Features {
    /// The one motor's gears (gear shares per gear where more than one).
    pub gears: usize,
    /// Two motors, one of them with a gearbox (the first upshift's speed, no gear shares).
    pub two_motor_gears: bool,
    pub battery_limit: bool,
    pub circuit: bool,
    /// How many motors the car has (1 for a `[motor]` file).
    pub motors: usize,
    pub continuous_rating: bool,
    /// The speed targets of 80 and 120 km/h (`lo`, `hi`), where the scan asks for the
    /// elasticity.
    pub elasticity: Option<(usize, usize)>,
}

impl Gate {
    /// Every gate, in output order.
    pub const ALL: [Gate; 8] = [
        Gate::Always,
        Gate::Epa,
        Gate::Gears,
        Gate::BatteryLimit,
        Gate::Circuit,
        Gate::Motors,
        Gate::ContinuousRating,
        Gate::Elasticity,
    ];
}

impl Features {
    /// Whether the scan carries the metrics of `gate` (the EPA label's: decided by its cycles).
    pub fn has(&self, gate: Gate) -> bool {
        match gate {
            Gate::Always | Gate::Epa => true,
            Gate::Gears => self.gears > 1 || self.two_motor_gears,
            Gate::BatteryLimit => self.battery_limit,
            Gate::Circuit => self.circuit,
            Gate::Motors => self.motors > 1,
            Gate::ContinuousRating => self.continuous_rating,
            Gate::Elasticity => self.elasticity.is_some(),
        }
    }
}

/// A quantity of one motor beyond the first, named `motor<k>_<suffix>` (motor 0's are the
/// car's own `gear_ratio` and `max_torque_nm`; `p_n_w` is every motor's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MotorQuantity {
    GearRatio,
    MaxTorque,
    Power,
}

/// The per-motor metrics, one row each: `(quantity, suffix, what, unit)`, in output order.
pub const MOTOR_ROWS: [(MotorQuantity, &str, &str, &str); 3] = [
    (MotorQuantity::GearRatio, "gear_ratio", "gear ratio", "-"),
    (MotorQuantity::MaxTorque, "max_torque_nm", "peak torque", "Nm"),
    (MotorQuantity::Power, "p_n_w", "rated power", "W"),
];

/// The label of quantity `q` of motor `k` (`motor 1 gear ratio [-]`), made once per process.
fn motor_label(k: usize, q: MotorQuantity) -> &'static str {
    static LABELS: std::sync::OnceLock<Vec<String>> = std::sync::OnceLock::new();
    let labels = LABELS.get_or_init(|| {
        (0..MAX_MOTORS)
            .flat_map(|k| MOTOR_ROWS.iter().map(move |(_, _, what, unit)| format!("motor {k} {what} [{unit}]")))
            .collect()
    });
    &labels[k * MOTOR_ROWS.len() + q as usize]
}

/// The drive-cycle metrics, one row each: `Variant: field kind, "suffix", "label" ["unit"],
/// gate, drawn`. A scan names them `<cycle>_<suffix>`; the field is [`CycleMetrics`]'s.
/// Two quantities are not plain fields and are written out below: the gear shares (one per
/// gear) and nothing else.
macro_rules! cycle_metrics {
    ($( $(#[$doc:meta])* $id:ident: $field:ident $kind:ident, $suffix:literal, $text:literal [$unit:literal],
        $gate:ident, $drawn:ident; )*) => {
        /// What a drive-cycle metric measures.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum CycleQuantity {
            $( $(#[$doc])* $id, )*
            /// Share of the cycle's distance driven in gear k+1 [-] (`<cycle>_gear<k+1>_share`).
            GearShare(usize),
        }

        /// The plain cycle rows, in output order.
        pub const CYCLE_ROWS: &[CycleRow] = &[$(
            CycleRow {
                quantity: CycleQuantity::$id,
                suffix: $suffix,
                label: concat!($text, " [", $unit, "]"),
                gate: Gate::$gate,
                drawn: metric_kind!(drawn $drawn),
            },
        )*];

        /// A cycle's quantity from its metrics.
        fn cycle_value(c: &CycleMetrics, q: CycleQuantity) -> Option<f64> {
            match q {
                $( CycleQuantity::$id => metric_kind!(get $kind, c.$field), )*
                CycleQuantity::GearShare(k) => c.gear_share.get(k).copied(),
            }
        }

        /// Set a cycle's quantity.
        fn set_cycle_value(c: &mut CycleMetrics, q: CycleQuantity, x: Option<f64>) {
            match q {
                $( CycleQuantity::$id => c.$field = metric_kind!(put $kind, x), )*
                CycleQuantity::GearShare(k) => c.gear_share[k] = x.unwrap_or(f64::NAN),
            }
        }
    };
}

cycle_metrics! {
    /// Net battery energy [Wh].
    Energy: wh f64, "wh", "cycle energy" ["Wh"], Always, hide;
    /// Consumption [Wh/km].
    Consumption: wh_per_km f64, "wh_per_km", "cycle consumption" ["Wh/km"], Always, map;
    /// Time the car could not follow the trace [s].
    Missed: miss_s f64, "miss_s", "time the trace is missed" ["s"], Always, map;
    /// Energy returned to the battery [Wh].
    Regen: regen_wh f64, "regen_wh", "regenerated energy" ["Wh"], Always, hide;
    /// Range to the reserve, driving the cycle repeatedly from full [km].
    Range: range_km opt, "range_km", "range to reserve, repeated cycles" ["km"], Always, map;
    /// Usable energy over the one cycle's consumption [km].
    RangeEstimate: range_estimate_km opt, "range_estimate_km", "usable energy / consumption" ["km"], Always, hide;
    /// Consumption at the wall, charger included [Wh/km].
    WallConsumption: wall_wh_per_km f64, "wall_wh_per_km", "consumption at the wall" ["Wh/km"], Always, hide;
    /// With a battery circuit: the highest discharge current [A].
    PeakCurrent: peak_current_a opt, "peak_current_a", "peak battery current" ["A"], Circuit, map;
    /// With a battery circuit: the lowest terminal voltage [V].
    MinVoltage: min_voltage_v opt, "min_voltage_v", "lowest terminal voltage" ["V"], Circuit, map;
    /// Two motors: the front axle's share of the traction energy at the wheels [-].
    FrontShare: front_share f64, "front_share", "front axle's share of the traction energy" ["-"], Motors, map;
}

/// A drive-cycle metric's row ([`cycle_metrics!`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRow {
    pub quantity: CycleQuantity,
    pub suffix: &'static str,
    pub label: &'static str,
    pub gate: Gate,
    pub drawn: bool,
}

/// The gear shares' label (one row per gear, after the [`Gate::Gears`] scalars).
const GEAR_SHARE_LABEL: &str = "share of the cycle distance in this gear [-]";

impl MetricId {
    /// Whether a scan draws the metric's map by default (`scan.maps` left out): the rows'
    /// `drawn` (the masses and friction the couplings derive, the speed cap, the axes' own
    /// values and the cycle quantities another map repeats are left out).
    pub fn drawn_by_default(self) -> bool {
        match self {
            MetricId::Cycle(_, CycleQuantity::GearShare(_)) => true,
            // The motors' ratios, torques and powers are axes or inputs of the scan.
            MetricId::Motor(..) => false,
            MetricId::Cycle(_, q) => CYCLE_ROWS.iter().find(|r| r.quantity == q).is_none_or(|r| r.drawn),
            id => SCALAR_ROWS.iter().find(|r| r.id == id).is_none_or(|r| r.drawn),
        }
    }

    /// Whether the metric needs the run to go on to `t_end`.
    pub fn needs_full_run(self) -> bool {
        SCALAR_ROWS.iter().any(|r| r.id == self && r.full_run)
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

    /// Every metric of a scan with these targets, cycles and features, in output order:
    /// the targets' events (`speed_names[j]` names speed target j+1, `distance_names[j]`
    /// (time, speed) distance target j+1), then gate by gate ([`Gate`]) its scalar rows and
    /// its cycle rows per cycle.
    pub fn new(
        speed_names: &[String],
        distance_names: &[(String, Option<String>)],
        cycle_names: &[String],
        features: &Features,
    ) -> Self {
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
        let find = |n: &str| cycle_names.iter().position(|c| c == n);
        for gate in Gate::ALL.into_iter().filter(|g| features.has(*g)) {
            for r in SCALAR_ROWS.iter().filter(|r| r.gate == gate) {
                e.push((r.name.into(), r.id, r.label));
            }
            match gate {
                Gate::Epa => {
                    if let (Some(udds), Some(hwfet)) = (find("udds"), find("hwfet")) {
                        e.push((
                            "epa_combined_wall_wh_per_km".into(),
                            MetricId::EpaCombinedWall { udds, hwfet },
                            "EPA label consumption at the wall [Wh/km]",
                        ));
                        e.push((
                            "epa_label_range_km".into(),
                            MetricId::EpaLabelRange { udds, hwfet },
                            "EPA label range [km]",
                        ));
                    }
                }
                Gate::Motors => {
                    for k in 1..features.motors.min(MAX_MOTORS) {
                        for (q, suffix, _, _) in MOTOR_ROWS {
                            e.push((format!("motor{k}_{suffix}"), MetricId::Motor(k, q), motor_label(k, q)));
                        }
                    }
                }
                Gate::Elasticity => {
                    if let Some((lo, hi)) = features.elasticity {
                        e.push(("t80_120_s".into(), MetricId::Elasticity { lo, hi }, "80-120 km/h elasticity [s]"));
                    }
                }
                _ => {}
            }
            for (j, c) in cycle_names.iter().enumerate() {
                for r in CYCLE_ROWS.iter().filter(|r| r.gate == gate) {
                    e.push((format!("{c}_{}", r.suffix), MetricId::Cycle(j, r.quantity), r.label));
                }
                if gate == Gate::Gears && features.gears > 1 {
                    for k in 0..features.gears.min(crate::model::MAX_GEARS) {
                        e.push((
                            format!("{c}_gear{}_share", k + 1),
                            MetricId::Cycle(j, CycleQuantity::GearShare(k)),
                            GEAR_SHARE_LABEL,
                        ));
                    }
                }
            }
        }
        MetricNames { entries: e }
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
        let mut motors = [[None; MOTOR_ROWS.len()]; MAX_MOTORS - 1];
        if let Some(b) = cfg.second() {
            motors[0] = [Some(b.gear_ratio), Some(b.curve.peak_torque_nm()), Some(b.p_n_w)];
        }
        let events = Metrics {
            motors,
            speed_time_s: out.speed_events_s(),
            distance_time_s: dt,
            distance_speed_m_s: dv,
            vmax_limited_by: lim,
            ..Metrics::blank()
        };
        Metrics::scalars_of(&Run { cfg, out, vmax_m_s, grades }, events)
    }

    /// Set a value (the inverse of [`Metrics::value`]; a cycle metric creates its cycle).
    pub fn set(&mut self, id: MetricId, x: Option<f64>) {
        if self.set_scalar(id, x) {
            return;
        }
        match id {
            MetricId::SpeedTime(j) => self.speed_time_s[j] = x,
            MetricId::DistanceTime(j) => self.distance_time_s[j] = x,
            MetricId::DistanceSpeed(j) => self.distance_speed_m_s[j] = x,
            MetricId::Cycle(j, q) => set_cycle_value(self.cycles[j].get_or_insert_with(CycleMetrics::default), q, x),
            MetricId::Motor(k, q) => {
                if let Some(m) = k.checked_sub(1).and_then(|i| self.motors.get_mut(i)) {
                    m[q as usize] = x;
                }
            }
            // Derived from the other metrics, which are set on their own (the scalars above).
            _ => {}
        }
    }

    /// The value, or `None` where an event was not reached.
    pub fn value(&self, id: MetricId) -> Option<f64> {
        if let Some(v) = self.scalar(id) {
            return v;
        }
        match id {
            MetricId::SpeedTime(j) => self.speed_time_s[j],
            MetricId::DistanceTime(j) => self.distance_time_s[j],
            MetricId::DistanceSpeed(j) => self.distance_speed_m_s[j],
            MetricId::Elasticity { lo, hi } => Some(self.speed_time_s[hi]? - self.speed_time_s[lo]?),
            MetricId::EpaCombinedWall { udds, hwfet } => {
                let (u, h) = (self.cycles[udds]?, self.cycles[hwfet]?);
                Some(epa_combined(u.wall_wh_per_km, h.wall_wh_per_km))
            }
            MetricId::EpaLabelRange { udds, hwfet } => {
                let (u, h) = (self.cycles[udds]?, self.cycles[hwfet]?);
                Some(epa_range(u.range_km?, h.range_km?))
            }
            MetricId::Cycle(j, q) => self.cycles[j].and_then(|c| cycle_value(&c, q)),
            MetricId::Motor(k, q) => self.motors.get(k.checked_sub(1)?)?[q as usize],
            // Every scalar is answered above.
            _ => None,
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
            // A scalar's own penalty where its row gives one, else the speed at t_end.
            id => self.scalar_missed(id).unwrap_or(self.v_end_m_s),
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
