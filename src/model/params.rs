//! Physical inputs of one design ([`Design`]: the registry's [`Inputs`] as a scan file gives
//! them, and a loaded torque table), and their validation and resolution into a [`Config`]
//! (docs/model.md, sections 1–3).
//!
//! The keys themselves — paths, kinds, labels, defaults, which are required — are declared
//! once, in [`super::registry`]; here is what they mean: every number is checked (finite, in
//! range) and every error names the key and the value.

use std::sync::Arc;

use super::curve::{NO_BATTERY_LIMIT_W, TableError};
use super::energy::{Energy, NO_REGEN_LIMIT_W};
use super::registry::ParamPath as P;
pub use super::registry::{
    INPUT_MAX_MAGNITUDE, INPUT_MIN_MAGNITUDE, Inputs, MAX_MOTORS, MotorKey, Num, ParamPath, in_input_scale, shown,
};
use super::{Config, Curve, MAX_GEARS, TorqueTable, Traction, ZoneCurve};

/// What an error is about: an input key, a section, or a derived quantity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrKey {
    Key(ParamPath),
    Section(&'static str),
    Derived(&'static str),
}

impl From<ParamPath> for ErrKey {
    fn from(p: ParamPath) -> Self {
        ErrKey::Key(p)
    }
}

impl std::fmt::Display for ErrKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ErrKey::Key(p) => f.write_str(p.name()),
            ErrKey::Section(s) => f.write_str(s),
            ErrKey::Derived(d) => write!(f, "derived {d}"),
        }
    }
}

impl ParamError {
    /// This error as a scan file's (`path`), with its key and value as data.
    pub fn in_file(&self, path: &std::path::Path) -> crate::error::Error {
        self.with_context(path, "")
    }

    /// [`ParamError::in_file`] with `context` before the message (`grid cell 5 at …: `).
    pub fn with_context(&self, path: &std::path::Path, context: &str) -> crate::error::Error {
        crate::error::Error::Invalid { path: path.to_path_buf(), message: format!("{context}{self}") }
            .keyed(self.key.to_string(), Some(self.value.clone()))
    }
}

/// A value that failed validation: which key, which value, why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key} = {value}: {reason}")]
pub struct ParamError {
    pub key: ErrKey,
    pub value: String,
    pub reason: String,
}

/// A value as an error shows it: a number through [`shown`] (so that no message prints a
/// 300-digit number), text as it is.
pub trait ErrValue {
    fn shown(&self) -> String;
}

impl ErrValue for f64 {
    fn shown(&self) -> String {
        shown(*self)
    }
}

impl ErrValue for usize {
    fn shown(&self) -> String {
        self.to_string()
    }
}

impl ErrValue for str {
    fn shown(&self) -> String {
        self.to_string()
    }
}

impl ErrValue for String {
    fn shown(&self) -> String {
        self.clone()
    }
}

impl<T: ErrValue + ?Sized> ErrValue for &T {
    fn shown(&self) -> String {
        (**self).shown()
    }
}

fn err(key: impl Into<ErrKey>, value: impl ErrValue, reason: &str) -> ParamError {
    ParamError { key: key.into(), value: value.shown(), reason: reason.to_string() }
}

/// The range of an efficiency: (0, 1], and no less than the smallest positive input.
const EFFICIENCY_RANGE: &str = "must be in (0, 1] (and at least 1e-9)";

/// A quantity that must be positive: the model divides by it or scales with it, so it is at
/// least [`INPUT_MIN_MAGNITUDE`] (1e-9 in its unit), below which a positive input is a unit
/// mistake and a quotient could overflow.
fn positive(key: P, v: f64) -> Result<f64, ParamError> {
    if !v.is_finite() {
        return Err(err(key, shown(v), "must be a finite number"));
    }
    if v <= 0.0 {
        return Err(err(key, shown(v), "must be > 0"));
    }
    if v < INPUT_MIN_MAGNITUDE {
        return Err(err(key, shown(v), "must be at least 1e-9 (a positive input this small is a unit mistake)"));
    }
    Ok(v)
}

fn non_negative(key: P, v: f64) -> Result<f64, ParamError> {
    if !v.is_finite() {
        return Err(err(key, shown(v), "must be a finite number"));
    }
    if v < 0.0 {
        return Err(err(key, shown(v), "must be >= 0"));
    }
    Ok(v)
}

fn finite(key: P, v: f64) -> Result<f64, ParamError> {
    if !v.is_finite() {
        return Err(err(key, shown(v), "must be a finite number"));
    }
    Ok(v)
}

/// The rotating mass where a file gives none, as a share of the body mass: wheels, tyres,
/// brake discs and half-shafts as an equivalent translating mass, `Σ J_w / r_w²`, are 3-5 %
/// of a car's mass (the estimate the `scans/cars/` files use; rarely published).
pub const ROTATING_MASS_SHARE: f64 = 0.04;

/// The rotor inertia where a file gives none and no coupling sets it: 0.05 kg m² per 100 kW
/// of rated power, the paper's coupling (Section 6) [kg m²/kW].
pub const ROTOR_INERTIA_KG_M2_PER_KW: f64 = 0.0005;

/// The reference size of the spin-loss scaling `sqrt(P_N · P_ref)` [W].
pub const SPIN_REFERENCE_POWER_W: f64 = 100e3;

/// Pound-force in newtons.
pub const LBF_N: f64 = 4.4482216152605;

