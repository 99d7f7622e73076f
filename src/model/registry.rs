//! The parameter registry: every input key of a scan file's physical sections (`[vehicle]`,
//! `[vehicle.road_load]`, `[motor]`, `[motor.losses]`, `[couplings]`, `[traction]`,
//! `[battery]`) declared once, with its kind, label and unit, its default and when it is
//! required. The settings keys whose defaults `validate` reports (`[simulation]`, `[scan]`)
//! are rows too.
//!
//! Derived from the rows, with no second list anywhere: [`ParamPath`] (one variant per row),
//! the numeric paths that `--set`, axes, design variables and couplings name, the parse of the
//! physical sections into a [`Design`]'s [`Inputs`] (unknown keys and wrong types refused),
//! [`Inputs::get`] / [`Inputs::set`], the missing-key report ([`missing_keys`]) and the
//! defaults a file relies on ([`defaults_applied`]). A new parameter is one row here and its
//! use in the resolution ([`super::params`]).
//!
//! [`Design`]: super::Design

use std::sync::Arc;

/// What a key holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A number: a `--set` path, a grid axis, a design variable.
    Number,
    /// Element `k` of the number list `list` (`vehicle.gear_ratios[k]`): numeric like
    /// [`Kind::Number`], stored in the list.
    Element { list: ParamPath, index: usize },
    /// A string (a tyre size, a file name).
    Text,
    /// `true` / `false`.
    Flag,
    /// A list of numbers.
    List,
    /// A list of `[x, y]` points.
    Points,
    /// One of these words.
    Choice(&'static [&'static str]),
}

impl Kind {
    /// Whether the key is numeric (a `--set` path, axis or design variable).
    pub const fn is_numeric(self) -> bool {
        matches!(self, Kind::Number | Kind::Element { .. })
    }
}

/// When a default counts as applied (and is reported by `validate`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum When {
    Always,
    /// The file evaluates drive cycles.
    Cycles,
    /// The file evaluates drive cycles, or has this key or section.
    CyclesOr(&'static str),
    /// The file has this section.
    With(&'static str),
    /// The file lacks this key or section.
    Without(&'static str),
}

/// A key's default: its value where numeric, the text `validate` prints, and when it counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fallback {
    pub value: Option<f64>,
    pub text: &'static str,
    pub when: When,
}

/// When a key is required (checked in its section, where the section is given).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Need {
    Optional,
    Always,
    /// Unless one of these keys or sections is given.
    Unless(&'static [&'static str]),
    /// For these `motor.kind`s, unless one of these keys is given.
    ForKinds(&'static [&'static str], &'static [&'static str]),
    /// Whenever its section is given.
    InSection,
}

/// One input key.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Key {
    pub path: &'static str,
    pub kind: Kind,
    /// Label with unit, for axes and tables (`body mass m2 [kg]`).
    pub label: &'static str,
    pub unit: &'static str,
    pub default: Option<Fallback>,
    pub need: Need,
    /// The `motor.kind`s the key is for (empty: any).
    pub for_kinds: &'static [&'static str],
    /// The key this one is a datasheet form of (`motor.max_speed_rpm` of
    /// `motor.max_speed_rad_s`): a file gives one of them, and either satisfies a requirement.
    pub form_of: Option<ParamPath>,
}

const fn key(path: &'static str, kind: Kind, label: &'static str, unit: &'static str) -> Key {
    Key { path, kind, label, unit, default: None, need: Need::Optional, for_kinds: &[], form_of: None }
}
const fn num(path: &'static str, label: &'static str, unit: &'static str) -> Key {
    key(path, Kind::Number, label, unit)
}
const fn gear(index: usize, label: &'static str, path: &'static str) -> Key {
    key(path, Kind::Element { list: ParamPath::GearRatios, index }, label, "-")
}

/// Element `index` of motor `k`'s `motors[k].gear_ratios` (a `[[motors]]` entry's gearbox).
const fn motor_gear(list: ParamPath, index: usize, label: &'static str, path: &'static str) -> Key {
    key(path, Kind::Element { list, index }, label, "-")
}

impl Key {
    const fn default(mut self, value: f64, text: &'static str) -> Key {
        self.default = Some(Fallback { value: Some(value), text, when: When::Always });
        self
    }
    const fn default_text(mut self, text: &'static str) -> Key {
        self.default = Some(Fallback { value: None, text, when: When::Always });
        self
    }
    const fn when(mut self, when: When) -> Key {
        if let Some(f) = &mut self.default {
            f.when = when;
        }
        self
    }
    const fn need(mut self, need: Need) -> Key {
        self.need = need;
        self
    }
    const fn for_kinds(mut self, kinds: &'static [&'static str]) -> Key {
        self.for_kinds = kinds;
        self
    }
    const fn form_of(mut self, base: ParamPath) -> Key {
        self.form_of = Some(base);
        self
    }

    /// The section the key is in (`vehicle.road_load` for `vehicle.road_load.a_n`).
    pub fn section(&self) -> &'static str {
        self.path.rsplit_once('.').map_or("", |(s, _)| s)
    }
}

const ZONES: &[&str] = &["pmsm", "induction"];

/// A key of motor `k` of a `[[motors]]` file, `motors[k].<name>`, labelled `motor k …`.
macro_rules! mkey {
    ($k:literal, $name:literal, $kind:expr, $label:literal, $unit:literal) => {
        key(concat!("motors[", $k, "].", $name), $kind, concat!("motor ", $k, " ", $label), $unit)
    };
}

/// A key of the registry: its index in [`keys`]. The shared and one-motor keys are named
/// constants (`ParamPath::BodyMass`); a `[[motors]]` entry's key is
/// [`ParamPath::motor`]`(k, MotorKey::…)`, one template row expanded for every motor.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ParamPath(u16);

impl std::fmt::Debug for ParamPath {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ParamPath({:?})", self.name())
    }
}

