//! Physical inputs of one design, as a scan file states them ([`Design`]), and their
//! validation and resolution into a [`Config`] (docs/model.md, sections 1–3).
//!
//! Validation lives here, in one place: every number is checked (finite, in range) and
//! every error names the key and the value. Numeric keys a grid axis, a design variable or a
//! `--set` can change are listed in [`ParamPath`].

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::curve::TableError;
use super::energy::{BatteryParams, Energy, LossParams, NO_REGEN_LIMIT_W};
use super::{Config, Curve, MAX_GEARS, TorqueTable, Traction, ZoneCurve};

/// A value that failed validation: which key, which value, why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key} = {value}: {reason}")]
pub struct ParamError {
    pub key: String,
    pub value: String,
    pub reason: String,
}

fn err(key: &str, value: impl std::fmt::Display, reason: &str) -> ParamError {
    ParamError { key: key.to_string(), value: value.to_string(), reason: reason.to_string() }
}

fn positive(key: &str, v: f64) -> Result<f64, ParamError> {
    if !v.is_finite() {
        return Err(err(key, v, "must be a finite number"));
    }
    if v <= 0.0 {
        return Err(err(key, v, "must be > 0"));
    }
    Ok(v)
}

fn non_negative(key: &str, v: f64) -> Result<f64, ParamError> {
    if !v.is_finite() {
        return Err(err(key, v, "must be a finite number"));
    }
    if v < 0.0 {
        return Err(err(key, v, "must be >= 0"));
    }
    Ok(v)
}

fn finite(key: &str, v: f64) -> Result<f64, ParamError> {
    if !v.is_finite() {
        return Err(err(key, v, "must be a finite number"));
    }
    Ok(v)
}

fn default_air_density() -> f64 {
    1.225
}
fn default_gravity() -> f64 {
    9.81
}
fn default_efficiency() -> f64 {
    0.97
}
fn default_rolling_speed() -> f64 {
    1.0 / 161.0
}

/// Pound-force in newtons.
pub const LBF_N: f64 = 4.4482216152605;

/// `[vehicle.road_load]`: coast-down coefficients, in SI or as the EPA publishes its target
/// coefficients (lbf, lbf/mph, lbf/mph²); not both forms.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadLoad {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_n: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b_n_per_m_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub c_n_per_m2_s2: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_lbf: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b_lbf_per_mph: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub c_lbf_per_mph2: Option<f64>,
}

impl RoadLoad {
    /// `(A [N], B [N·s/m], C [N·s²/m²])`.
    fn resolve(&self) -> Result<(f64, f64, f64), ParamError> {
        let si = [self.a_n, self.b_n_per_m_s, self.c_n_per_m2_s2];
        let us = [self.a_lbf, self.b_lbf_per_mph, self.c_lbf_per_mph2];
        let k = "vehicle.road_load";
        match (si.iter().any(Option::is_some), us.iter().any(Option::is_some)) {
            (true, true) => Err(err(
                k,
                "SI and lbf keys",
                "give a_n, b_n_per_m_s, c_n_per_m2_s2 or a_lbf, b_lbf_per_mph, c_lbf_per_mph2, not both",
            )),
            (false, false) => Err(err(k, "(empty)", "give a_n, b_n_per_m_s, c_n_per_m2_s2 (or the lbf forms)")),
            (true, false) => {
                let need = |name: &str, v: Option<f64>| match v {
                    Some(x) => non_negative(&format!("{k}.{name}"), x),
                    None => {
                        Err(err(&format!("{k}.{name}"), "(missing)", "the SI road load needs all three coefficients"))
                    }
                };
                Ok((need("a_n", si[0])?, need("b_n_per_m_s", si[1])?, need("c_n_per_m2_s2", si[2])?))
            }
            (false, true) => {
                let need = |name: &str, v: Option<f64>| match v {
                    Some(x) => non_negative(&format!("{k}.{name}"), x),
                    None => {
                        Err(err(&format!("{k}.{name}"), "(missing)", "the lbf road load needs all three coefficients"))
                    }
                };
                let mph = crate::model::MPH_M_S;
                Ok((
                    need("a_lbf", us[0])? * LBF_N,
                    need("b_lbf_per_mph", us[1])? * LBF_N / mph,
                    need("c_lbf_per_mph2", us[2])? * LBF_N / (mph * mph),
                ))
            }
        }
    }
}

/// The wheel diameter of an ISO metric tyre size such as `215/55R17` (also `215/55 R17`,
/// `215/55ZR17`) [m].
pub fn tyre_diameter_m(size: &str) -> Result<f64, ParamError> {
    let bad = || {
        err(
            "vehicle.tyre",
            format!("{size:?}"),
            "expected an ISO metric size such as \"215/55R17\" (width mm / aspect % R rim inches)",
        )
    };
    // No allocation on success: resolve() calls this per evaluation.
    let t = size.trim();
    let (width, rest) = t.split_once('/').ok_or_else(bad)?;
    let r = rest.find(['R', 'r']).ok_or_else(bad)?;
    let aspect = rest[..r].trim().trim_end_matches(['Z', 'z']).trim();
    let rim = rest[r + 1..].trim();
    let num = |x: &str| x.parse::<f64>().ok().filter(|v| v.is_finite() && *v > 0.0);
    let (w, a, d) = (num(width.trim()).ok_or_else(bad)?, num(aspect).ok_or_else(bad)?, num(rim).ok_or_else(bad)?);
    if !(100.0..=500.0).contains(&w) || !(10.0..=100.0).contains(&a) || !(8.0..=30.0).contains(&d) {
        return Err(bad());
    }
    Ok(d * 0.0254 + 2.0 * w / 1000.0 * a / 100.0)
}