/// The wheel diameter of an ISO metric tyre size such as `215/55R17` (also `215/55 R17`,
/// `215/55ZR17`, and with a service description: `235/55ZR19 91V`) [m].
pub fn tyre_diameter_m(size: &str) -> Result<f64, ParamError> {
    let bad = || {
        err(
            P::Tyre,
            format!("{size:?}"),
            "expected an ISO metric size such as \"215/55R17\" (width mm / aspect % R rim inches)",
        )
    };
    // No allocation on success: resolve() calls this per evaluation.
    let t = size.trim();
    let (width, rest) = t.split_once('/').ok_or_else(bad)?;
    let r = rest.find(['R', 'r']).ok_or_else(bad)?;
    let aspect = rest[..r].trim().trim_end_matches(['Z', 'z']).trim();
    // The rim, then optionally a service description after a space (load index and speed
    // rating, `91V`, `XL`): read and ignored.
    let after = rest[r + 1..].trim_start();
    let end = after.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(after.len());
    let (rim, suffix) = after.split_at(end);
    if !(suffix.is_empty() || suffix.starts_with(char::is_whitespace)) {
        return Err(bad());
    }
    // A service description is a load index and speed rating (`91V`, `91/89V`) and marks
    // such as `XL` or `M+S`: at most three short words of letters, digits, `/` and `+`.
    let word = |w: &str| w.len() <= 8 && w.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'/' || b == b'+');
    if suffix.split_whitespace().count() > 3 || !suffix.split_whitespace().all(word) {
        return Err(bad());
    }
    let num = |x: &str| x.parse::<f64>().ok().filter(|v| v.is_finite() && *v > 0.0);
    let (w, a, d) = (num(width.trim()).ok_or_else(bad)?, num(aspect).ok_or_else(bad)?, num(rim).ok_or_else(bad)?);
    if !(100.0..=500.0).contains(&w) || !(10.0..=100.0).contains(&a) || !(8.0..=30.0).contains(&d) {
        return Err(bad());
    }
    Ok(d * 0.0254 + 2.0 * w / 1000.0 * a / 100.0)
}

/// Motor families (docs/model.md, section 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotorKind {
    /// Two zones: constant torque to `w_N`, constant power to `w_max`.
    Pmsm,
    /// Three zones: constant torque to `w_1`, constant power to `w_2`, `1/w²` to `w_max`.
    Induction,
    /// Measured points, linearly interpolated.
    Table,
}

/// The registry keys of one motor: a `[motor]` file's (with its per-motor `[vehicle]` keys),
/// or entry `k` of a `[[motors]]` file's. The resolution reads every motor through these.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MotorKeys {
    /// Which motor: 0 for a `[motor]` file's, `k` for entry `k` of a `[[motors]]` file.
    pub index: usize,
    pub kind: P,
    pub gear_ratio: P,
    pub gear_ratios: P,
    pub shift_time: P,
    pub gearbox_mass: P,
    pub rotor_inertia: P,
    pub drive_efficiency: P,
    pub friction: P,
    pub max_torque: P,
    pub max_speed: P,
    pub max_speed_rpm: P,
    pub base_speed: P,
    pub base_speed_rpm: P,
    pub zone_ratio: P,
    pub max_power_kw: P,
    pub constant_power_end: P,
    /// copper, inverter, iron, eddy, constant.
    pub losses: [P; 5],
    pub spin_scaling: P,
    pub map_file: P,
    /// A table motor's points, inline or from a CSV file.
    pub points: P,
    pub table_file: P,
    /// `[[motors]]` only.
    pub axle: Option<P>,
    pub disconnect: Option<P>,
}

/// The motor of a `[motor]` file.
pub const SINGLE_MOTOR: MotorKeys = MotorKeys {
    index: 0,
    kind: P::MotorKind,
    gear_ratio: P::GearRatio,
    gear_ratios: P::GearRatios,
    shift_time: P::ShiftTime,
    gearbox_mass: P::GearboxMass,
    rotor_inertia: P::RotorInertia,
    drive_efficiency: P::DriveEfficiency,
    friction: P::FrictionTorque,
    max_torque: P::MaxTorque,
    max_speed: P::MaxSpeed,
    max_speed_rpm: P::MaxSpeedRpm,
    base_speed: P::BaseSpeed,
    base_speed_rpm: P::BaseSpeedRpm,
    zone_ratio: P::ZoneRatio,
    max_power_kw: P::MaxPowerKw,
    constant_power_end: P::ConstantPowerEnd,
    losses: [P::LossCopper, P::LossInverter, P::LossIron, P::LossEddy, P::LossConstant],
    spin_scaling: P::LossSpinScaling,
    map_file: P::MapFile,
    points: P::Points,
    table_file: P::TableFile,
    axle: None,
    disconnect: None,
};

/// The keys of entry `k` of a `[[motors]]` file: the registry's template for motor `k`.
pub const fn motor_keys(k: usize) -> MotorKeys {
    use super::registry::MotorKey as MK;
    MotorKeys {
        index: k,
        kind: P::motor(k, MK::Kind),
        gear_ratio: P::motor(k, MK::GearRatio),
        gear_ratios: P::motor(k, MK::GearRatios),
        shift_time: P::motor(k, MK::ShiftTime),
        gearbox_mass: P::motor(k, MK::GearboxMass),
        rotor_inertia: P::motor(k, MK::RotorInertia),
        drive_efficiency: P::motor(k, MK::DriveEfficiency),
        friction: P::motor(k, MK::FrictionTorque),
        max_torque: P::motor(k, MK::MaxTorque),
        max_speed: P::motor(k, MK::MaxSpeed),
        max_speed_rpm: P::motor(k, MK::MaxSpeedRpm),
        base_speed: P::motor(k, MK::BaseSpeed),
        base_speed_rpm: P::motor(k, MK::BaseSpeedRpm),
        zone_ratio: P::motor(k, MK::ZoneRatio),
        max_power_kw: P::motor(k, MK::MaxPowerKw),
        constant_power_end: P::motor(k, MK::ConstantPowerEnd),
        losses: [
            P::motor(k, MK::LossCopper),
            P::motor(k, MK::LossInverter),
            P::motor(k, MK::LossIron),
            P::motor(k, MK::LossEddy),
            P::motor(k, MK::LossConstant),
        ],
        spin_scaling: P::motor(k, MK::LossSpinScaling),
        map_file: P::motor(k, MK::MapFile),
        points: P::motor(k, MK::Points),
        table_file: P::motor(k, MK::TableFile),
        axle: Some(P::motor(k, MK::Axle)),
        disconnect: Some(P::motor(k, MK::Disconnect)),
    }
}

/// The motors of a `[[motors]]` file, entry by entry.
pub const MOTORS: [MotorKeys; MAX_MOTORS] = {
    let mut a = [motor_keys(0); MAX_MOTORS];
    let mut k = 1;
    while k < MAX_MOTORS {
        a[k] = motor_keys(k);
        k += 1;
    }
    a
};

/// One motor's own resolved quantities ([`Design::motor_parts`]).
struct MotorParts {
    curve: Curve,
    p_n_w: f64,
    rotor_inertia_kg_m2: f64,
    friction_nm: f64,
    losses: [f64; 5],
    spin_power_w: f64,
    corner_speed_rad_s: f64,
}

/// Driven axle for the traction limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DriveAxle {
    Front,
    Rear,
}