macro_rules! registry {
    ($($(#[$doc:meta])* $id:ident = $row:expr;)*) => {
        /// The indices of the shared and one-motor keys.
        #[allow(non_camel_case_types, dead_code, clippy::upper_case_acronyms, clippy::enum_variant_names)]
        #[repr(u16)]
        enum Base {
            $($id,)*
        }

        #[allow(non_upper_case_globals)]
        impl ParamPath {
            $($(#[$doc])* pub const $id: ParamPath = ParamPath(Base::$id as u16);)*
        }

        /// The rows of the shared and one-motor keys, in [`ParamPath`]'s order.
        const BASE_KEYS: &[Key] = &[$($row,)*];
    };
}

macro_rules! motor_template {
    ($($(#[$doc:meta])* $id:ident = $row:expr;)*) => {
        /// A key of a `[[motors]]` entry, `motors[k].<key>`: one row of the template,
        /// written for motor 0 and expanded for every motor ([`keys`]).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum MotorKey {
            $($(#[$doc])* $id,)*
        }

        impl MotorKey {
            /// Every per-motor key, in template order.
            pub const ALL: &'static [MotorKey] = &[$(MotorKey::$id,)*];
        }

        /// The template: motor 0's rows (`motors[0].…`, labelled `motor 0 …`).
        const MOTOR_TEMPLATE: &[Key] = &[$($row,)*];
    };
}

// The order is the order of `validate`'s "defaults applied" and of the missing-key report:
// physical sections first, settings rows where their defaults are reported, the loss
// coefficients last.
registry! {
    GearRatio = num("vehicle.gear_ratio", "gear ratio i [-]", "-").need(Need::Unless(&["vehicle.gear_ratios", "motors[0]"]));
    /// A multi-speed gearbox's ratios, first gear first, strictly decreasing.
    GearRatios = key("vehicle.gear_ratios", Kind::List, "gear ratios [-]", "-");
    GearRatio0 = gear(0, "first gear ratio i_1 [-]", "vehicle.gear_ratios[0]");
    GearRatio1 = gear(1, "second gear ratio i_2 [-]", "vehicle.gear_ratios[1]");
    GearRatio2 = gear(2, "third gear ratio i_3 [-]", "vehicle.gear_ratios[2]");
    GearRatio3 = gear(3, "fourth gear ratio i_4 [-]", "vehicle.gear_ratios[3]");
    ShiftTime = num("vehicle.shift_time_s", "shift time [s]", "s").default(0.0, "0").when(When::With("vehicle.gear_ratios"));
    GearboxMass = num("vehicle.gearbox_mass_kg_per_extra_gear", "gearbox mass per extra gear [kg]", "kg")
        .default(0.0, "0").when(When::With("vehicle.gear_ratios"));
    BodyMass = num("vehicle.body_mass_kg", "body mass m2 [kg]", "kg").need(Need::Always);
    RotatingMass = num("vehicle.rotating_mass_kg", "rotating mass m3 [kg]", "kg")
        .default_text("4 % of vehicle.body_mass_kg (wheels, tyres and discs as an equivalent mass: 3-5 % in cars)");
    DragCoefficient = num("vehicle.drag_coefficient", "drag coefficient Cd [-]", "-")
        .need(Need::Unless(&["vehicle.road_load"]));
    FrontalArea = num("vehicle.frontal_area_m2", "frontal area A [m^2]", "m^2").need(Need::Unless(&["vehicle.road_load"]));
    WheelDiameter = num("vehicle.wheel_diameter_m", "wheel diameter d_w [m]", "m").need(Need::Always);
    /// ISO metric tyre size (`215/55R17`): the wheel diameter.
    Tyre = key("vehicle.tyre", Kind::Text, "tyre size", "").form_of(ParamPath::WheelDiameter);
    RollingCoefficient = num("vehicle.rolling_coefficient", "rolling coefficient f0 [-]", "-")
        .need(Need::Unless(&["vehicle.road_load"]));
    RotorInertia = num("vehicle.rotor_inertia_kg_m2", "rotor inertia J1 [kg m^2]", "kg m^2")
        .default_text("0.05 kg m^2 per 100 kW of P_N (the paper's coupling)")
        .when(When::Without("couplings.rotor_inertia_kg_m2_per_kw"));
    DriveEfficiency = num("vehicle.drive_efficiency", "drive efficiency eta [-]", "-")
        .default(0.97, "0.97 (M_mu = M_max (1 - eta))").when(When::Without("vehicle.friction_torque_nm"));
    FrictionTorque = num("vehicle.friction_torque_nm", "friction torque M_mu [Nm]", "Nm");
    AirDensity = num("vehicle.air_density_kg_m3", "air density rho [kg/m^3]", "kg/m^3").default(1.225, "1.225");
    Gravity = num("vehicle.gravity_m_s2", "gravity g [m/s^2]", "m/s^2").default(9.81, "9.81");
    WindSpeed = num("vehicle.wind_speed_m_s", "wind speed v_w [m/s]", "m/s").default(0.0, "0");
    GradePercent = num("vehicle.grade_percent", "grade [%]", "%").default(0.0, "0");
    TopSpeedKmh = num("vehicle.top_speed_kmh", "top-speed limiter [km/h]", "km/h");
    LaunchRamp = num("vehicle.launch_ramp_s", "launch torque ramp [s]", "s").default(0.0, "0 (full torque at once)");
    /// `F_r = f0 (1 + c v_kmh) m2 g`: the paper's 1/161; 0 gives a constant coefficient.
    RollingSpeedCoefficient = num("vehicle.rolling_speed_coefficient_per_kmh", "rolling speed coefficient [1/(km/h)]", "1/(km/h)")
        .default(1.0 / 161.0, "1/161 (the paper's)").when(When::Without("vehicle.road_load"));
    RoadA = num("vehicle.road_load.a_n", "road load A [N]", "N");
    RoadB = num("vehicle.road_load.b_n_per_m_s", "road load B [N s/m]", "N s/m");
    RoadC = num("vehicle.road_load.c_n_per_m2_s2", "road load C [N s^2/m^2]", "N s^2/m^2");
    RoadALbf = num("vehicle.road_load.a_lbf", "road load A [lbf]", "lbf").form_of(ParamPath::RoadA);
    RoadBLbf = num("vehicle.road_load.b_lbf_per_mph", "road load B [lbf/mph]", "lbf/mph").form_of(ParamPath::RoadB);
    RoadCLbf = num("vehicle.road_load.c_lbf_per_mph2", "road load C [lbf/mph^2]", "lbf/mph^2").form_of(ParamPath::RoadC);
    MotorKind = key("motor.kind", Kind::Choice(&["pmsm", "induction", "table"]), "motor kind", "").need(Need::Always);
    MaxTorque = num("motor.max_torque_nm", "peak torque M_max [Nm]", "Nm").need(Need::ForKinds(ZONES, &[]));
    MaxSpeed = num("motor.max_speed_rad_s", "max motor speed w_max [rad/s]", "rad/s").need(Need::ForKinds(ZONES, &[]));
    MaxSpeedRpm = num("motor.max_speed_rpm", "max motor speed [rpm]", "rpm").form_of(ParamPath::MaxSpeed);
    /// The corner speed `w_N` (`w_1` of an induction motor), or one of its three forms.
    BaseSpeed = num("motor.base_speed_rad_s", "base speed w_N [rad/s]", "rad/s").need(Need::ForKinds(ZONES, &[]));
    BaseSpeedRpm = num("motor.base_speed_rpm", "base speed [rpm]", "rpm").form_of(ParamPath::BaseSpeed);
    ZoneRatio = num("motor.zone_ratio", "zone ratio w_max/w_N [-]", "-").for_kinds(&["pmsm"]).form_of(ParamPath::BaseSpeed);
    /// With the peak torque, the corner speed `w_N = P / M_max`.
    MaxPowerKw = num("motor.max_power_kw", "peak power [kW]", "kW").form_of(ParamPath::BaseSpeed);
    ContinuousPowerKw = num("motor.continuous_power_kw", "continuous power rating [kW]", "kW");
    ConstantPowerEnd = num("motor.constant_power_end_rad_s", "constant-power end w_2 [rad/s]", "rad/s")
        .need(Need::ForKinds(&["induction"], &[])).for_kinds(&["induction"]);
    /// Table points `[[w_rad_s, torque_nm], ...]`.
    Points = key("motor.points", Kind::Points, "torque table points", "").need(Need::ForKinds(&["table"], &[]))
        .for_kinds(&["table"]);
    /// Table points from a CSV file beside the scan file.
    TableFile = key("motor.file", Kind::Text, "torque table file", "").for_kinds(&["table"]).form_of(ParamPath::Points);
    CouplingReferencePower = num("couplings.reference_power_w", "coupling reference power [W]", "W");
    CouplingBodyMass = num("couplings.body_mass_kg_per_kw", "body mass per kW [kg/kW]", "kg/kW");
    CouplingRotorInertia = num("couplings.rotor_inertia_kg_m2_per_kw", "rotor inertia per kW [kg m^2/kW]", "kg m^2/kW");
    TractionEnabled = key("traction.enabled", Kind::Flag, "tyre limit on", "");
    TractionFriction = num("traction.friction_coefficient", "tyre friction mu [-]", "-").need(Need::InSection);
    TractionStaticFraction = num("traction.static_drive_axle_fraction", "driven-axle load share [-]", "-")
        .need(Need::Unless(&["motors[0]"]));
    /// With two motors (both axles driven): the front axle's static share of the weight.
    TractionFrontFraction = num("traction.front_axle_load_fraction", "front-axle load share [-]", "-");
    TractionCgHeight = num("traction.cg_height_m", "CG height h [m]", "m").need(Need::InSection);
    TractionWheelbase = num("traction.wheelbase_m", "wheelbase L [m]", "m").need(Need::InSection);
    TractionDrive = key("traction.drive", Kind::Choice(&["front", "rear"]), "driven axle", "").need(Need::Unless(&["motors[0]"]));
    SimIntegrator = key("simulation.integrator", Kind::Choice(&["euler", "rk4"]), "integrator", "").default_text("euler");
    SimDt = num("simulation.dt_s", "time step [s]", "s").default(0.01, "0.01");
    SimTEnd = num("simulation.t_end_s", "simulated time [s]", "s").default(30.0, "30");
    SimEvents = key("simulation.events", Kind::Choice(&["interpolate", "sample"]), "event times", "").default_text("interpolate");
    BatteryUsable = num("battery.usable_kwh", "usable battery energy [kWh]", "kWh");
    BatteryRoundTrip = num("battery.round_trip_efficiency", "battery round-trip efficiency [-]", "-")
        .default(0.95, "0.95 (1 with battery.internal_resistance_ohm: the resistance carries the loss)").when(When::Cycles);
    BatteryNominalVoltage = num("battery.nominal_voltage_v", "battery nominal voltage [V]", "V");
    BatteryResistance = num("battery.internal_resistance_ohm", "battery internal resistance [ohm]", "ohm");
    BatteryReserveSoc = num("battery.reserve_soc", "reserve state of charge ending the range run [-]", "-")
        .default(0.0, "0 (the usable energy is the whole window)").when(When::With("battery.usable_kwh"));
    OcvFile = key("battery.ocv.file", Kind::Text, "open-circuit voltage table file", "");
    BatteryAux = num("battery.aux_power_w", "auxiliary power [W]", "W").default(300.0, "300").when(When::Cycles);
    BatteryRegenMax = num("battery.regen_max_power_w", "regeneration limit [W]", "W").default_text("no limit").when(When::Cycles);
    ChargerEfficiency = num("charger.efficiency", "charger efficiency, wall to battery [-]", "-")
        .default(0.86, "0.86 (AC charging; FASTSim's default)").when(When::Cycles);
    BatteryDischargeMax = num("battery.max_discharge_power_kw", "battery discharge limit [kW]", "kW");
    BatteryChargeMax = num("battery.max_charge_power_kw", "battery charge limit [kW]", "kW").default_text("no limit").when(When::Cycles);
    ScanStarts = num("scan.starts", "Nelder-Mead starts per objective", "").default(5.0, "5").when(When::With("scan"));
    LossCopper = num("motor.losses.copper", "copper loss coefficient [-]", "-").default(0.035, "0.035").when(When::CyclesOr("battery.max_discharge_power_kw"));
    LossInverter = num("motor.losses.inverter", "inverter loss coefficient [-]", "-").default(0.01, "0.01").when(When::CyclesOr("battery.max_discharge_power_kw"));
    LossIron = num("motor.losses.iron", "iron loss coefficient [-]", "-")
        .default(0.003, "0.003 (0 with [vehicle.road_load]: inside A/B/C)").when(When::CyclesOr("battery.max_discharge_power_kw"));
    LossEddy = num("motor.losses.eddy", "eddy loss coefficient [-]", "-")
        .default(0.0003, "0.0003 (0 with [vehicle.road_load]: inside A/B/C)").when(When::CyclesOr("battery.max_discharge_power_kw"));
    LossConstant = num("motor.losses.constant", "constant loss coefficient [-]", "-").default(0.0, "0").when(When::CyclesOr("battery.max_discharge_power_kw"));
    MapFile = key("motor.efficiency_map.file", Kind::Text, "efficiency map file", "");
    LossSpinScaling = key("motor.losses.spin_scaling", Kind::Choice(&["sqrt", "rated_power"]), "spin-loss size", "")
        .default_text("sqrt (sqrt(P_N 100 kW))").when(When::CyclesOr("battery.max_discharge_power_kw"));
}

// The motors of a `[[motors]]` file (all-wheel drive): `motors[k].<key>`, each the twin of a
// `[motor]` or per-motor `[vehicle]` key above, written once for motor 0.
motor_template! {
    Kind = mkey!(0, "kind", Kind::Choice(&["pmsm", "induction", "table"]), "kind", "").need(Need::InSection);
    Axle = mkey!(0, "axle", Kind::Choice(&["front", "rear"]), "axle", "").need(Need::InSection);
    Disconnect = mkey!(0, "disconnect", Kind::Flag, "disconnect clutch", "");
    GearRatio = mkey!(0, "gear_ratio", Kind::Number, "gear ratio i [-]", "-").need(Need::Unless(&["motors[0].gear_ratios"]));
    GearRatios = mkey!(0, "gear_ratios", Kind::List, "gear ratios [-]", "-");
    GearRatio0 = motor_gear(ParamPath::motor(0, MotorKey::GearRatios), 0, "motor 0 first gear ratio [-]", "motors[0].gear_ratios[0]");
    GearRatio1 = motor_gear(ParamPath::motor(0, MotorKey::GearRatios), 1, "motor 0 second gear ratio [-]", "motors[0].gear_ratios[1]");
    GearRatio2 = motor_gear(ParamPath::motor(0, MotorKey::GearRatios), 2, "motor 0 third gear ratio [-]", "motors[0].gear_ratios[2]");
    GearRatio3 = motor_gear(ParamPath::motor(0, MotorKey::GearRatios), 3, "motor 0 fourth gear ratio [-]", "motors[0].gear_ratios[3]");
    ShiftTime = mkey!(0, "shift_time_s", Kind::Number, "shift time [s]", "s").default(0.0, "0").when(When::With("motors[0].gear_ratios"));
    GearboxMass = mkey!(0, "gearbox_mass_kg_per_extra_gear", Kind::Number, "gearbox mass per extra gear [kg]", "kg")
        .default(0.0, "0").when(When::With("motors[0].gear_ratios"));
    RotorInertia = mkey!(0, "rotor_inertia_kg_m2", Kind::Number, "rotor inertia J [kg m^2]", "kg m^2")
        .default_text("0.05 kg m^2 per 100 kW of the motor's P_N (the paper's coupling)")
        .when(When::Without("couplings.rotor_inertia_kg_m2_per_kw"));
    DriveEfficiency = mkey!(0, "drive_efficiency", Kind::Number, "drive efficiency eta [-]", "-")
        .default(0.97, "0.97 (M_mu = M_max (1 - eta))").when(When::Without("motors[0].friction_torque_nm"));
    FrictionTorque = mkey!(0, "friction_torque_nm", Kind::Number, "friction torque M_mu [Nm]", "Nm");
    MaxTorque = mkey!(0, "max_torque_nm", Kind::Number, "peak torque M_max [Nm]", "Nm").need(Need::ForKinds(ZONES, &[]));
    MaxSpeed = mkey!(0, "max_speed_rad_s", Kind::Number, "max speed w_max [rad/s]", "rad/s").need(Need::ForKinds(ZONES, &[]));
    MaxSpeedRpm = mkey!(0, "max_speed_rpm", Kind::Number, "max speed [rpm]", "rpm").form_of(ParamPath::motor(0, MotorKey::MaxSpeed));
    BaseSpeed = mkey!(0, "base_speed_rad_s", Kind::Number, "base speed w_N [rad/s]", "rad/s").need(Need::ForKinds(ZONES, &[]));
    BaseSpeedRpm = mkey!(0, "base_speed_rpm", Kind::Number, "base speed [rpm]", "rpm").form_of(ParamPath::motor(0, MotorKey::BaseSpeed));
    ZoneRatio = mkey!(0, "zone_ratio", Kind::Number, "zone ratio w_max/w_N [-]", "-").for_kinds(&["pmsm"]).form_of(ParamPath::motor(0, MotorKey::BaseSpeed));
    MaxPowerKw = mkey!(0, "max_power_kw", Kind::Number, "peak power [kW]", "kW").form_of(ParamPath::motor(0, MotorKey::BaseSpeed));
    ConstantPowerEnd = mkey!(0, "constant_power_end_rad_s", Kind::Number, "constant-power end w_2 [rad/s]", "rad/s")
        .need(Need::ForKinds(&["induction"], &[])).for_kinds(&["induction"]);
    Points = mkey!(0, "points", Kind::Points, "torque table points", "").need(Need::ForKinds(&["table"], &[]))
        .for_kinds(&["table"]);
    TableFile = mkey!(0, "file", Kind::Text, "torque table file", "").for_kinds(&["table"]).form_of(ParamPath::motor(0, MotorKey::Points));
    MapFile = mkey!(0, "efficiency_map.file", Kind::Text, "efficiency map file", "");
    LossCopper = mkey!(0, "losses.copper", Kind::Number, "copper loss coefficient [-]", "-").default(0.035, "0.035").when(When::CyclesOr("battery.max_discharge_power_kw"));
    LossInverter = mkey!(0, "losses.inverter", Kind::Number, "inverter loss coefficient [-]", "-").default(0.01, "0.01").when(When::CyclesOr("battery.max_discharge_power_kw"));
    LossIron = mkey!(0, "losses.iron", Kind::Number, "iron loss coefficient [-]", "-").default(0.003, "0.003 (0 with [vehicle.road_load]: inside A/B/C)").when(When::CyclesOr("battery.max_discharge_power_kw"));
    LossEddy = mkey!(0, "losses.eddy", Kind::Number, "eddy loss coefficient [-]", "-").default(0.0003, "0.0003 (0 with [vehicle.road_load]: inside A/B/C)").when(When::CyclesOr("battery.max_discharge_power_kw"));
    LossConstant = mkey!(0, "losses.constant", Kind::Number, "constant loss coefficient [-]", "-").default(0.0, "0").when(When::CyclesOr("battery.max_discharge_power_kw"));
    LossSpinScaling = mkey!(0, "losses.spin_scaling", Kind::Choice(&["sqrt", "rated_power"]), "spin-loss size", "")
        .default_text("sqrt (sqrt(P_N 100 kW))").when(When::CyclesOr("battery.max_discharge_power_kw"));
}

/// How many keys the registry has: the shared and one-motor keys, then the template once for
/// every motor.
pub const N_KEYS: usize = BASE_KEYS.len() + MAX_MOTORS * MotorKey::ALL.len();

const ALL_KEYS: [ParamPath; N_KEYS] = {
    let mut a = [ParamPath(0); N_KEYS];
    let mut i = 0;
    while i < N_KEYS {
        a[i] = ParamPath(i as u16);
        i += 1;
    }
    a
};

impl ParamPath {
    /// Every key, in order.
    pub const ALL: &'static [ParamPath] = &ALL_KEYS;

    /// Key `key` of motor `k` of a `[[motors]]` file (`motors[k].<key>`).
    pub const fn motor(k: usize, key: MotorKey) -> ParamPath {
        ParamPath((BASE_KEYS.len() + k * MotorKey::ALL.len() + key as usize) as u16)
    }

    /// `Some((k, key))` where this is key `key` of motor `k` of a `[[motors]]` file.
    pub const fn motor_key(self) -> Option<(usize, MotorKey)> {
        let i = self.0 as usize;
        if i < BASE_KEYS.len() {
            return None;
        }
        let n = MotorKey::ALL.len();
        Some(((i - BASE_KEYS.len()) / n, MotorKey::ALL[(i - BASE_KEYS.len()) % n]))
    }
}

/// Every key's row, in [`ParamPath`]'s order: the shared and one-motor keys, then the
/// template expanded for each motor ([`for_motor`]). Made once per process.
pub fn keys() -> &'static [Key] {
    static KEYS: std::sync::OnceLock<Vec<Key>> = std::sync::OnceLock::new();
    KEYS.get_or_init(|| {
        let mut v = BASE_KEYS.to_vec();
        for k in 0..MAX_MOTORS {
            v.extend(MOTOR_TEMPLATE.iter().map(|r| for_motor(r, k)));
        }
        v
    })
}

/// A template row (motor 0's) as motor `k`'s: `motors[0]` → `motors[k]` in its path and in
/// every key it names, `motor 0` → `motor k` in its label, its list and base key motor `k`'s.
fn for_motor(r: &Key, k: usize) -> Key {
    if k == 0 {
        return *r;
    }
    let to = |s: &'static str| -> &'static str {
        if s.contains("motors[0]") || s.starts_with("motor 0 ") {
            let t = s.replace("motors[0]", &format!("motors[{k}]")).replacen("motor 0 ", &format!("motor {k} "), 1);
            Box::leak(t.into_boxed_str())
        } else {
            s
        }
    };
    let names = |ks: &'static [&'static str]| -> &'static [&'static str] {
        Box::leak(ks.iter().map(|s| to(s)).collect::<Vec<_>>().into_boxed_slice())
    };
    let shift = |p: ParamPath| match p.motor_key() {
        Some((0, m)) => ParamPath::motor(k, m),
        _ => p,
    };
    Key {
        path: to(r.path),
        label: to(r.label),
        kind: match r.kind {
            Kind::Element { list, index } => Kind::Element { list: shift(list), index },
            other => other,
        },
        default: r.default.map(|f| Fallback {
            when: match f.when {
                When::With(s) => When::With(to(s)),
                When::Without(s) => When::Without(to(s)),
                When::CyclesOr(s) => When::CyclesOr(to(s)),
                w => w,
            },
            ..f
        }),
        need: match r.need {
            Need::Unless(ks) => Need::Unless(names(ks)),
            Need::ForKinds(kinds, unless) => Need::ForKinds(kinds, names(unless)),
            n => n,
        },
        unit: r.unit,
        for_kinds: r.for_kinds,
        form_of: r.form_of.map(shift),
    }
}

/// The sections a [`Design`](super::Design) is read from (the rest of a scan file is
/// settings, read by `scan::file`).
pub fn design_sections() -> &'static [&'static str] {
    static S: std::sync::OnceLock<Vec<&'static str>> = std::sync::OnceLock::new();
    S.get_or_init(|| {
        let mut v = vec!["vehicle", "motor", "couplings", "traction", "battery", "charger"];
        v.extend((0..MAX_MOTORS).map(motor_section));
        v
    })
}

/// `motors[k]`, the section of entry `k` of a `[[motors]]` array.
pub fn motor_section(k: usize) -> &'static str {
    ParamPath::motor(k, MotorKey::Kind).key().section()
}

/// Tables inside design sections.
fn subsections() -> &'static [&'static str] {
    static S: std::sync::OnceLock<Vec<&'static str>> = std::sync::OnceLock::new();
    S.get_or_init(|| {
        let mut v = vec!["vehicle.road_load", "motor.losses", "motor.efficiency_map", "battery.ocv"];
        for k in 0..MAX_MOTORS {
            v.push(ParamPath::motor(k, MotorKey::LossCopper).key().section());
            v.push(ParamPath::motor(k, MotorKey::MapFile).key().section());
        }
        v
    })
}

/// The `[vehicle]` keys a `[motor]` file gives for its one motor, which a `[[motors]]` file
/// gives per motor (in each entry) instead.
pub const PER_MOTOR_VEHICLE_KEYS: [ParamPath; 8] = [
    ParamPath::GearRatio,
    ParamPath::GearRatios,
    ParamPath::ShiftTime,
    ParamPath::GearboxMass,
    ParamPath::RotorInertia,
    ParamPath::DriveEfficiency,
    ParamPath::FrictionTorque,
    ParamPath::ContinuousPowerKw,
];

/// Whether a key applies to a tree: a `[[motors]]` entry's keys only where the tree has that
/// entry, a `[motor]` file's motor keys (its `[motor]` section and
/// [`PER_MOTOR_VEHICLE_KEYS`]) only where it has no `[[motors]]`.
fn applies_to(tree: &toml::Table, k: &Key) -> bool {
    let top = k.section().split('.').next().unwrap_or("");
    let motors = tree.contains_key("motors[0]");
    if top.starts_with("motors[") {
        return tree.contains_key(top);
    }
    !(motors && (top == "motor" || PER_MOTOR_VEHICLE_KEYS.iter().any(|p| p.key().path == k.path)))
}

/// Most motors of a `[[motors]]` file.
pub const MAX_MOTORS: usize = 2;

/// Name the entries of a `[[motors]]` array `motors[0]`, `motors[1]` in the tree (the paths
/// `--set`, axes and design variables use), so that the registry reads each entry as a
/// section. Errors: not an array of tables, or more than [`MAX_MOTORS`] entries.
pub fn split_motors(tree: &mut toml::Table) -> Result<(), ReadError> {
    let Some(v) = tree.remove("motors") else { return Ok(()) };
    let bad = |m: String| ReadError { path: "motors".into(), message: m };
    let toml::Value::Array(entries) = v else {
        return Err(bad(format!("invalid type: {}, expected an array of tables [[motors]]", type_name(&v))));
    };
    if entries.is_empty() || entries.len() > MAX_MOTORS {
        return Err(bad(format!(
            "{} entries: give one or two [[motors]] (one per axle; two motors on one axle are not modelled)",
            entries.len()
        )));
    }
    for (k, e) in entries.into_iter().enumerate() {
        let toml::Value::Table(t) = e else {
            return Err(bad(format!("entry {k}: invalid type: {}, expected a table", type_name(&e))));
        };
        tree.insert(format!("motors[{k}]"), toml::Value::Table(t));
    }
    Ok(())
}

impl ParamPath {
    /// The key's row.
    pub fn key(self) -> &'static Key {
        &keys()[self.0 as usize]
    }

    /// The key of a path (any kind).
    pub fn find(path: &str) -> Option<ParamPath> {
        ParamPath::ALL.iter().copied().find(|p| p.key().path == path)
    }

    /// A numeric key of a design section (what `--set`, axes and design variables name).
    pub fn parse(path: &str) -> Option<ParamPath> {
        ParamPath::find(path).filter(|p| p.is_numeric() && p.is_design())
    }

    /// Every numeric design path, in order.
    pub fn all_names() -> Vec<&'static str> {
        ParamPath::ALL.iter().filter(|p| p.is_numeric() && p.is_design()).map(|p| p.key().path).collect()
    }

    pub fn name(self) -> &'static str {
        self.key().path
    }

    /// Axis label with units, for plots.
    pub fn label(self) -> &'static str {
        self.key().label
    }

    pub fn is_numeric(self) -> bool {
        self.key().kind.is_numeric()
    }

    /// Whether the key is in a design section (not a settings row).
    pub fn is_design(self) -> bool {
        let s = self.key().path;
        design_sections().iter().any(|d| s.starts_with(d) && s.as_bytes().get(d.len()) == Some(&b'.'))
    }

    /// `vehicle.gear_ratios[k]`, for `k` below [`super::MAX_GEARS`].
    pub fn gear_ratio_n(k: usize) -> Option<ParamPath> {
        [ParamPath::GearRatio0, ParamPath::GearRatio1, ParamPath::GearRatio2, ParamPath::GearRatio3].get(k).copied()
    }

    /// `Some(k)` for `vehicle.gear_ratios[k]` (a `[motor]` file's gearbox).
    pub fn gear_index(self) -> Option<usize> {
        match self.key().kind {
            Kind::Element { list: ParamPath::GearRatios, index } => Some(index),
            _ => None,
        }
    }

    /// `Some((list, k))` for element `k` of any gearbox's ratio list (`vehicle.gear_ratios[k]`,
    /// `motors[m].gear_ratios[k]`).
    pub fn list_element(self) -> Option<(ParamPath, usize)> {
        match self.key().kind {
            Kind::Element { list, index } => Some((list, index)),
            _ => None,
        }
    }

    /// The key and its datasheet forms, the key first, then its forms in registry order.
    pub fn with_forms(self) -> Vec<ParamPath> {
        self.forms().to_vec()
    }

    /// [`Self::with_forms`] without allocating: every key's list is built once per process
    /// (design resolution asks for it per key and grid cell).
    pub fn forms(self) -> &'static [ParamPath] {
        static FORMS: std::sync::OnceLock<Vec<Vec<ParamPath>>> = std::sync::OnceLock::new();
        let all = FORMS.get_or_init(|| {
            ParamPath::ALL
                .iter()
                .map(|&base| {
                    std::iter::once(base)
                        .chain(ParamPath::ALL.iter().copied().filter(|p| p.key().form_of == Some(base)))
                        .collect()
                })
                .collect()
        });
        // (`ALL` lists the keys in declaration order, so a key's index is its discriminant.)
        debug_assert_eq!(ParamPath::ALL[self.0 as usize], self);
        &all[self.0 as usize]
    }

    /// The keys that give the same quantity another way (`vehicle.tyre` for
    /// `vehicle.wheel_diameter_m`, `motor.max_power_kw` for `motor.zone_ratio`,
    /// `vehicle.gear_ratios` for `vehicle.gear_ratio`): a `--set` of one replaces the file's
    /// others.
    pub fn alternatives(self) -> Vec<ParamPath> {
        let base = self.key().form_of.unwrap_or(self);
        let mut all = base.with_forms();
        for pair in
            [[ParamPath::GearRatio, ParamPath::GearRatios], [ParamPath::RotorInertia, ParamPath::CouplingRotorInertia]]
        {
            if pair.contains(&self) {
                all.extend(pair);
            }
        }
        all.retain(|p| *p != self);
        all.dedup();
        all
    }

    /// The default value of a numeric key (the registry's).
    pub fn default_value(self) -> Option<f64> {
        self.key().default.and_then(|f| f.value)
    }
}