/// `[vehicle]`: body, drive train and environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    /// Gear ratio `i` [-] of a single-speed drive (or give `gear_ratios`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gear_ratio: Option<f64>,
    /// Ratios of a multi-speed gearbox, first gear first, strictly decreasing (at most
    /// [`MAX_GEARS`]); replaces `gear_ratio`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gear_ratios: Option<Vec<f64>>,
    /// Time of one upshift, during which no torque reaches the wheels [s].
    #[serde(default)]
    pub shift_time_s: f64,
    /// Mass each gear beyond the first adds to the body mass `m2` [kg].
    #[serde(default)]
    pub gearbox_mass_kg_per_extra_gear: f64,
    /// Body + driver `m2` [kg]; the base mass `m_base` when a body-mass coupling is set.
    pub body_mass_kg: f64,
    /// Rotating parts as an equivalent mass `m3 = Σ m_i r_i² / r_w²` [kg].
    pub rotating_mass_kg: f64,
    /// Rotor inertia `J1` [kg·m²]; leave out when a rotor-inertia coupling sets it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotor_inertia_kg_m2: Option<f64>,
    /// Drag coefficient `Cd` (or give `road_load`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drag_coefficient: Option<f64>,
    /// Frontal area `A` [m²] (or give `road_load`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frontal_area_m2: Option<f64>,
    /// Wheel diameter `d_w` [m] (or give `tyre`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wheel_diameter_m: Option<f64>,
    /// ISO metric tyre size, e.g. `"215/55R17"`: the wheel diameter is
    /// `rim · 25.4 mm + 2 · width · aspect/100`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tyre: Option<String>,
    /// Rolling coefficient `f0` [-] (0.01…0.02 for road tyres; or give `road_load`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rolling_coefficient: Option<f64>,
    /// Speed term of rolling resistance, `F_r = f0 (1 + c v_kmh) m2 g` [1/(km/h)]: the
    /// paper's 1/161 by default; 0 gives the constant coefficient most tools use.
    #[serde(default = "default_rolling_speed")]
    pub rolling_speed_coefficient_per_kmh: f64,
    /// Coast-down road load `F = A + B v + C v²` instead of drag, area and rolling
    /// coefficient.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub road_load: Option<RoadLoad>,
    /// A top-speed limiter [km/h]: the speed cap is the lower of the motor's and this.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub top_speed_kmh: Option<f64>,
    /// Drive efficiency `eta`; friction torque `M_mu = M_max (1 − eta)` unless
    /// `friction_torque_nm` is given.
    #[serde(default = "default_efficiency")]
    pub drive_efficiency: f64,
    /// Friction torque `M_mu` [Nm], given directly (takes precedence over `drive_efficiency`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction_torque_nm: Option<f64>,
    #[serde(default = "default_air_density")]
    pub air_density_kg_m3: f64,
    /// Wind along the direction of travel (tailwind > 0) [m/s].
    #[serde(default)]
    pub wind_speed_m_s: f64,
    /// Road grade [%] (uphill > 0); `alpha = atan(grade/100)`.
    #[serde(default)]
    pub grade_percent: f64,
    #[serde(default = "default_gravity")]
    pub gravity_m_s2: f64,
}

/// Motor families (docs/model.md, section 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MotorKind {
    /// Two zones: constant torque to `w_N`, constant power to `w_max`.
    Pmsm,
    /// Three zones: constant torque to `w_1`, constant power to `w_2`, `1/w²` to `w_max`.
    Induction,
    /// Measured points, linearly interpolated.
    Table,
}

/// `[motor]`: the full-throttle envelope.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorParams {
    pub kind: MotorKind,
    /// Peak torque `M_max` [Nm]. For a table: the peak the table is scaled to (omit to use
    /// the table as measured).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_torque_nm: Option<f64>,
    /// `w_N` (PMSM) or `w_1` (induction) [rad/s]. A PMSM may give `zone_ratio` instead.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_speed_rad_s: Option<f64>,
    /// `w_max / w_N` for a PMSM (the Mini: 3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zone_ratio: Option<f64>,
    /// `w_2`, end of the constant-power zone of an induction motor [rad/s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub constant_power_end_rad_s: Option<f64>,
    /// `w_max` [rad/s]; torque is zero above.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_speed_rad_s: Option<f64>,
    /// `w_max` as a datasheet gives it [rpm] (instead of `max_speed_rad_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_speed_rpm: Option<f64>,
    /// `w_N` / `w_1` as a datasheet gives it [rpm] (instead of `base_speed_rad_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_speed_rpm: Option<f64>,
    /// Peak power [kW]: with `max_torque_nm` it gives the corner speed `w_N = P / M_max`
    /// (instead of a base speed or zone ratio). As a grid axis it stays the power: each
    /// cell's corner speed follows from its own torque.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_power_kw: Option<f64>,
    /// Table points `[[w_rad_s, torque_nm], ...]` inline.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub points: Option<Vec<Vec<f64>>>,
    /// Table points from a CSV file (`w_rad_s,torque_nm` per line, header allowed), relative
    /// to the scan file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// The table once loaded (from `points` or `file`).
    #[serde(skip)]
    pub table: Option<Arc<TorqueTable>>,
    /// Motor + inverter loss model of drive cycles.
    #[serde(default)]
    pub losses: LossParams,
}

/// `[couplings]`: motor-size rules (docs/model.md, section 3), as data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Couplings {
    /// Reference power for the body-mass rule [W].
    #[serde(default)]
    pub reference_power_w: f64,
    /// `m2 = body_mass_kg + body_mass_kg_per_kw · (P_N − P_ref)/1000`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body_mass_kg_per_kw: Option<f64>,
    /// `J1 = rotor_inertia_kg_m2_per_kw · P_N/1000` (paper: 0.05 kg·m² per 100 kW).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotor_inertia_kg_m2_per_kw: Option<f64>,
}