impl DriveAxle {
    /// The other axle.
    pub fn other(self) -> DriveAxle {
        match self {
            DriveAxle::Front => DriveAxle::Rear,
            DriveAxle::Rear => DriveAxle::Front,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            DriveAxle::Front => "front",
            DriveAxle::Rear => "rear",
        }
    }
}

/// Everything physical about one design: the inputs of [`Design::resolve`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Design {
    /// The keys of the physical sections, as given.
    pub inputs: Inputs,
    /// Each table motor's curve once loaded (from `motor.points` or `motor.file`, or each
    /// `[[motors]]` entry's), by motor.
    pub tables: [Option<Arc<TorqueTable>>; MAX_MOTORS],
    /// Each motor's efficiency map once loaded (from `motor.efficiency_map.file`, or each
    /// entry's), by motor.
    pub maps: [Option<Arc<super::lossmap::LossMap>>; MAX_MOTORS],
    /// An open-circuit voltage table once loaded (from `battery.ocv.file`).
    pub ocv: Option<Arc<super::battery::OcvTable>>,
}

impl Design {
    /// Read the physical sections of a scan file's tree (see [`super::registry::read`]).
    pub fn from_tree(tree: &toml::Table) -> Result<Design, super::registry::ReadError> {
        Ok(Design { inputs: super::registry::read(tree)?, ..Design::default() })
    }

    /// A design of `motor.kind = kind` with these numeric keys set, every other key left
    /// out (so defaults apply): for tests and tools that build designs in code.
    pub fn of(kind: &str, numbers: &[(ParamPath, f64)]) -> Design {
        let mut d = Design::default();
        d.inputs.set_value(P::MotorKind, super::registry::Value::Text(kind.to_string()));
        for (p, x) in numbers {
            d.set(*p, *x);
        }
        d
    }

    /// The same design with a `[traction]` limit on (`drive` is `"front"` or `"rear"`).
    pub fn with_traction(
        mut self,
        mu: f64,
        static_fraction: f64,
        cg_height_m: f64,
        wheelbase_m: f64,
        drive: &str,
    ) -> Design {
        use super::registry::Value;
        self.inputs.set_value(P::TractionEnabled, Value::Flag(true));
        self.inputs.set_value(P::TractionDrive, Value::Text(drive.to_string()));
        for (p, x) in [
            (P::TractionFriction, mu),
            (P::TractionStaticFraction, static_fraction),
            (P::TractionCgHeight, cg_height_m),
            (P::TractionWheelbase, wheelbase_m),
        ] {
            self.set(p, x);
        }
        self
    }

    /// Current value of a numeric key (`None` where the file leaves it unset).
    pub fn get(&self, p: ParamPath) -> Option<f64> {
        self.inputs.get(p)
    }

    /// Set a numeric key.
    pub fn set(&mut self, p: ParamPath, x: f64) {
        self.inputs.set(p, x)
    }

    /// A numeric key, or its registry default (every key this is asked of has one).
    fn num(&self, p: ParamPath) -> f64 {
        self.inputs.num(p).unwrap_or(f64::NAN)
    }

    /// A key the file must give (the missing-key report names it before validation).
    fn required(&self, p: ParamPath) -> Result<f64, ParamError> {
        self.inputs.get(p).ok_or_else(|| err(p, "(missing)", "required"))
    }

    /// At most one of `base` and its datasheet forms (the registry's `form_of`): the one
    /// given, if any; two given is an error with `reason`.
    fn one_form(&self, base: P, reason: &str) -> Result<Option<P>, ParamError> {
        // Without allocating on the common path (one form given, or none: every cell asks).
        let mut given = base.forms().iter().copied().filter(|p| self.inputs.has(*p));
        let first = given.next();
        if given.next().is_some() {
            return Err(self.conflict(&self.inputs.given_forms(base), reason));
        }
        Ok(first)
    }

    /// A key as given, for an error: its number, text or list (`(missing)` where not given).
    fn given_text(&self, p: P) -> String {
        match (self.inputs.get(p), self.inputs.value(p)) {
            (Some(x), _) => shown(x),
            (None, Some(super::registry::Value::Text(t))) => format!("{t:?}"),
            (None, Some(super::registry::Value::List(v))) => format!("{v:?}"),
            (None, Some(_)) => "(given)".into(),
            (None, None) => "(missing)".into(),
        }
    }

    /// Two or more keys that exclude each other, each shown with its value:
    /// `a = 3 and b = 168000: reason`.
    fn conflict(&self, keys: &[P], reason: &str) -> ParamError {
        let rest: Vec<String> = keys[1..].iter().map(|p| format!("{} = {}", p.name(), self.given_text(*p))).collect();
        err(keys[0], format!("{} and {}", self.given_text(keys[0]), rest.join(" and ")), reason)
    }

    /// `motor.kind` (the parse refuses any other word, and a file without it).
    pub fn motor_kind(&self) -> MotorKind {
        self.motor_kind_of(&SINGLE_MOTOR)
    }

    /// The kind of the motor of keys `k`.
    pub fn motor_kind_of(&self, k: &MotorKeys) -> MotorKind {
        match self.inputs.text(k.kind) {
            Some("induction") => MotorKind::Induction,
            Some("table") => MotorKind::Table,
            _ => MotorKind::Pmsm,
        }
    }

    /// The multi-speed gearbox's ratios, where the file gives `vehicle.gear_ratios`.
    pub fn gear_ratios(&self) -> Option<&[f64]> {
        self.inputs.list(P::GearRatios)
    }

    /// Whether the file gives a `[traction]` section.
    pub fn has_traction(&self) -> bool {
        self.inputs.has_section("traction")
    }