/// A value of a non-numeric key.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Text(String),
    Flag(bool),
    List(Vec<f64>),
    Points(Vec<Vec<f64>>),
}

/// The physical inputs of one design as a file gives them: a number or nothing per numeric
/// key (copied per evaluation without allocating), and the few non-numeric values shared
/// until one changes.
#[derive(Debug, Clone, PartialEq)]
pub struct Inputs {
    numbers: [Option<f64>; N_KEYS],
    others: Arc<Vec<(ParamPath, Value)>>,
    /// Bit `k`: whether a key of [`asked`]`[k]` is given. Kept by every change, so that the
    /// sections design resolution asks about for every cell are one bit each (looking at
    /// their keys was a quarter of a cell's resolution).
    asked: u8,
}

impl Default for Inputs {
    fn default() -> Self {
        Inputs { numbers: [None; N_KEYS], others: Arc::new(Vec::new()), asked: 0 }
    }
}

/// The sections design resolution asks about for every cell ([`Inputs::has_section`]): the
/// traction, the road load, the motor and every `[[motors]]` entry (one bit each).
fn asked() -> &'static [&'static str] {
    static S: std::sync::OnceLock<Vec<&'static str>> = std::sync::OnceLock::new();
    S.get_or_init(|| {
        let mut v = vec!["traction", "vehicle.road_load", "motor"];
        v.extend((0..MAX_MOTORS).map(motor_section));
        v
    })
}