/// Driven axle for the traction limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DriveAxle {
    Front,
    Rear,
}

/// `[traction]`: tyre limit with load transfer (docs/model.md, section 1), off unless `enabled`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TractionParams {
    #[serde(default)]
    pub enabled: bool,
    /// Tyre–road friction coefficient `mu`.
    pub friction_coefficient: f64,
    /// Share of the static weight on the driven axle, `x_static` (0…1).
    pub static_drive_axle_fraction: f64,
    pub cg_height_m: f64,
    pub wheelbase_m: f64,
    pub drive: DriveAxle,
}

/// Everything physical about one design: the inputs of [`Design::resolve`].
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    pub vehicle: VehicleParams,
    pub motor: MotorParams,
    pub couplings: Option<Couplings>,
    pub traction: Option<TractionParams>,
    /// Battery and auxiliaries (drive cycles).
    pub battery: BatteryParams,
}

/// A numeric key that design variables, grid axes and objectives can change per evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ParamPath {
    GearRatio,
    /// `vehicle.gear_ratios[k]`.
    GearRatioN(u8),
    ShiftTime,
    GearboxMass,
    BodyMass,
    RotatingMass,
    RotorInertia,
    DragCoefficient,
    FrontalArea,
    WheelDiameter,
    RollingCoefficient,
    DriveEfficiency,
    FrictionTorque,
    AirDensity,
    WindSpeed,
    GradePercent,
    MaxTorque,
    BaseSpeed,
    ZoneRatio,
    ConstantPowerEnd,
    MaxSpeed,
    TractionFriction,
    TractionStaticFraction,
    TractionCgHeight,
    TractionWheelbase,
    BatteryUsable,
    BatteryRoundTrip,
    BatteryAux,
    BatteryRegenMax,
    LossCopper,
    LossIron,
    LossEddy,
    LossConstant,
    MaxPowerKw,
    MaxSpeedRpm,
    BaseSpeedRpm,
    TopSpeedKmh,
    RollingSpeedCoefficient,
    RoadA,
    RoadB,
    RoadC,
    RoadALbf,
    RoadBLbf,
    RoadCLbf,
}

const PATHS: &[(&str, ParamPath, &str)] = &[
    ("vehicle.gear_ratio", ParamPath::GearRatio, "gear ratio i [-]"),
    ("vehicle.gear_ratios[0]", ParamPath::GearRatioN(0), "first gear ratio i_1 [-]"),
    ("vehicle.gear_ratios[1]", ParamPath::GearRatioN(1), "second gear ratio i_2 [-]"),
    ("vehicle.gear_ratios[2]", ParamPath::GearRatioN(2), "third gear ratio i_3 [-]"),
    ("vehicle.gear_ratios[3]", ParamPath::GearRatioN(3), "fourth gear ratio i_4 [-]"),
    ("vehicle.shift_time_s", ParamPath::ShiftTime, "shift time [s]"),
    ("vehicle.gearbox_mass_kg_per_extra_gear", ParamPath::GearboxMass, "gearbox mass per extra gear [kg]"),
    ("vehicle.body_mass_kg", ParamPath::BodyMass, "body mass m2 [kg]"),
    ("vehicle.rotating_mass_kg", ParamPath::RotatingMass, "rotating mass m3 [kg]"),
    ("vehicle.rotor_inertia_kg_m2", ParamPath::RotorInertia, "rotor inertia J1 [kg m^2]"),
    ("vehicle.drag_coefficient", ParamPath::DragCoefficient, "drag coefficient Cd [-]"),
    ("vehicle.frontal_area_m2", ParamPath::FrontalArea, "frontal area A [m^2]"),
    ("vehicle.wheel_diameter_m", ParamPath::WheelDiameter, "wheel diameter d_w [m]"),
    ("vehicle.rolling_coefficient", ParamPath::RollingCoefficient, "rolling coefficient f0 [-]"),
    ("vehicle.drive_efficiency", ParamPath::DriveEfficiency, "drive efficiency eta [-]"),
    ("vehicle.friction_torque_nm", ParamPath::FrictionTorque, "friction torque M_mu [Nm]"),
    ("vehicle.air_density_kg_m3", ParamPath::AirDensity, "air density rho [kg/m^3]"),
    ("vehicle.wind_speed_m_s", ParamPath::WindSpeed, "wind speed v_w [m/s]"),
    ("vehicle.grade_percent", ParamPath::GradePercent, "grade [%]"),
    ("motor.max_torque_nm", ParamPath::MaxTorque, "peak torque M_max [Nm]"),
    ("motor.base_speed_rad_s", ParamPath::BaseSpeed, "base speed w_N [rad/s]"),
    ("motor.zone_ratio", ParamPath::ZoneRatio, "zone ratio w_max/w_N [-]"),
    ("motor.constant_power_end_rad_s", ParamPath::ConstantPowerEnd, "constant-power end w_2 [rad/s]"),
    ("motor.max_speed_rad_s", ParamPath::MaxSpeed, "max motor speed w_max [rad/s]"),
    ("traction.friction_coefficient", ParamPath::TractionFriction, "tyre friction mu [-]"),
    ("traction.static_drive_axle_fraction", ParamPath::TractionStaticFraction, "driven-axle load share [-]"),
    ("traction.cg_height_m", ParamPath::TractionCgHeight, "CG height h [m]"),
    ("traction.wheelbase_m", ParamPath::TractionWheelbase, "wheelbase L [m]"),
    ("battery.usable_kwh", ParamPath::BatteryUsable, "usable battery energy [kWh]"),
    ("battery.round_trip_efficiency", ParamPath::BatteryRoundTrip, "battery round-trip efficiency [-]"),
    ("battery.aux_power_w", ParamPath::BatteryAux, "auxiliary power [W]"),
    ("battery.regen_max_power_w", ParamPath::BatteryRegenMax, "regeneration limit [W]"),
    ("motor.losses.copper", ParamPath::LossCopper, "copper loss coefficient [-]"),
    ("motor.losses.iron", ParamPath::LossIron, "iron loss coefficient [-]"),
    ("motor.losses.eddy", ParamPath::LossEddy, "eddy loss coefficient [-]"),
    ("motor.losses.constant", ParamPath::LossConstant, "constant loss coefficient [-]"),
    ("motor.max_power_kw", ParamPath::MaxPowerKw, "peak power [kW]"),
    ("motor.max_speed_rpm", ParamPath::MaxSpeedRpm, "max motor speed [rpm]"),
    ("motor.base_speed_rpm", ParamPath::BaseSpeedRpm, "base speed [rpm]"),
    ("vehicle.top_speed_kmh", ParamPath::TopSpeedKmh, "top-speed limiter [km/h]"),
    (
        "vehicle.rolling_speed_coefficient_per_kmh",
        ParamPath::RollingSpeedCoefficient,
        "rolling speed coefficient [1/(km/h)]",
    ),
    ("vehicle.road_load.a_n", ParamPath::RoadA, "road load A [N]"),
    ("vehicle.road_load.b_n_per_m_s", ParamPath::RoadB, "road load B [N s/m]"),
    ("vehicle.road_load.c_n_per_m2_s2", ParamPath::RoadC, "road load C [N s^2/m^2]"),
    ("vehicle.road_load.a_lbf", ParamPath::RoadALbf, "road load A [lbf]"),
    ("vehicle.road_load.b_lbf_per_mph", ParamPath::RoadBLbf, "road load B [lbf/mph]"),
    ("vehicle.road_load.c_lbf_per_mph2", ParamPath::RoadCLbf, "road load C [lbf/mph^2]"),
];