    /// `[vehicle.road_load]`: `(A [N], B [N·s/m], C [N·s²/m²])` from the SI keys or the lbf
    /// forms the EPA publishes (lbf, lbf/mph, lbf/mph²); not both.
    fn road_load(&self) -> Result<(f64, f64, f64), ParamError> {
        let i = &self.inputs;
        let si = [P::RoadA, P::RoadB, P::RoadC];
        let us = [P::RoadALbf, P::RoadBLbf, P::RoadCLbf];
        let k = ErrKey::Section("vehicle.road_load");
        let given = |keys: &[P]| keys.iter().any(|p| i.get(*p).is_some());
        let need = |p: P, form: &str| match i.get(p) {
            Some(x) => non_negative(p, x),
            None => Err(err(p, "(missing)", &format!("the {form} road load needs all three coefficients"))),
        };
        match (given(&si), given(&us)) {
            (true, true) => Err(err(
                k,
                "SI and lbf keys",
                "give a_n, b_n_per_m_s, c_n_per_m2_s2 or a_lbf, b_lbf_per_mph, c_lbf_per_mph2, not both",
            )),
            (false, false) => Err(err(k, "(empty)", "give a_n, b_n_per_m_s, c_n_per_m2_s2 (or the lbf forms)")),
            (true, false) => Ok((need(si[0], "SI")?, need(si[1], "SI")?, need(si[2], "SI")?)),
            (false, true) => {
                let mph = crate::model::MPH_M_S;
                Ok((
                    need(us[0], "lbf")? * LBF_N,
                    need(us[1], "lbf")? * LBF_N / mph,
                    need(us[2], "lbf")? * LBF_N / (mph * mph),
                ))
            }
        }
    }