/// Per key, the bits of the [`asked`] sections it lies in.
fn asked_bits(p: ParamPath) -> u8 {
    static BITS: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    BITS.get_or_init(|| {
        ParamPath::ALL
            .iter()
            .map(|&p| asked().iter().enumerate().filter(|(_, s)| in_section(p, s)).fold(0, |b, (k, _)| b | 1 << k))
            .collect()
    })[p.0 as usize]
}

/// The smallest value of a physical input that must be positive (the model divides by it
/// or scales with it: masses, efficiencies, the usable energy, a voltage), in its unit.
pub const INPUT_MIN_MAGNITUDE: f64 = 1e-9;
/// The largest magnitude of a physical input, in its unit as given. Every product of a few
/// such numbers, and every quotient by a positive input of at least
/// [`INPUT_MIN_MAGNITUDE`], stays finite in f64 and inside f32's range, so a valid input
/// cannot make a metric infinite or NaN on any backend.
pub const INPUT_MAX_MAGNITUDE: f64 = 1e9;

/// Whether `x` is finite with a magnitude of at most [`INPUT_MAX_MAGNITUDE`]: the one rule
/// every number of a design's inputs and of its tables (torque tables, maps, the OCV table,
/// traces) obeys.
#[inline]
pub fn in_input_scale(x: f64) -> bool {
    x.abs() <= INPUT_MAX_MAGNITUDE
}