impl ParamPath {
    pub fn parse(path: &str) -> Option<ParamPath> {
        PATHS.iter().find(|p| p.0 == path).map(|p| p.1)
    }

    pub fn all_names() -> Vec<&'static str> {
        PATHS.iter().map(|p| p.0).collect()
    }

    pub fn name(self) -> &'static str {
        PATHS.iter().find(|p| p.1 == self).map(|p| p.0).unwrap_or("?")
    }

    /// Axis label with units, for plots.
    pub fn label(self) -> &'static str {
        PATHS.iter().find(|p| p.1 == self).map(|p| p.2).unwrap_or("?")
    }
}

impl Design {
    /// Current value of a numeric key (`None` where the file leaves it unset).
    pub fn get(&self, p: ParamPath) -> Option<f64> {
        let v = &self.vehicle;
        let m = &self.motor;
        let t = self.traction.as_ref();
        match p {
            ParamPath::GearRatio => v.gear_ratio,
            ParamPath::GearRatioN(k) => v.gear_ratios.as_ref().and_then(|r| r.get(k as usize).copied()),
            ParamPath::ShiftTime => Some(v.shift_time_s),
            ParamPath::GearboxMass => Some(v.gearbox_mass_kg_per_extra_gear),
            ParamPath::BodyMass => Some(v.body_mass_kg),
            ParamPath::RotatingMass => Some(v.rotating_mass_kg),
            ParamPath::RotorInertia => v.rotor_inertia_kg_m2,
            ParamPath::DragCoefficient => v.drag_coefficient,
            ParamPath::FrontalArea => v.frontal_area_m2,
            ParamPath::WheelDiameter => v.wheel_diameter_m,
            ParamPath::RollingCoefficient => v.rolling_coefficient,
            ParamPath::DriveEfficiency => Some(v.drive_efficiency),
            ParamPath::FrictionTorque => v.friction_torque_nm,
            ParamPath::AirDensity => Some(v.air_density_kg_m3),
            ParamPath::WindSpeed => Some(v.wind_speed_m_s),
            ParamPath::GradePercent => Some(v.grade_percent),
            ParamPath::MaxTorque => m.max_torque_nm,
            ParamPath::BaseSpeed => m.base_speed_rad_s,
            ParamPath::ZoneRatio => m.zone_ratio,
            ParamPath::ConstantPowerEnd => m.constant_power_end_rad_s,
            ParamPath::MaxSpeed => m.max_speed_rad_s,
            ParamPath::TractionFriction => t.map(|t| t.friction_coefficient),
            ParamPath::TractionStaticFraction => t.map(|t| t.static_drive_axle_fraction),
            ParamPath::TractionCgHeight => t.map(|t| t.cg_height_m),
            ParamPath::TractionWheelbase => t.map(|t| t.wheelbase_m),
            ParamPath::BatteryUsable => self.battery.usable_kwh,
            ParamPath::BatteryRoundTrip => Some(self.battery.round_trip_efficiency),
            ParamPath::BatteryAux => Some(self.battery.aux_power_w),
            ParamPath::BatteryRegenMax => self.battery.regen_max_power_w,
            ParamPath::LossCopper => Some(m.losses.copper),
            ParamPath::LossIron => Some(m.losses.iron),
            ParamPath::LossEddy => Some(m.losses.eddy),
            ParamPath::LossConstant => Some(m.losses.constant),
            ParamPath::MaxPowerKw => m.max_power_kw,
            ParamPath::MaxSpeedRpm => m.max_speed_rpm,
            ParamPath::BaseSpeedRpm => m.base_speed_rpm,
            ParamPath::TopSpeedKmh => v.top_speed_kmh,
            ParamPath::RollingSpeedCoefficient => Some(v.rolling_speed_coefficient_per_kmh),
            ParamPath::RoadA => v.road_load.as_ref().and_then(|r| r.a_n),
            ParamPath::RoadB => v.road_load.as_ref().and_then(|r| r.b_n_per_m_s),
            ParamPath::RoadC => v.road_load.as_ref().and_then(|r| r.c_n_per_m2_s2),
            ParamPath::RoadALbf => v.road_load.as_ref().and_then(|r| r.a_lbf),
            ParamPath::RoadBLbf => v.road_load.as_ref().and_then(|r| r.b_lbf_per_mph),
            ParamPath::RoadCLbf => v.road_load.as_ref().and_then(|r| r.c_lbf_per_mph2),
        }
    }