    fn curve_of(&self, k: &MotorKeys) -> Result<Curve, ParamError> {
        let i = &self.inputs;
        let kind = self.motor_kind_of(k);
        let need = |key: P, v: Option<f64>| {
            v.ok_or_else(|| {
                err(key, "(missing)", &format!("required for {} = {:?}", k.kind.name(), kind).to_lowercase())
            })
        };
        match kind {
            MotorKind::Pmsm | MotorKind::Induction => {
                let m_max = positive(k.max_torque, need(k.max_torque, i.get(k.max_torque))?)?;
                let rpm = std::f64::consts::PI / 30.0;
                let w_max = match self.one_form(k.max_speed, "both given; give one")? {
                    Some(f) if f == k.max_speed_rpm => positive(f, self.required(f)?)? * rpm,
                    Some(_) => positive(k.max_speed, self.required(k.max_speed)?)?,
                    None => {
                        return Err(err(
                            k.max_speed,
                            "(missing)",
                            &format!("give {} or {}", k.max_speed.name(), k.max_speed_rpm.name()),
                        ));
                    }
                };
                let corner = self.one_form(k.base_speed, "each sets the corner speed; give one")?;
                let w_1 = if let Some(w) = i.get(k.base_speed) {
                    positive(k.base_speed, w)?
                } else if let Some(n) = i.get(k.base_speed_rpm) {
                    positive(k.base_speed_rpm, n)? * rpm
                } else if let Some(p_kw) = i.get(k.max_power_kw) {
                    positive(k.max_power_kw, p_kw)? * 1000.0 / m_max
                } else if let Some(r) = i.get(k.zone_ratio) {
                    if kind != MotorKind::Pmsm {
                        return Err(err(
                            k.zone_ratio,
                            r,
                            &format!("is for a pmsm; an induction motor takes {}", k.base_speed.name()),
                        ));
                    }
                    let r = positive(k.zone_ratio, r)?;
                    if r < 1.0 {
                        return Err(err(k.zone_ratio, r, "must be >= 1 (w_N <= w_max)"));
                    }
                    w_max / r
                } else {
                    return Err(err(
                        k.base_speed,
                        "(missing)",
                        &format!(
                            "give {}, base_speed_rpm, max_power_kw (or zone_ratio for a pmsm)",
                            k.base_speed.name()
                        ),
                    ));
                };
                if w_1 > w_max {
                    let key = corner.unwrap_or(k.base_speed);
                    let at = if key == k.max_power_kw { format!(" at {} Nm", shown(m_max)) } else { String::new() };
                    return Err(err(
                        key,
                        format!("{} (corner speed {:.0} rad/s{at})", self.given_text(key), w_1),
                        &format!("the corner speed must not exceed the max speed {} rad/s", shown(w_max)),
                    ));
                }
                let w_2 = if kind == MotorKind::Induction {
                    let w_2 = positive(k.constant_power_end, need(k.constant_power_end, i.get(k.constant_power_end))?)?;
                    if w_2 < w_1 || w_2 > w_max {
                        return Err(err(
                            k.constant_power_end,
                            w_2,
                            &format!("must lie between the base speed {w_1} and the max speed {w_max} rad/s"),
                        ));
                    }
                    w_2
                } else {
                    if let Some(w2) = i.get(k.constant_power_end) {
                        return Err(err(k.constant_power_end, w2, "is for an induction motor, not a pmsm"));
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
                let table = &self.tables[k.index];
                let table = table.clone().ok_or_else(|| {
                    err(
                        k.points,
                        "(missing)",
                        &format!("a table motor needs {} or {}", k.points.name(), k.table_file.name()),
                    )
                })?;
                let peak = table.peak_torque_nm();
                if peak <= 0.0 {
                    return Err(err(k.points, "all zero", "the table's peak torque must be > 0"));
                }
                let scale = match i.get(k.max_torque) {
                    Some(t) => positive(k.max_torque, t)? / peak,
                    None => 1.0,
                };
                Ok(Curve::Table { table, scale })
            }
        }
    }

    /// The battery, auxiliaries and losses of drive cycles, checked.
    fn energy(&self, m: &MotorParts) -> Result<Energy, ParamError> {
        let i = &self.inputs;
        let usable_j = match i.get(P::BatteryUsable) {
            Some(k) => Some(positive(P::BatteryUsable, k)? * 3.6e6),
            None => None,
        };
        // The circuit: an internal resistance carries the battery's loss, so the round-trip
        // efficiency defaults to 1 beside one (a given one still applies, e.g. coulombic).
        let resistance = match i.get(P::BatteryResistance) {
            Some(r) => Some(non_negative(P::BatteryResistance, r)?),
            None => None,
        };
        let nominal_v = match i.get(P::BatteryNominalVoltage) {
            Some(v) => Some(positive(P::BatteryNominalVoltage, v)?),
            None => None,
        };
        if resistance.is_some() && nominal_v.is_none() && self.ocv.is_none() {
            return Err(err(
                P::BatteryResistance,
                resistance.unwrap_or(0.0),
                "needs a voltage: give battery.nominal_voltage_v or an open-circuit voltage table [battery.ocv]",
            ));
        }
        if self.ocv.is_some() && usable_j.is_none() {
            return Err(err(
                P::OcvFile,
                i.text(P::OcvFile).unwrap_or(""),
                "an open-circuit voltage table needs battery.usable_kwh (the state of charge counts from it)",
            ));
        }
        // The open-circuit voltage: the table (scaled so that its mean over the window is the
        // nominal voltage, where one is given: a pack of more cells in series), the nominal
        // voltage held constant, or none (1 V, so that the charge count is the energy count).
        let (ocv_scale_v, ocv_mean_v) = match (&self.ocv, nominal_v) {
            (Some(t), Some(v)) => (v / t.mean_v(), v),
            (Some(t), None) => (1.0, t.mean_v()),
            (None, Some(v)) => (v, v),
            (None, None) => (1.0, 1.0),
        };
        let reserve_soc = finite(P::BatteryReserveSoc, self.num(P::BatteryReserveSoc))?;
        if !(0.0..1.0).contains(&reserve_soc) {
            return Err(err(P::BatteryReserveSoc, reserve_soc, "must be in [0, 1)"));
        }
        let eta_b = match i.get(P::BatteryRoundTrip) {
            None if resistance.is_some() => 1.0,
            _ => finite(P::BatteryRoundTrip, self.num(P::BatteryRoundTrip))?,
        };
        if !(INPUT_MIN_MAGNITUDE..=1.0).contains(&eta_b) {
            return Err(err(P::BatteryRoundTrip, eta_b, EFFICIENCY_RANGE));
        }
        let aux = non_negative(P::BatteryAux, self.num(P::BatteryAux))?;
        let eta_c = finite(P::ChargerEfficiency, self.num(P::ChargerEfficiency))?;
        if !(INPUT_MIN_MAGNITUDE..=1.0).contains(&eta_c) {
            return Err(err(P::ChargerEfficiency, eta_c, EFFICIENCY_RANGE));
        }
        let regen = match i.get(P::BatteryRegenMax) {
            Some(p) => non_negative(P::BatteryRegenMax, p)?,
            None => NO_REGEN_LIMIT_W,
        };
        // The charge limit holds at the battery's terminals, where the auxiliaries draw too:
        // the motor may return at most P_charge + P_aux (the tighter of it and the motor's own
        // regeneration limit applies).
        let regen = match i.get(P::BatteryChargeMax) {
            Some(kw) => regen.min(non_negative(P::BatteryChargeMax, kw)? * 1000.0 + aux),
            None => regen,
        };
        let discharge_max_w = match i.get(P::BatteryDischargeMax) {
            Some(kw) => {
                let p = positive(P::BatteryDischargeMax, kw)? * 1000.0;
                if p <= aux {
                    return Err(err(
                        P::BatteryDischargeMax,
                        kw,
                        &format!("must exceed the auxiliary power {aux} W (nothing would be left to drive)"),
                    ));
                }
                p
            }
            None => NO_BATTERY_LIMIT_W,
        };
        Ok(Energy {
            usable_j,
            round_trip_efficiency: eta_b,
            aux_power_w: aux,
            regen_max_power_w: regen,
            losses: m.losses,
            corner_speed_rad_s: m.corner_speed_rad_s,
            discharge_max_w,
            charger_efficiency: eta_c,
            spin_power_w: m.spin_power_w,
            circuit: nominal_v.is_some() || self.ocv.is_some(),
            internal_resistance_ohm: resistance.unwrap_or(0.0),
            ocv_scale_v,
            ocv_mean_v,
            reserve_soc,
        })
    }

    /// One motor's own quantities through its keys `k`: the curve, the rotor inertia (given,
    /// or from the coupling on its own `P_N`), the friction and the loss model.
    fn motor_parts(&self, k: &MotorKeys) -> Result<MotorParts, ParamError> {
        let i = &self.inputs;
        let curve = self.curve_of(k)?;
        let p_n = curve.power_w();
        let rotor_inertia_kg_m2 = match (i.get(P::CouplingRotorInertia), i.get(k.rotor_inertia)) {
            (Some(_), Some(j)) => {
                return Err(err(
                    k.rotor_inertia,
                    j,
                    "conflicts with couplings.rotor_inertia_kg_m2_per_kw (which sets J1 from P_N); give one",
                ));
            }
            (Some(rate), None) => non_negative(P::CouplingRotorInertia, rate)? * p_n / 1000.0,
            (None, Some(j)) => non_negative(k.rotor_inertia, j)?,
            (None, None) => ROTOR_INERTIA_KG_M2_PER_KW * p_n / 1000.0,
        };
        let friction_nm = match i.get(k.friction) {
            Some(t) => non_negative(k.friction, t)?,
            None => {
                let eta = finite(k.drive_efficiency, self.num(k.drive_efficiency))?;
                if !(INPUT_MIN_MAGNITUDE..=1.0).contains(&eta) {
                    return Err(err(k.drive_efficiency, eta, EFFICIENCY_RANGE));
                }
                curve.peak_torque_nm() * (1.0 - eta)
            }
        };
        if friction_nm >= curve.peak_torque_nm() {
            return Err(err(
                k.friction,
                friction_nm,
                &format!(
                    "must be less than the peak torque {} Nm (the drive could not move the car)",
                    curve.peak_torque_nm()
                ),
            ));
        }
        // With coast-down coefficients the motor's and driveline's spin losses are inside
        // A/B/C (the car coasts with the motor turning): the speed terms default to 0 there.
        let road_load = i.has_section("vehicle.road_load");
        let spin = |p: P| match i.get(p) {
            Some(x) => non_negative(p, x),
            None if road_load => Ok(0.0),
            None => non_negative(p, self.num(p)),
        };
        let [cu, inv, fe, ed, c0] = k.losses;
        let losses =
            [non_negative(cu, self.num(cu))?, non_negative(inv, self.num(inv))?, spin(fe)?, spin(ed)?, spin(c0)?];
        // The size the spin losses scale with: sqrt(P_N · 100 kW) (a 100 kW motor keeps its
        // coefficients, a 400 kW one has twice its spin loss, not four times), or P_N itself.
        let spin_power_w = match i.text(k.spin_scaling) {
            Some("rated_power") => p_n,
            _ => (p_n * SPIN_REFERENCE_POWER_W).sqrt(),
        };
        let corner_speed_rad_s = match &curve {
            Curve::Zones(z) => z.base_speed_rad_s,
            Curve::Table { table, .. } => table.peak_power_speed_rad_s(),
        };
        Ok(MotorParts { curve, p_n_w: p_n, rotor_inertia_kg_m2, friction_nm, losses, spin_power_w, corner_speed_rad_s })
    }

    /// `Some(n)` for a `[[motors]]` file of `n` motors, checked: no `[motor]` section, none of
    /// the per-motor `[vehicle]` keys, one motor per axle; `None` for a
    /// `[motor]` file.
    fn motor_entries(&self) -> Result<Option<usize>, ParamError> {
        let i = &self.inputs;
        if !i.has_section("motors[0]") {
            if i.has(P::TractionFrontFraction) {
                return Err(err(
                    P::TractionFrontFraction,
                    self.given_text(P::TractionFrontFraction),
                    "is for [[motors]] files (both axles driven); a [motor] file gives traction.static_drive_axle_fraction",
                ));
            }
            return Ok(None);
        }
        if i.has_section("motor") {
            return Err(err(
                ErrKey::Section("motor"),
                "(given)",
                "a [[motors]] file gives each motor in its own entry; remove [motor]",
            ));
        }
        let per_motor = super::registry::PER_MOTOR_VEHICLE_KEYS;
        if let Some(p) = per_motor.into_iter().find(|p| i.has(*p)) {
            return Err(err(
                p,
                self.given_text(p),
                "in a [[motors]] file this is given per motor, in its [[motors]] entry (motors[k].…)",
            ));
        }
        let n = if i.has_section("motors[1]") { 2 } else { 1 };
        for k in &MOTORS[..n] {
            self.axle_of(k)?;
        }
        if n == 2 && self.axle_of(&MOTORS[0])? == self.axle_of(&MOTORS[1])? {
            let p = MOTORS[1].axle.unwrap_or(MOTORS[1].kind);
            return Err(err(
                p,
                self.given_text(p),
                "both motors on one axle: two motors on one axle are not modelled (give one motor per axle)",
            ));
        }
        Ok(Some(n))
    }

    /// The axle of the `[[motors]]` entry of keys `k`.
    fn axle_of(&self, k: &MotorKeys) -> Result<DriveAxle, ParamError> {
        let p = k.axle.unwrap_or(P::TractionDrive);
        match self.inputs.text(p) {
            Some("front") => Ok(DriveAxle::Front),
            Some("rear") => Ok(DriveAxle::Rear),
            _ => Err(err(p, "(missing)", "give \"front\" or \"rear\"")),
        }
    }

    /// The motor of keys `k`'s `gear_ratio` or `gear_ratios`, checked (`vehicle.*` for a
    /// `[motor]` file).
    fn gear_ratios_of(&self, keys: &MotorKeys) -> Result<Vec<f64>, ParamError> {
        let i = &self.inputs;
        let (one, list) = (keys.gear_ratio, keys.gear_ratios);
        Ok(match (i.get(one), i.list(list)) {
            (Some(_), Some(_)) => {
                return Err(self.conflict(&[one, list], "both given; give one"));
            }
            (Some(g), None) => vec![positive(one, g)?],
            (None, Some(r)) => {
                if r.is_empty() || r.len() > MAX_GEARS {
                    return Err(err(
                        list,
                        format!("{r:?}"),
                        &format!("must list 1 to {MAX_GEARS} ratios, first gear first"),
                    ));
                }
                for (k, &g) in r.iter().enumerate() {
                    let key = if list == P::GearRatios { P::gear_ratio_n(k).unwrap_or(list) } else { list };
                    positive(key, g)?;
                    if k > 0 && g >= r[k - 1] {
                        return Err(err(
                            key,
                            g,
                            &format!(
                                "must be below the ratio before it ({}): gears go from first (highest) to top",
                                r[k - 1]
                            ),
                        ));
                    }
                }
                r.to_vec()
            }
            (None, None) => {
                return Err(err(one, "(missing)", &format!("give {} or {}", one.name(), list.name())));
            }
        })
    }

    /// The shift time and the gearbox mass per extra gear of the motor of keys `k`, checked.
    fn shift_keys_of(&self, k: &MotorKeys) -> Result<(f64, f64), ParamError> {
        let shift_time_s = non_negative(k.shift_time, self.num(k.shift_time))?;
        if shift_time_s > 10.0 {
            return Err(err(k.shift_time, shift_time_s, "must be at most 10 s"));
        }
        Ok((shift_time_s, non_negative(k.gearbox_mass, self.num(k.gearbox_mass))?))
    }

    /// Validate and derive: the single place where `m1`, coupled `m2` and `J1`, `P_N`,
    /// `M_mu` and the traction limit are computed.
    pub fn resolve(&self) -> Result<Config, ParamError> {
        // Every given number within the input scale: checked after the resolution, so that a
        // key's own range check speaks first (`wind_speed_m_s = -1e160: must be within
        // ±100 m/s`), and before its result is used, so that an out-of-scale input that
        // passed every other check (an efficiency of 1e-300) never reaches a metric.
        let scale = |i: &Inputs| {
            i.first_out_of_scale().map(|(p, x)| {
                let why = if x.is_finite() {
                    format!("is out of scale: a physical input is at most {INPUT_MAX_MAGNITUDE:e} in its unit (a unit mistake?)")
                } else {
                    "must be a finite number".to_string()
                };
                err(p, x, &why)
            })
        };
        match self.resolve_inputs() {
            Ok(cfg) => match scale(&self.inputs) {
                None => Ok(cfg),
                Some(e) => Err(e),
            },
            Err(e) => match scale(&self.inputs) {
                Some(s) if s.key != e.key => Err(s),
                _ => Err(e),
            },
        }
    }

    fn resolve_inputs(&self) -> Result<Config, ParamError> {
        let i = &self.inputs;
        let awd = self.motor_entries()?;
        // Motor 0's keys: a `[motor]` file's, or the first `[[motors]]` entry's.
        let k0 = if awd.is_some() { &MOTORS[0] } else { &SINGLE_MOTOR };
        let gear_ratios = self.gear_ratios_of(k0)?;
        let gear_ratio = gear_ratios[0];
        let (shift_time_s, gearbox_mass) = self.shift_keys_of(k0)?;
        // Motor 1's gearbox (two motors): its ratios, shift time and extra mass.
        let gearbox_b = match awd {
            Some(2) => Some((self.gear_ratios_of(&MOTORS[1])?, self.shift_keys_of(&MOTORS[1])?)),
            _ => None,
        };
        let extra_gear_mass = gearbox_mass * (gear_ratios.len() - 1) as f64
            + gearbox_b.as_ref().map_or(0.0, |(r, (_, mass))| mass * (r.len() - 1) as f64);
        let base_m2 = positive(P::BodyMass, self.required(P::BodyMass)?)?;
        // Unpublished for production cars: the documented estimates where the file gives none.
        let m3 = match i.get(P::RotatingMass) {
            Some(x) => non_negative(P::RotatingMass, x)?,
            None => ROTATING_MASS_SHARE * base_m2,
        };
        let d_w = match (self.one_form(P::WheelDiameter, "both given; give one")?, i.text(P::Tyre)) {
            (Some(P::Tyre), Some(t)) => tyre_diameter_m(t)?,
            (Some(_), _) => positive(P::WheelDiameter, self.required(P::WheelDiameter)?)?,
            (None, _) => {
                return Err(err(P::WheelDiameter, "(missing)", "give vehicle.wheel_diameter_m or vehicle.tyre"));
            }
        };
        let rho = non_negative(P::AirDensity, self.num(P::AirDensity))?;
        let c_r = non_negative(P::RollingSpeedCoefficient, self.num(P::RollingSpeedCoefficient))?;
        // Drag, area and rolling coefficient, or the coast-down road load: not both.
        let road = if i.has_section("vehicle.road_load") {
            if let Some(k) =
                [P::DragCoefficient, P::FrontalArea, P::RollingCoefficient].into_iter().find(|p| i.get(*p).is_some())
            {
                return Err(err(
                    k,
                    format!("{} and [vehicle.road_load]", self.given_text(k)),
                    "both given: the road load replaces drag, area and rolling coefficient",
                ));
            }
            Some(self.road_load()?)
        } else {
            None
        };
        let (cd, area, f0) = match road {
            Some(_) => (0.0, 0.0, 0.0),
            None => {
                let need = |k: P| {
                    i.get(k).ok_or_else(|| {
                        err(k, "(missing)", "give it, or the coast-down coefficients [vehicle.road_load]")
                    })
                };
                (
                    non_negative(P::DragCoefficient, need(P::DragCoefficient)?)?,
                    non_negative(P::FrontalArea, need(P::FrontalArea)?)?,
                    non_negative(P::RollingCoefficient, need(P::RollingCoefficient)?)?,
                )
            }
        };
        let speed_limit = match i.get(P::TopSpeedKmh) {
            Some(x) => Some(positive(P::TopSpeedKmh, x)? / 3.6),
            None => None,
        };
        let launch_ramp_s = non_negative(P::LaunchRamp, self.num(P::LaunchRamp))?;
        if launch_ramp_s > 10.0 {
            return Err(err(P::LaunchRamp, launch_ramp_s, "must be at most 10 s"));
        }
        let wind = finite(P::WindSpeed, self.num(P::WindSpeed))?;
        // The drag goes with the square of the relative speed: a wind beyond any storm's
        // overflows it (and gives nonsense long before).
        if wind.abs() > 100.0 {
            return Err(err(P::WindSpeed, shown(wind), "must be within ±100 m/s"));
        }
        let grade = finite(P::GradePercent, self.num(P::GradePercent))?;
        let g = positive(P::Gravity, self.num(P::Gravity))?;
        let motor0 = self.motor_parts(k0)?;
        let second = match awd {
            Some(2) => Some(self.motor_parts(&MOTORS[1])?),
            _ => None,
        };
        let curve = motor0.curve.clone();
        let p_n = motor0.p_n_w;
        // The couplings' body mass follows the installed power: both motors'.
        let p_n_all = p_n + second.as_ref().map_or(0.0, |m| m.p_n_w);
        let continuous_power_w = match i.get(P::ContinuousPowerKw) {
            // Above the envelope's power it changes nothing (the envelope binds first): a scan
            // that varies the motor's size may pass through such cells.
            Some(kw) => Some(positive(P::ContinuousPowerKw, kw)? * 1000.0),
            None => None,
        };

        let m2 = match i.get(P::CouplingBodyMass) {
            Some(rate) => {
                let rate = finite(P::CouplingBodyMass, rate)?;
                let p_ref = finite(P::CouplingReferencePower, i.get(P::CouplingReferencePower).unwrap_or(0.0))?;
                let m2 = base_m2 + rate * (p_n_all - p_ref) / 1000.0;
                if m2 <= 0.0 {
                    return Err(err(P::BodyMass, m2, "coupled body mass m2 must be > 0"));
                }
                m2
            }
            None => base_m2,
        } + extra_gear_mass;
        let j1 = motor0.rotor_inertia_kg_m2;
        let friction = motor0.friction_nm;
        let traction = if i.flag(P::TractionEnabled) == Some(true) {
            let mu = positive(P::TractionFriction, self.required(P::TractionFriction)?)?;
            let h = non_negative(P::TractionCgHeight, self.required(P::TractionCgHeight)?)?;
            let l = positive(P::TractionWheelbase, self.required(P::TractionWheelbase)?)?;
            let (x, drive) = match awd {
                None => {
                    let x = finite(P::TractionStaticFraction, self.required(P::TractionStaticFraction)?)?;
                    if !(x > 0.0 && x <= 1.0) {
                        return Err(err(P::TractionStaticFraction, x, "must be in (0, 1]"));
                    }
                    let drive = match i.text(P::TractionDrive) {
                        Some("front") => DriveAxle::Front,
                        Some("rear") => DriveAxle::Rear,
                        _ => return Err(err(P::TractionDrive, "(missing)", "give \"front\" or \"rear\"")),
                    };
                    (x, drive)
                }
                Some(_) => {
                    // The motors' axles say which axles are driven; the weight split is the
                    // front axle's share.
                    for p in [P::TractionStaticFraction, P::TractionDrive] {
                        if i.has(p) {
                            return Err(err(
                                p,
                                self.given_text(p),
                                "not in a [[motors]] file: each motor's axle says what is driven; give traction.front_axle_load_fraction",
                            ));
                        }
                    }
                    let xf = finite(
                        P::TractionFrontFraction,
                        i.get(P::TractionFrontFraction).ok_or_else(|| {
                            err(P::TractionFrontFraction, "(missing)", "required with [[motors]] and [traction]")
                        })?,
                    )?;
                    if !(xf > 0.0 && xf < 1.0) {
                        return Err(err(P::TractionFrontFraction, xf, "must be in (0, 1)"));
                    }
                    let axle0 = self.axle_of(&MOTORS[0])?;
                    (if axle0 == DriveAxle::Front { xf } else { 1.0 - xf }, axle0)
                }
            };
            Some(Traction {
                friction_coefficient: mu,
                static_drive_axle_fraction: x,
                cg_height_m: h,
                wheelbase_m: l,
                drive,
            })
        } else {
            None
        };
        let energy = self.energy(&motor0)?;
        let map_keys = std::iter::once(k0.map_file).chain(MOTORS[1..].iter().map(|k| k.map_file));
        if let Some(key) = self.maps.iter().zip(map_keys).find_map(|(m, k)| m.as_ref().map(|_| k)) {
            // Not yet combined: the discharge limit's closed form uses the loss model.
            if energy.has_discharge_limit() {
                return Err(self.conflict(
                    &[key, P::BatteryDischargeMax],
                    "an efficiency map with a battery discharge limit is not supported yet; give one",
                ));
            }
        }
        let k = 2.0 * gear_ratio / d_w;
        let motors = match awd {
            None => None,
            Some(_) => {
                let axle0 = self.axle_of(&MOTORS[0])?;
                let flag = |k: &MotorKeys| k.disconnect.and_then(|p| i.flag(p)).unwrap_or(false);
                let second = match second {
                    None => None,
                    Some(m) => {
                        let (gear_ratios_b, (shift_time_b, _)) = gearbox_b.clone().expect("motor 1's gearbox");
                        let ratio = gear_ratios_b[0];
                        let kb = 2.0 * ratio / d_w;
                        Some(super::SecondMotor {
                            gear_ratio: ratio,
                            gear_ratios: gear_ratios_b,
                            shift_time_s: shift_time_b,
                            rotor_inertia_kg_m2: m.rotor_inertia_kg_m2,
                            m1_kg: m.rotor_inertia_kg_m2 * kb * kb,
                            p_n_w: m.p_n_w,
                            friction_torque_nm: m.friction_nm,
                            curve: m.curve,
                            losses: m.losses,
                            spin_power_w: m.spin_power_w,
                            corner_speed_rad_s: m.corner_speed_rad_s,
                            loss_map: self.maps[1].clone(),
                        })
                    }
                };
                let axle1 = if second.is_some() { self.axle_of(&MOTORS[1])? } else { axle0.other() };
                Some(Arc::new(super::Motors {
                    axles: [axle0, axle1],
                    disconnect: [flag(&MOTORS[0]), flag(&MOTORS[1])],
                    second,
                }))
            }
        };
        // Both rotors as masses on the body (m1 = sum of J_k k_k^2).
        let m1 = j1 * k * k + motors.as_ref().and_then(|m| m.second.as_ref()).map_or(0.0, |b| b.m1_kg);
        let (road_a_n, road_b_n_s_m, road_c_kg_m) = match road {
            Some(abc) => abc,
            None => {
                let f0m2g = f0 * m2 * g;
                // The paper's 1/161 in its own form, so that default results stay bit for bit.
                let b = if c_r == 1.0 / 161.0 { f0m2g * 3.6 / 161.0 } else { f0m2g * 3.6 * c_r };
                (f0m2g, b, 0.5 * rho * cd * area)
            }
        };
        let cfg = Config {
            road_a_n,
            road_b_n_s_m,
            road_c_kg_m,
            speed_limit_m_s: speed_limit,
            launch_ramp_s,
            continuous_power_w,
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
            loss_map: self.maps[0].clone(),
            ocv: self.ocv.clone(),
            motors,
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
            if !value.is_finite() || (value == 0.0 && name == "inv_mass_1_kg") {
                return Err(err(
                    ErrKey::Derived(name),
                    value,
                    "is not a finite number: the inputs are out of any physical range (check masses, speeds and torques)",
                ));
            }
        }
        if let Some(t) = cfg.traction {
            // With rear drive, load transfer adds load as the car accelerates; the closed form
            // needs 1 − mu m2 h / (L m) > 0 (otherwise the tyres could never slip).
            let q = t.friction_coefficient * cfg.m2_kg * t.cg_height_m / (t.wheelbase_m * cfg.m_total_kg);
            if (t.drive == DriveAxle::Rear || cfg.second().is_some()) && q >= 1.0 {
                return Err(err(
                    P::TractionCgHeight,
                    t.cg_height_m,
                    "mu·h/L too large: the rear-drive traction limit is unbounded",
                ));
            }
        }
        Ok(cfg)
    }
}

/// Read a torque table from CSV text: blank lines and `#` comments skipped; an optional
/// header names the columns (`w_rad_s` or `speed_rpm`, and `torque_nm`, in either order),
/// without one the columns are `w_rad_s,torque_nm`. Errors name the line.
pub fn parse_table_csv(text: &str) -> Result<TorqueTable, TableError> {
    use super::csv::{self, Header, Sep};
    let mut pts = Vec::new();
    // (speed column, its scale to rad/s, torque column)
    let mut cols: Option<(usize, f64, usize)> = None;
    let mut sep: Option<Sep> = None;
    for (line, text_line) in csv::lines(text) {
        let sep = *sep.get_or_insert_with(|| Sep::of(text_line));
        let cells = sep.cells(text_line);
        let numbers: Option<Vec<f64>> = cells.iter().map(|c| sep.number(c)).collect();
        let Some(numbers) = numbers else {
            if pts.is_empty() && cols.is_none() {
                // The header, by the one rule of every table file ([`csv::Header`]).
                let heads: Vec<Header> = cells.iter().map(|c| Header::of(c)).collect();
                let find = |q: &str, units: &[&str]| heads.iter().position(|h| h.is(q, units));
                let bad = || TableError::CsvHeader { line };
                let rad_s = find("w", &csv::RAD_S).or_else(|| find("speed", &csv::RAD_S));
                let (w, scale) = match (rad_s, find("speed", &csv::RPM)) {
                    (Some(j), None) => (j, 1.0),
                    (None, Some(j)) => (j, std::f64::consts::PI / 30.0),
                    _ => return Err(bad()),
                };
                let m = find("torque", &csv::NM).ok_or_else(bad)?;
                if cells.len() != 2 {
                    return Err(bad());
                }
                cols = Some((w, scale, m));
                continue;
            }
            return Err(TableError::CsvLine { line });
        };
        let (w, scale, m) = cols.unwrap_or((0, 1.0, 1));
        if numbers.len() != 2 {
            return Err(TableError::CsvLine { line });
        }
        pts.push((numbers[w] * scale, numbers[m]));
    }
    TorqueTable::new(&pts)
}