impl Inputs {
    /// The first given number (a key, or an element of a list such as the gear ratios) that
    /// is not finite or not within [`in_input_scale`], with its key.
    pub fn first_out_of_scale(&self) -> Option<(ParamPath, f64)> {
        if self.numbers.iter().all(|x| x.is_none_or(in_input_scale)) {
            return self.others.iter().find_map(|(p, v)| match v {
                Value::List(v) => v.iter().find(|x| !in_input_scale(**x)).map(|x| (*p, *x)),
                Value::Points(v) => v.iter().flatten().find(|x| !in_input_scale(**x)).map(|x| (*p, *x)),
                _ => None,
            });
        }
        ParamPath::ALL.iter().find_map(|&p| self.numbers[p.0 as usize].filter(|x| !in_input_scale(*x)).map(|x| (p, x)))
    }

    /// A numeric key as given (`None` where the file leaves it out).
    pub fn get(&self, p: ParamPath) -> Option<f64> {
        match p.key().kind {
            Kind::Element { list, index } => match self.value(list) {
                Some(Value::List(v)) => v.get(index).copied(),
                _ => None,
            },
            _ => self.numbers[p.0 as usize],
        }
    }

    /// A numeric key, or its registry default.
    pub fn num(&self, p: ParamPath) -> Option<f64> {
        self.get(p).or_else(|| p.default_value())
    }