    /// Set a numeric key. Traction keys need a `[traction]` section (checked when the scan is
    /// validated); here they are ignored without one.
    pub fn set(&mut self, p: ParamPath, x: f64) {
        let v = &mut self.vehicle;
        let m = &mut self.motor;
        match p {
            ParamPath::GearRatio => v.gear_ratio = Some(x),
            ParamPath::GearRatioN(k) => {
                // An index past the list is refused where the path is validated; here it is
                // left alone.
                if let Some(r) = v.gear_ratios.as_mut().and_then(|r| r.get_mut(k as usize)) {
                    *r = x;
                }
            }
            ParamPath::ShiftTime => v.shift_time_s = x,
            ParamPath::GearboxMass => v.gearbox_mass_kg_per_extra_gear = x,
            ParamPath::BodyMass => v.body_mass_kg = x,
            ParamPath::RotatingMass => v.rotating_mass_kg = x,
            ParamPath::RotorInertia => v.rotor_inertia_kg_m2 = Some(x),
            ParamPath::DragCoefficient => v.drag_coefficient = Some(x),
            ParamPath::FrontalArea => v.frontal_area_m2 = Some(x),
            ParamPath::WheelDiameter => v.wheel_diameter_m = Some(x),
            ParamPath::RollingCoefficient => v.rolling_coefficient = Some(x),
            ParamPath::DriveEfficiency => v.drive_efficiency = x,
            ParamPath::FrictionTorque => v.friction_torque_nm = Some(x),
            ParamPath::AirDensity => v.air_density_kg_m3 = x,
            ParamPath::WindSpeed => v.wind_speed_m_s = x,
            ParamPath::GradePercent => v.grade_percent = x,
            ParamPath::MaxTorque => m.max_torque_nm = Some(x),
            ParamPath::BaseSpeed => m.base_speed_rad_s = Some(x),
            ParamPath::ZoneRatio => m.zone_ratio = Some(x),
            ParamPath::ConstantPowerEnd => m.constant_power_end_rad_s = Some(x),
            ParamPath::MaxSpeed => m.max_speed_rad_s = Some(x),
            ParamPath::BatteryUsable => self.battery.usable_kwh = Some(x),
            ParamPath::BatteryRoundTrip => self.battery.round_trip_efficiency = x,
            ParamPath::BatteryAux => self.battery.aux_power_w = x,
            ParamPath::BatteryRegenMax => self.battery.regen_max_power_w = Some(x),
            ParamPath::LossCopper => m.losses.copper = x,
            ParamPath::LossIron => m.losses.iron = x,
            ParamPath::LossEddy => m.losses.eddy = x,
            ParamPath::LossConstant => m.losses.constant = x,
            ParamPath::MaxPowerKw => m.max_power_kw = Some(x),
            ParamPath::MaxSpeedRpm => m.max_speed_rpm = Some(x),
            ParamPath::BaseSpeedRpm => m.base_speed_rpm = Some(x),
            ParamPath::TopSpeedKmh => v.top_speed_kmh = Some(x),
            ParamPath::RollingSpeedCoefficient => v.rolling_speed_coefficient_per_kmh = x,
            ParamPath::RoadA
            | ParamPath::RoadB
            | ParamPath::RoadC
            | ParamPath::RoadALbf
            | ParamPath::RoadBLbf
            | ParamPath::RoadCLbf => {
                let r = v.road_load.get_or_insert_with(RoadLoad::default);
                match p {
                    ParamPath::RoadA => r.a_n = Some(x),
                    ParamPath::RoadB => r.b_n_per_m_s = Some(x),
                    ParamPath::RoadC => r.c_n_per_m2_s2 = Some(x),
                    ParamPath::RoadALbf => r.a_lbf = Some(x),
                    ParamPath::RoadBLbf => r.b_lbf_per_mph = Some(x),
                    _ => r.c_lbf_per_mph2 = Some(x),
                }
            }
            ParamPath::TractionFriction
            | ParamPath::TractionStaticFraction
            | ParamPath::TractionCgHeight
            | ParamPath::TractionWheelbase => {
                if let Some(t) = self.traction.as_mut() {
                    match p {
                        ParamPath::TractionFriction => t.friction_coefficient = x,
                        ParamPath::TractionStaticFraction => t.static_drive_axle_fraction = x,
                        ParamPath::TractionCgHeight => t.cg_height_m = x,
                        _ => t.wheelbase_m = x,
                    }
                }
            }
        }
    }