    /// Set a numeric key. An element past the end of its list (or of a list the file does not
    /// give) is left alone: such a path is refused where it is validated.
    pub fn set(&mut self, p: ParamPath, x: f64) {
        match p.key().kind {
            Kind::Element { list, index } => {
                let others = Arc::make_mut(&mut self.others);
                if let Some((_, Value::List(v))) = others.iter_mut().find(|(q, _)| *q == list)
                    && let Some(slot) = v.get_mut(index)
                {
                    *slot = x;
                }
            }
            _ => {
                self.numbers[p.0 as usize] = Some(x);
                self.asked |= asked_bits(p);
            }
        }
    }

    /// Clear a key of any kind.
    pub fn clear(&mut self, p: ParamPath) {
        self.numbers[p.0 as usize] = None;
        if self.others.iter().any(|(q, _)| *q == p) {
            Arc::make_mut(&mut self.others).retain(|(q, _)| *q != p);
        }
        let given = ParamPath::ALL.iter().filter(|&&q| self.numbers[q.0 as usize].is_some());
        self.asked = given.chain(self.others.iter().map(|(q, _)| q)).fold(0, |b, &q| b | asked_bits(q));
    }

    /// The value of a non-numeric key.
    pub fn value(&self, p: ParamPath) -> Option<&Value> {
        self.others.iter().find(|(q, _)| *q == p).map(|(_, v)| v)
    }

    /// Set a non-numeric key.
    pub fn set_value(&mut self, p: ParamPath, v: Value) {
        let others = Arc::make_mut(&mut self.others);
        match others.iter_mut().find(|(q, _)| *q == p) {
            Some(slot) => slot.1 = v,
            None => others.push((p, v)),
        }
        self.asked |= asked_bits(p);
    }

    pub fn text(&self, p: ParamPath) -> Option<&str> {
        match self.value(p) {
            Some(Value::Text(s)) => Some(s),
            _ => None,
        }
    }

    pub fn list(&self, p: ParamPath) -> Option<&[f64]> {
        match self.value(p) {
            Some(Value::List(v)) => Some(v),
            _ => None,
        }
    }

    pub fn points(&self, p: ParamPath) -> Option<&[Vec<f64>]> {
        match self.value(p) {
            Some(Value::Points(v)) => Some(v),
            _ => None,
        }
    }

    pub fn flag(&self, p: ParamPath) -> Option<bool> {
        match self.value(p) {
            Some(Value::Flag(b)) => Some(*b),
            _ => None,
        }
    }

    /// Whether the key is given (any kind).
    pub fn has(&self, p: ParamPath) -> bool {
        self.numbers[p.0 as usize].is_some() || self.value(p).is_some()
    }

    /// Which of `base` and its datasheet forms are given, `base` first.
    pub fn given_forms(&self, base: ParamPath) -> Vec<ParamPath> {
        base.forms().iter().copied().filter(|p| self.has(*p)).collect()
    }

    /// Whether any key of `section` (or of a table inside it) is given.
    pub fn has_section(&self, section: &str) -> bool {
        match asked().iter().position(|s| *s == section) {
            Some(k) => self.asked & 1 << k != 0,
            None => self.has_section_scanned(section),
        }
    }

    /// [`Inputs::has_section`] by looking at every given key (a number's slot is checked
    /// before its path is compared).
    fn has_section_scanned(&self, section: &str) -> bool {
        ParamPath::ALL.iter().any(|&p| self.numbers[p.0 as usize].is_some() && in_section(p, section))
            || self.others.iter().any(|(p, _)| in_section(*p, section))
    }
}

/// Whether key `p` lies in `section` (or in a table inside it).
fn in_section(p: ParamPath, section: &str) -> bool {
    let path = p.key().path;
    path.starts_with(section) && path.as_bytes().get(section.len()) == Some(&b'.')
}

/// Why a physical section could not be read: the key's path and the problem.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadError {
    pub path: String,
    pub message: String,
}

fn type_name(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) => "an integer",
        toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a date",
        toml::Value::Array(_) => "a list",
        toml::Value::Table(_) => "a table",
    }
}

fn as_number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(x) => Some(*x),
        _ => None,
    }
}

fn read_value(p: ParamPath, v: &toml::Value) -> Result<Option<Value>, String> {
    let k = p.key();
    let wrong = |want: &str| format!("invalid type: {}, expected {want}", type_name(v));
    let numbers = |a: &Vec<toml::Value>| a.iter().map(as_number).collect::<Option<Vec<f64>>>();
    match k.kind {
        Kind::Number | Kind::Element { .. } => as_number(v).map(|_| None).ok_or_else(|| wrong("a number")),
        Kind::Text => v.as_str().map(|s| Some(Value::Text(s.to_string()))).ok_or_else(|| wrong("a string")),
        Kind::Flag => v.as_bool().map(|b| Some(Value::Flag(b))).ok_or_else(|| wrong("true or false")),
        Kind::List => {
            v.as_array().and_then(numbers).map(|l| Some(Value::List(l))).ok_or_else(|| wrong("a list of numbers"))
        }
        Kind::Points => v
            .as_array()
            .and_then(|a| a.iter().map(|q| q.as_array().and_then(numbers)).collect::<Option<Vec<_>>>())
            .map(|l| Some(Value::Points(l)))
            .ok_or_else(|| wrong("a list of [x, y] points")),
        Kind::Choice(words) => match v.as_str() {
            Some(s) if words.contains(&s) => Ok(Some(Value::Text(s.to_string()))),
            Some(s) => Err(format!(
                "unknown variant `{s}`, expected one of {}",
                words.iter().map(|w| format!("`{w}`")).collect::<Vec<_>>().join(", ")
            )),
            None => Err(wrong("a string")),
        },
    }
}

fn read_table(section: &str, t: &toml::Table, out: &mut Inputs) -> Result<(), ReadError> {
    for (name, v) in t {
        let path = format!("{section}.{name}");
        if let (Some(sub), true) = (v.as_table(), subsections().contains(&path.as_str())) {
            read_table(&path, sub, out)?;
            continue;
        }
        let Some(p) = ParamPath::find(&path).filter(|p| p.is_design() && p.gear_index().is_none()) else {
            let known: Vec<&str> = keys()
                .iter()
                .filter(|k| k.section() == section && !matches!(k.kind, Kind::Element { .. }))
                .map(|k| &k.path[section.len() + 1..])
                .chain(
                    subsections()
                        .iter()
                        .filter(|s| s.starts_with(section) && s.len() > section.len())
                        .map(|s| &s[section.len() + 1..]),
                )
                .collect();
            let hint = crate::text::did_you_mean(name, known.iter().copied())
                .map_or(String::new(), |m| format!(" (did you mean `{m}`?)"));
            let list: Vec<String> = known.iter().map(|k| format!("`{k}`")).collect();
            return Err(ReadError {
                path,
                message: format!("unknown field `{name}`{hint}, expected one of {}", list.join(", ")),
            });
        };
        match read_value(p, v).map_err(|message| ReadError { path: path.clone(), message })? {
            None => out.set(p, as_number(v).unwrap_or(f64::NAN)),
            Some(val) => out.set_value(p, val),
        }
    }
    Ok(())
}

/// Read the design sections of a scan file's tree (the other sections are left alone).
pub fn read(tree: &toml::Table) -> Result<Inputs, ReadError> {
    let mut out = Inputs::default();
    for &section in design_sections() {
        match tree.get(section) {
            None => {}
            Some(toml::Value::Table(t)) => read_table(section, t, &mut out)?,
            Some(v) => {
                return Err(ReadError {
                    path: section.to_string(),
                    message: format!("invalid type: {}, expected a table", type_name(v)),
                });
            }
        }
    }
    Ok(out)
}

/// Whether the tree gives a key or section (a dotted path).
fn tree_has(tree: &toml::Table, path: &str) -> bool {
    let mut t = tree;
    let mut parts = path.split('.').peekable();
    while let Some(k) = parts.next() {
        match t.get(k) {
            None => return false,
            Some(_) if parts.peek().is_none() => return true,
            Some(toml::Value::Table(x)) => t = x,
            Some(_) => return false,
        }
    }
    true
}

/// How a missing key is reported: `key`, or `key (or other, [section])`.
fn missing_text(k: &Key, alternatives: &[&str], kind: Option<&str>) -> String {
    let shown: Vec<String> = alternatives
        .iter()
        .filter(|a| {
            ParamPath::find(a).is_none_or(|p| {
                let f = p.key().for_kinds;
                f.is_empty() || kind.is_some_and(|m| f.contains(&m))
            })
        })
        .map(|a| if subsections().contains(a) { format!("[{a}]") } else { a.to_string() })
        .collect();
    if shown.is_empty() { k.path.to_string() } else { format!("{} (or {})", k.path, shown.join(", ")) }
}