    fn curve(&self) -> Result<Curve, ParamError> {
        let m = &self.motor;
        let need = |key: &str, v: Option<f64>| {
            v.ok_or_else(|| err(key, "(missing)", &format!("required for motor.kind = {:?}", m.kind).to_lowercase()))
        };
        match m.kind {
            MotorKind::Pmsm | MotorKind::Induction => {
                let m_max = positive("motor.max_torque_nm", need("motor.max_torque_nm", m.max_torque_nm)?)?;
                let rpm = std::f64::consts::PI / 30.0;
                let w_max = match (m.max_speed_rad_s, m.max_speed_rpm) {
                    (Some(_), Some(_)) => {
                        return Err(err("motor.max_speed_rad_s", "and motor.max_speed_rpm", "both given; give one"));
                    }
                    (Some(w), None) => positive("motor.max_speed_rad_s", w)?,
                    (None, Some(n)) => positive("motor.max_speed_rpm", n)? * rpm,
                    (None, None) => {
                        return Err(err(
                            "motor.max_speed_rad_s",
                            "(missing)",
                            "give motor.max_speed_rad_s or motor.max_speed_rpm",
                        ));
                    }
                };
                let given: Vec<&str> = [
                    ("motor.base_speed_rad_s", m.base_speed_rad_s.is_some()),
                    ("motor.base_speed_rpm", m.base_speed_rpm.is_some()),
                    ("motor.zone_ratio", m.zone_ratio.is_some()),
                    ("motor.max_power_kw", m.max_power_kw.is_some()),
                ]
                .iter()
                .filter(|g| g.1)
                .map(|g| g.0)
                .collect();
                if given.len() > 1 {
                    return Err(err(
                        given[0],
                        format!("and {}", given[1..].join(", ")),
                        "each sets the corner speed; give one",
                    ));
                }
                let w_1 = if let Some(w) = m.base_speed_rad_s {
                    positive("motor.base_speed_rad_s", w)?
                } else if let Some(n) = m.base_speed_rpm {
                    positive("motor.base_speed_rpm", n)? * rpm
                } else if let Some(p_kw) = m.max_power_kw {
                    positive("motor.max_power_kw", p_kw)? * 1000.0 / m_max
                } else if let Some(r) = m.zone_ratio {
                    if m.kind != MotorKind::Pmsm {
                        return Err(err(
                            "motor.zone_ratio",
                            r,
                            "is for a pmsm; an induction motor takes motor.base_speed_rad_s",
                        ));
                    }
                    let r = positive("motor.zone_ratio", r)?;
                    if r < 1.0 {
                        return Err(err("motor.zone_ratio", r, "must be >= 1 (w_N <= w_max)"));
                    }
                    w_max / r
                } else {
                    return Err(err(
                        "motor.base_speed_rad_s",
                        "(missing)",
                        "give motor.base_speed_rad_s, base_speed_rpm, max_power_kw (or zone_ratio for a pmsm)",
                    ));
                };
                if w_1 > w_max {
                    let key = given.first().copied().unwrap_or("motor.base_speed_rad_s");
                    return Err(err(
                        key,
                        format!("(corner speed {w_1} rad/s)"),
                        &format!("the corner speed must not exceed the max speed {w_max} rad/s"),
                    ));
                }
                let w_2 = if m.kind == MotorKind::Induction {
                    let w_2 = positive(
                        "motor.constant_power_end_rad_s",
                        need("motor.constant_power_end_rad_s", m.constant_power_end_rad_s)?,
                    )?;
                    if w_2 < w_1 || w_2 > w_max {
                        return Err(err(
                            "motor.constant_power_end_rad_s",
                            w_2,
                            &format!("must lie between the base speed {w_1} and the max speed {w_max} rad/s"),
                        ));
                    }
                    w_2
                } else {
                    if let Some(w2) = m.constant_power_end_rad_s {
                        return Err(err("motor.constant_power_end_rad_s", w2, "is for an induction motor, not a pmsm"));
                    }
                    w_max
                };
                Ok(Curve::Zones(ZoneCurve {
                    max_torque_nm: m_max,
                    base_speed_rad_s: w_1,
                    constant_power_end_rad_s: w_2,
                    max_speed_rad_s: w_max,
                }))
            }
            MotorKind::Table => {
                let table = m.table.clone().ok_or_else(|| {
                    err("motor.points", "(missing)", "a table motor needs motor.points or motor.file")
                })?;
                let peak = table.peak_torque_nm();
                if peak <= 0.0 {
                    return Err(err("motor.points", "all zero", "the table's peak torque must be > 0"));
                }
                let scale = match m.max_torque_nm {
                    Some(t) => positive("motor.max_torque_nm", t)? / peak,
                    None => 1.0,
                };
                Ok(Curve::Table { table, scale })
            }
        }
    }

    /// The battery, auxiliaries and losses of drive cycles, checked.
    fn energy(&self, curve: &Curve, friction_nm: f64) -> Result<Energy, ParamError> {
        let b = &self.battery;
        let usable_j = match b.usable_kwh {
            Some(k) => Some(positive("battery.usable_kwh", k)? * 3.6e6),
            None => None,
        };
        let eta_b = finite("battery.round_trip_efficiency", b.round_trip_efficiency)?;
        if !(eta_b > 0.0 && eta_b <= 1.0) {
            return Err(err("battery.round_trip_efficiency", eta_b, "must be in (0, 1]"));
        }
        let aux = non_negative("battery.aux_power_w", b.aux_power_w)?;
        let regen = match b.regen_max_power_w {
            Some(p) => non_negative("battery.regen_max_power_w", p)?,
            None => NO_REGEN_LIMIT_W,
        };
        let l = &self.motor.losses;
        let losses = [
            non_negative("motor.losses.copper", l.copper)?,
            non_negative("motor.losses.iron", l.iron)?,
            non_negative("motor.losses.eddy", l.eddy)?,
            non_negative("motor.losses.constant", l.constant)?,
        ];
        if friction_nm >= curve.peak_torque_nm() {
            return Err(err(
                "vehicle.friction_torque_nm",
                friction_nm,
                &format!(
                    "must be less than the peak torque {} Nm (the drive could not move the car)",
                    curve.peak_torque_nm()
                ),
            ));
        }
        let corner_speed_rad_s = match curve {
            Curve::Zones(z) => z.base_speed_rad_s,
            Curve::Table { table, .. } => table.peak_power_speed_rad_s(),
        };
        Ok(Energy {
            usable_j,
            round_trip_efficiency: eta_b,
            aux_power_w: aux,
            regen_max_power_w: regen,
            losses,
            corner_speed_rad_s,
        })
    }

    /// Validate and derive: the single place where `m1`, coupled `m2` and `J1`, `P_N`,
    /// `M_mu` and the traction limit are computed.
    pub fn resolve(&self) -> Result<Config, ParamError> {
        let v = &self.vehicle;
        let gear_ratios = match (v.gear_ratio, &v.gear_ratios) {
            (Some(_), Some(_)) => {
                return Err(err("vehicle.gear_ratio", "and vehicle.gear_ratios", "both given; give one"));
            }
            (Some(i), None) => vec![positive("vehicle.gear_ratio", i)?],
            (None, Some(r)) => {
                if r.is_empty() || r.len() > MAX_GEARS {
                    return Err(err(
                        "vehicle.gear_ratios",
                        format!("{r:?}"),
                        &format!("must list 1 to {MAX_GEARS} ratios, first gear first"),
                    ));
                }
                for (k, &i) in r.iter().enumerate() {
                    positive(&format!("vehicle.gear_ratios[{k}]"), i)?;
                    if k > 0 && i >= r[k - 1] {
                        return Err(err(
                            &format!("vehicle.gear_ratios[{k}]"),
                            i,
                            &format!(
                                "must be below the ratio before it ({}): gears go from first (highest) to top",
                                r[k - 1]
                            ),
                        ));
                    }
                }
                r.clone()
            }
            (None, None) => {
                return Err(err("vehicle.gear_ratio", "(missing)", "give vehicle.gear_ratio or vehicle.gear_ratios"));
            }
        };
        let gear_ratio = gear_ratios[0];
        let shift_time_s = non_negative("vehicle.shift_time_s", v.shift_time_s)?;
        if shift_time_s > 10.0 {
            return Err(err("vehicle.shift_time_s", shift_time_s, "must be at most 10 s"));
        }
        let gearbox_mass = non_negative("vehicle.gearbox_mass_kg_per_extra_gear", v.gearbox_mass_kg_per_extra_gear)?;
        let base_m2 = positive("vehicle.body_mass_kg", v.body_mass_kg)?;
        let m3 = non_negative("vehicle.rotating_mass_kg", v.rotating_mass_kg)?;
        let d_w = match (v.wheel_diameter_m, &v.tyre) {
            (Some(_), Some(_)) => {
                return Err(err("vehicle.wheel_diameter_m", "and vehicle.tyre", "both given; give one"));
            }
            (Some(d), None) => positive("vehicle.wheel_diameter_m", d)?,
            (None, Some(t)) => tyre_diameter_m(t)?,
            (None, None) => {
                return Err(err(
                    "vehicle.wheel_diameter_m",
                    "(missing)",
                    "give vehicle.wheel_diameter_m or vehicle.tyre",
                ));
            }
        };
        let rho = non_negative("vehicle.air_density_kg_m3", v.air_density_kg_m3)?;
        let c_r = non_negative("vehicle.rolling_speed_coefficient_per_kmh", v.rolling_speed_coefficient_per_kmh)?;
        // Drag, area and rolling coefficient, or the coast-down road load: not both.
        let road = match &v.road_load {
            Some(r) => {
                if let Some((k, _)) = [
                    ("vehicle.drag_coefficient", v.drag_coefficient),
                    ("vehicle.frontal_area_m2", v.frontal_area_m2),
                    ("vehicle.rolling_coefficient", v.rolling_coefficient),
                ]
                .iter()
                .find(|x| x.1.is_some())
                {
                    return Err(err(
                        k,
                        "and vehicle.road_load",
                        "both given: the road load replaces drag, area and rolling coefficient",
                    ));
                }
                Some(r.resolve()?)
            }
            None => None,
        };
        let (cd, area, f0) = match road {
            Some(_) => (0.0, 0.0, 0.0),
            None => {
                let need = |k: &str, x: Option<f64>| {
                    x.ok_or_else(|| err(k, "(missing)", "give it, or the coast-down coefficients [vehicle.road_load]"))
                };
                (
                    non_negative("vehicle.drag_coefficient", need("vehicle.drag_coefficient", v.drag_coefficient)?)?,
                    non_negative("vehicle.frontal_area_m2", need("vehicle.frontal_area_m2", v.frontal_area_m2)?)?,
                    non_negative(
                        "vehicle.rolling_coefficient",
                        need("vehicle.rolling_coefficient", v.rolling_coefficient)?,
                    )?,
                )
            }
        };
        let speed_limit = match v.top_speed_kmh {
            Some(x) => Some(positive("vehicle.top_speed_kmh", x)? / 3.6),
            None => None,
        };
        let wind = finite("vehicle.wind_speed_m_s", v.wind_speed_m_s)?;
        let grade = finite("vehicle.grade_percent", v.grade_percent)?;
        let g = positive("vehicle.gravity_m_s2", v.gravity_m_s2)?;
        let curve = self.curve()?;
        let p_n = curve.power_w();

        let coupling = self.couplings.as_ref();
        let m2 = match coupling.and_then(|c| c.body_mass_kg_per_kw) {
            Some(rate) => {
                let rate = finite("couplings.body_mass_kg_per_kw", rate)?;
                let p_ref = finite("couplings.reference_power_w", coupling.map_or(0.0, |c| c.reference_power_w))?;
                let m2 = base_m2 + rate * (p_n - p_ref) / 1000.0;
                if m2 <= 0.0 {
                    return Err(err("vehicle.body_mass_kg", m2, "coupled body mass m2 must be > 0"));
                }
                m2
            }
            None => base_m2,
        } + gearbox_mass * (gear_ratios.len() - 1) as f64;
        let j1 = match (coupling.and_then(|c| c.rotor_inertia_kg_m2_per_kw), v.rotor_inertia_kg_m2) {
            (Some(_), Some(j)) => {
                return Err(err(
                    "vehicle.rotor_inertia_kg_m2",
                    j,
                    "conflicts with couplings.rotor_inertia_kg_m2_per_kw (which sets J1 from P_N); give one",
                ));
            }
            (Some(rate), None) => non_negative("couplings.rotor_inertia_kg_m2_per_kw", rate)? * p_n / 1000.0,
            (None, Some(j)) => non_negative("vehicle.rotor_inertia_kg_m2", j)?,
            (None, None) => {
                return Err(err("vehicle.rotor_inertia_kg_m2", "(missing)", "give J1 or a rotor-inertia coupling"));
            }
        };
        let friction = match v.friction_torque_nm {
            Some(t) => non_negative("vehicle.friction_torque_nm", t)?,
            None => {
                let eta = finite("vehicle.drive_efficiency", v.drive_efficiency)?;
                if !(eta > 0.0 && eta <= 1.0) {
                    return Err(err("vehicle.drive_efficiency", eta, "must be in (0, 1]"));
                }
                curve.peak_torque_nm() * (1.0 - eta)
            }
        };
        let traction = match &self.traction {
            Some(t) if t.enabled => {
                let mu = positive("traction.friction_coefficient", t.friction_coefficient)?;
                let x = finite("traction.static_drive_axle_fraction", t.static_drive_axle_fraction)?;
                if !(x > 0.0 && x <= 1.0) {
                    return Err(err("traction.static_drive_axle_fraction", x, "must be in (0, 1]"));
                }
                let h = non_negative("traction.cg_height_m", t.cg_height_m)?;
                let l = positive("traction.wheelbase_m", t.wheelbase_m)?;
                Some(Traction {
                    friction_coefficient: mu,
                    static_drive_axle_fraction: x,
                    cg_height_m: h,
                    wheelbase_m: l,
                    drive: t.drive,
                })
            }
            _ => None,
        };
        let energy = self.energy(&curve, friction)?;
        let k = 2.0 * gear_ratio / d_w;
        let m1 = j1 * k * k;
        let (road_a_n, road_b_n_s_m, road_c_kg_m) = match road {
            Some(abc) => abc,
            None => {
                let f0m2g = f0 * m2 * g;
                // The paper's 1/161 in its own form, so that default results stay bit for bit.
                let b = if c_r == default_rolling_speed() { f0m2g * 3.6 / 161.0 } else { f0m2g * 3.6 * c_r };
                (f0m2g, b, 0.5 * rho * cd * area)
            }
        };
        let cfg = Config {
            road_a_n,
            road_b_n_s_m,
            road_c_kg_m,
            speed_limit_m_s: speed_limit,
            gear_ratio,
            gear_ratios,
            shift_time_s,
            wheel_diameter_m: d_w,
            rotor_inertia_kg_m2: j1,
            m1_kg: m1,
            m2_kg: m2,
            m3_kg: m3,
            m_total_kg: m1 + m2 + m3,
            p_n_w: p_n,
            friction_torque_nm: friction,
            drag_coefficient: cd,
            frontal_area_m2: area,
            air_density_kg_m3: rho,
            wind_speed_m_s: wind,
            rolling_coefficient: f0,
            grade_rad: (grade / 100.0).atan(),
            gravity_m_s2: g,
            curve,
            traction,
            energy,
        };
        // Inputs that are each finite can still overflow together (a mass of 1e308 times g):
        // every derived quantity and every coefficient the simulators use must be finite.
        let derived = [
            ("p_n_w", cfg.p_n_w),
            ("m1_kg", cfg.m1_kg),
            ("m_total_kg", cfg.m_total_kg),
            ("friction_torque_nm", cfg.friction_torque_nm),
            ("v_cap_m_s", cfg.speed_cap_m_s()),
        ];
        let coeffs = super::Coeffs::new(&cfg);
        for (name, value) in derived.into_iter().chain(coeffs.named_values()) {
            if !value.is_finite() || (name == "inv_mass_1_kg" && value == 0.0) {
                return Err(err(
                    &format!("derived {name}"),
                    value,
                    "is not a finite number: the inputs are out of any physical range (check masses, speeds and torques)",
                ));
            }
        }
        if let Some(t) = cfg.traction {
            // With rear drive, load transfer adds load as the car accelerates; the closed form
            // needs 1 − mu m2 h / (L m) > 0 (otherwise the tyres could never slip).
            let q = t.friction_coefficient * cfg.m2_kg * t.cg_height_m / (t.wheelbase_m * cfg.m_total_kg);
            if t.drive == DriveAxle::Rear && q >= 1.0 {
                return Err(err(
                    "traction.cg_height_m",
                    t.cg_height_m,
                    "mu·h/L too large: the rear-drive traction limit is unbounded",
                ));
            }
        }
        Ok(cfg)
    }
}

/// Read a torque table from CSV text: `w_rad_s,torque_nm` per line; blank lines, `#`
/// comments and one header line are skipped. Errors name the line.
pub fn parse_table_csv(text: &str) -> Result<TorqueTable, TableError> {
    let mut pts = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut it = line.split(',').map(str::trim);
        let (a, b) = (it.next().unwrap_or(""), it.next().unwrap_or(""));
        match (a.parse::<f64>(), b.parse::<f64>()) {
            (Ok(w), Ok(m)) => pts.push((w, m)),
            _ if pts.is_empty() && n == 0 => continue, // header
            _ => return Err(TableError::CsvLine { line: n + 1 }),
        }
    }
    TorqueTable::new(&pts)
}