/// Every required key the tree lacks, as `key` or `key (or other)`: reported all at once.
pub fn missing_keys(tree: &toml::Table) -> Vec<String> {
    let mut out = Vec::new();
    if !tree.contains_key("name") {
        out.push("name".to_string());
    }
    let motors = tree.contains_key("motors[0]");
    for s in ["vehicle", "motor"] {
        if s == "motor" && motors {
            continue;
        }
        if !tree.get(s).is_some_and(|v| v.is_table()) {
            out.push(format!("[{s}]"));
        }
    }
    for k in keys() {
        let section = k.section();
        let top = section.split('.').next().unwrap_or(section);
        // A `[motor]` beside `[[motors]]` is refused as a whole where the file is resolved.
        if motors && top == "motor" {
            continue;
        }
        // The kind of the motor the key is of (`[motor]`, or a `[[motors]]` entry).
        let kind = tree
            .get(if top.starts_with("motors[") { top } else { "motor" })
            .and_then(|m| m.get("kind"))
            .and_then(|k| k.as_str());
        if !tree.get(top).is_some_and(|v| v.is_table()) || tree_has(tree, k.path) {
            continue;
        }
        let alternatives: &[&str] = match k.need {
            Need::Optional => continue,
            Need::Always | Need::InSection => &[],
            Need::Unless(a) => a,
            Need::ForKinds(kinds, a) => match kind {
                Some(m) if kinds.contains(&m) => a,
                _ => continue,
            },
        };
        let p = ParamPath::find(k.path).expect("a row's own path");
        let forms: Vec<&str> = p.with_forms()[1..].iter().map(|f| f.key().path).collect();
        let alternatives: Vec<&str> = forms.iter().chain(alternatives).copied().collect();
        if alternatives.iter().any(|a| tree_has(tree, a)) {
            continue;
        }
        out.push(missing_text(k, &alternatives, kind));
    }
    out
}

/// The defaults a file relies on: every optional key with a default that it leaves out, and
/// the value used.
pub fn defaults_applied(tree: &toml::Table) -> Vec<(String, String)> {
    let cycles = tree.get("cycles").and_then(|c| c.as_array()).is_some_and(|a| !a.is_empty());
    keys()
        .iter()
        .filter(|k| applies_to(tree, k))
        .filter_map(|k| {
            let f = k.default?;
            let applies = match f.when {
                When::Always => true,
                When::Cycles => cycles,
                When::CyclesOr(p) => cycles || tree_has(tree, p),
                When::With(p) => tree_has(tree, p),
                When::Without(p) => !tree_has(tree, p),
            };
            (applies && !tree_has(tree, k.path)).then(|| (k.path.to_string(), f.text.to_string()))
        })
        .collect()
}

/// A number shown in a message as [`shown`] shows it: `format!("{}", Num(x))`.
#[derive(Debug, Clone, Copy)]
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&shown(self.0))
    }
}

/// A number as an error shows it: plain, or in exponent form beyond 1e15 (or below 1e-5), so
/// that `-1e160` does not print as 161 digits.
pub fn shown(v: f64) -> String {
    let a = v.abs();
    if v.is_finite() && a != 0.0 && !(1e-5..1e15).contains(&a) { format!("{v:e}") } else { v.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_consistent() {
        for (j, p) in ParamPath::ALL.iter().enumerate() {
            assert_eq!(p.0 as usize, j);
            let k = p.key();
            assert_eq!(ParamPath::find(k.path), Some(*p), "{} is declared twice", k.path);
            if let Some(f) = k.default {
                assert!(f.value.is_none() || k.kind.is_numeric(), "{}: a numeric default on a non-numeric key", k.path);
            }
            for a in match k.need {
                Need::Unless(a) | Need::ForKinds(_, a) => a,
                _ => &[],
            } {
                assert!(
                    ParamPath::find(a).is_some() || subsections().contains(a) || design_sections().contains(a),
                    "{}: alternative {a}",
                    k.path
                );
            }
        }
        assert_eq!(
            ParamPath::BaseSpeed.with_forms(),
            [ParamPath::BaseSpeed, ParamPath::BaseSpeedRpm, ParamPath::ZoneRatio, ParamPath::MaxPowerKw]
        );
        assert_eq!(ParamPath::WheelDiameter.with_forms(), [ParamPath::WheelDiameter, ParamPath::Tyre]);
        assert_eq!(ParamPath::gear_ratio_n(2).map(|p| p.name()), Some("vehicle.gear_ratios[2]"));
        assert_eq!(ParamPath::gear_ratio_n(super::super::MAX_GEARS), None);
        assert!(ParamPath::parse("simulation.dt_s").is_none(), "settings rows are not design paths");
        assert!(ParamPath::parse("vehicle.tyre").is_none(), "text keys are not numeric paths");
    }

    #[test]
    fn inputs_get_set_and_sections() {
        let tree: toml::Table =
            toml::from_str("[vehicle]\nbody_mass_kg = 1000\ngear_ratios = [9, 5]\n[vehicle.road_load]\na_n = 1\n")
                .unwrap();
        let mut i = read(&tree).unwrap();
        assert_eq!(i.get(ParamPath::BodyMass), Some(1000.0));
        assert_eq!(i.get(ParamPath::GearRatio1), Some(5.0));
        assert_eq!(i.get(ParamPath::GearRatio2), None);
        i.set(ParamPath::GearRatio1, 4.0);
        i.set(ParamPath::GearRatio2, 3.0);
        assert_eq!(i.list(ParamPath::GearRatios), Some(&[9.0, 4.0][..]));
        assert!(i.has_section("vehicle.road_load") && !i.has_section("traction"));
        // The listed sections answer as the scan over every key does.
        let mut checked = 0;
        for text in [
            "[vehicle]\nbody_mass_kg = 1000\n[vehicle.road_load]\na_n = 1\n",
            "[motor]\nmax_torque_nm = 300\n[traction]\nfriction_coefficient = 1.0\n",
            "[motor]\nkind = \"pmsm\"\n",
            "[[motors]]\nmax_torque_nm = 300\n[[motors]]\nmax_torque_nm = 200\n",
            "[[motors]]\nkind = \"pmsm\"\n",
        ] {
            let Ok(tree) = toml::from_str::<toml::Table>(text) else { panic!("{text}") };
            let Ok(mut i) = read(&tree) else { continue };
            checked += 1;
            let same = |i: &Inputs, what: &str| {
                for s in ["traction", "vehicle.road_load", "motor", "motors[0]", "motors[1]", "vehicle", "battery"] {
                    assert_eq!(i.has_section(s), i.has_section_scanned(s), "{s} in {text:?} {what}");
                }
            };
            same(&i, "as read");
            // The sections' bits follow every change: a key set, a value set, keys cleared.
            i.set(ParamPath::TractionFriction, 0.9);
            same(&i, "with traction set");
            i.set_value(ParamPath::MotorKind, Value::Text("pmsm".into()));
            same(&i, "with motor.kind set");
            for p in [ParamPath::TractionFriction, ParamPath::MotorKind, ParamPath::MaxTorque, ParamPath::RoadA] {
                i.clear(p);
                same(&i, &format!("with {} cleared", p.name()));
            }
        }
        assert_eq!(checked, 5, "every snippet reads");
        assert_eq!(i.num(ParamPath::AirDensity), Some(1.225));
        let bad: toml::Table = toml::from_str("[vehicle]\nbody_mas_kg = 1\n").unwrap();
        let e = read(&bad).unwrap_err();
        assert_eq!(e.path, "vehicle.body_mas_kg");
        assert!(
            e.message.starts_with(
                "unknown field `body_mas_kg` (did you mean `body_mass_kg`?), expected one of `gear_ratio`"
            ),
            "{}",
            e.message
        );
    }
}
