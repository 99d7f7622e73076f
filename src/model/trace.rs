//! Drive-cycle speed traces: the built-in cycles (embedded data files, `data/cycles/`, with
//! their notice) and user CSV files, checked and cut into the intervals the energy model
//! walks through.
//!
//! A CSV trace has a header row naming `time_s` and one speed column (`speed_m_s`,
//! `speed_kmh` or `speed_mph`), optionally `grade_percent`; a UTF-8 byte-order mark and CRLF
//! line ends are accepted. Time starts at 0 and increases strictly; speeds are finite and
//! ≥ 0; at least two points.

/// The built-in cycles: name, CSV text.
pub const BUILT_IN: [(&str, &str); 4] = [
    ("wltc3b", include_str!("../../data/cycles/wltc3b.csv")),
    ("udds", include_str!("../../data/cycles/udds.csv")),
    ("hwfet", include_str!("../../data/cycles/hwfet.csv")),
    ("us06", include_str!("../../data/cycles/us06.csv")),
];

/// The names of the built-in cycles.
pub fn built_in_names() -> Vec<&'static str> {
    BUILT_IN.iter().map(|b| b.0).collect()
}

/// A trace that cannot be used; the caller adds the file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TraceError {
    #[error(
        "line 1: expected a header with time_s and one of speed_m_s, speed_kmh, speed_mph (optionally grade_percent), got column {0:?}"
    )]
    UnknownColumn(String),
    #[error("line 1: the header needs time_s and one speed column (speed_m_s, speed_kmh or speed_mph)")]
    Header,
    #[error("line {line}: expected {columns} numbers separated by {sep}")]
    Row { line: usize, columns: usize, sep: &'static str },
    #[error(
        "line 1: column {0:?} names no unit: write it as speed_kmh, speed_m_s or speed_mph (or `Speed (km/h)`, `Speed [m/s]`, `Speed (mph)`)"
    )]
    SpeedUnit(String),
    #[error("line 1: column {0:?}: time is read in seconds (time_s, `Time (s)`); convert the column")]
    TimeUnit(String),
    #[error(
        "line 1 holds numbers, not a header: the units cannot be known; add a header such as time_s,speed_kmh (or time_s,speed_m_s)"
    )]
    NoHeader,
    #[error("line {line}: {what} = {}: {reason}", crate::model::registry::shown(*value))]
    Value { line: usize, what: &'static str, value: f64, reason: &'static str },
    #[error("a trace needs at least 2 points, got {0}")]
    TooShort(usize),
    #[error("not UTF-8 text")]
    NotUtf8,
    #[error("line 1: {0} columns give the {1}; give one")]
    Duplicate(String, &'static str),
}

/// What a trace column holds.
enum Column {
    Time,
    /// Speed, with the factor to m/s.
    Speed(f64),
    Grade,
}

/// A header cell: `time_s`, `speed_kmh` and the other canonical names, or the common
/// spreadsheet forms with the unit in brackets (`Time (s)`, `Speed [km/h]`, `v (mph)`,
/// `Grade (%)`), any case. A speed without a unit is refused (it cannot be guessed).
fn column_of(cell: &str) -> Result<Column, TraceError> {
    // The one header rule of every table file ([`super::csv::Header`]).
    let h = super::csv::Header::of(cell);
    if h.quantity.is_empty() {
        return Err(TraceError::UnknownColumn(cell.to_string()));
    }
    let unit = h.unit;
    match h.quantity.as_str() {
        "time" | "t" => match unit.as_str() {
            "s" | "sec" | "seconds" | "" => Ok(Column::Time),
            _ => Err(TraceError::TimeUnit(cell.to_string())),
        },
        "speed" | "v" | "velocity" => match unit.as_str() {
            "m s" | "m/s" | "mps" => Ok(Column::Speed(1.0)),
            "kmh" | "km/h" | "kph" | "km h" => Ok(Column::Speed(1.0 / 3.6)),
            "mph" => Ok(Column::Speed(0.44704)),
            "" => Err(TraceError::SpeedUnit(cell.to_string())),
            _ => Err(TraceError::UnknownColumn(cell.to_string())),
        },
        "grade" | "slope" => match unit.as_str() {
            "percent" | "%" => Ok(Column::Grade),
            _ => Err(TraceError::UnknownColumn(cell.to_string())),
        },
        _ => Err(TraceError::UnknownColumn(cell.to_string())),
    }
}

/// Highest speed a trace may ask for [m/s] (540 km/h): beyond it a row is a unit mistake or
/// garbage, not a road-vehicle cycle.
pub const MAX_TRACE_SPEED_M_S: f64 = 150.0;
/// Shortest time step of a trace [s].
pub const MIN_TRACE_STEP_S: f64 = 1e-3;
/// Largest acceleration a trace may ask for [m/s²] (3 g; the steepest standard cycle, US06,
/// asks for 3.8).
pub const MAX_TRACE_ACCEL_M_S2: f64 = 30.0;

/// One interval of a trace, from point `j` to `j + 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub dt_s: f64,
    /// Mean speed `(v_j + v_{j+1})/2` [m/s].
    pub v_mean_m_s: f64,
    /// `(v_{j+1} − v_j)/Δt` [m/s²].
    pub accel_m_s2: f64,
    /// `sin(atan(grade/100))` of the mean grade (0 where the trace has none).
    pub sin_grade: f64,
}

/// Distance covered over `intervals`, `Σ v̄ Δt` [m].
pub fn distance_m(intervals: &[Interval]) -> f64 {
    intervals.iter().map(|i| i.v_mean_m_s * i.dt_s).sum()
}

/// A checked trace.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    pub name: String,
    pub time_s: Vec<f64>,
    pub speed_m_s: Vec<f64>,
    /// Grade per point [%], where the trace gives one (otherwise the vehicle's grade).
    pub grade_percent: Option<Vec<f64>>,
}

impl Trace {
    /// A built-in cycle by name.
    pub fn built_in(name: &str) -> Option<Trace> {
        BUILT_IN.iter().find(|b| b.0 == name).map(|b| Trace::parse(name, b.1).expect("built-in traces are valid"))
    }

    /// Parse CSV text (see the module documentation).
    pub fn parse(name: &str, text: &str) -> Result<Trace, TraceError> {
        // The one CSV reader of every table file (`model/csv.rs`): comma-, semicolon- or
        // tab-separated, with semicolons a decimal comma read too.
        let mut lines = super::csv::lines(text);
        let (_, header) = lines.next().ok_or(TraceError::Header)?;
        let sep = super::csv::Sep::of(header);
        let sep_name = sep.name();
        let number = |x: &str| sep.number(x);
        let cols: Vec<&str> = sep.cells(header);
        if cols.iter().all(|c| number(c).is_some()) {
            return Err(TraceError::NoHeader);
        }
        let (mut t_col, mut v_col, mut g_col) = (None, None, None);
        let mut seen: Vec<(&str, &'static str)> = Vec::new();
        for (j, c) in cols.iter().enumerate() {
            let what = match column_of(c)? {
                Column::Time => {
                    t_col = Some(j);
                    "time"
                }
                Column::Speed(scale) => {
                    v_col = Some((j, scale));
                    "speed"
                }
                Column::Grade => {
                    g_col = Some(j);
                    "grade"
                }
            };
            if let Some((first, _)) = seen.iter().find(|s| s.1 == what) {
                return Err(TraceError::Duplicate(format!("{first} and {c}"), what));
            }
            seen.push((c, what));
        }
        let (Some(t_col), Some((v_col, v_scale))) = (t_col, v_col) else { return Err(TraceError::Header) };
        let mut tr = Trace {
            name: name.to_string(),
            time_s: Vec::new(),
            speed_m_s: Vec::new(),
            grade_percent: g_col.map(|_| Vec::new()),
        };
        for (line, l) in lines {
            let vals: Vec<Option<f64>> = l.split(sep.char()).map(number).collect();
            if vals.len() != cols.len() || vals.iter().any(Option::is_none) {
                return Err(TraceError::Row { line, columns: cols.len(), sep: sep_name });
            }
            let get = |j: usize| vals[j].unwrap_or(f64::NAN);
            let (t, v) = (get(t_col), get(v_col));
            let bad = |what, value, reason| Err(TraceError::Value { line, what, value, reason });
            if !t.is_finite() {
                return bad("time_s", t, "must be a finite number");
            }
            if !super::registry::in_input_scale(t) {
                return bad("time_s", t, "is out of scale (a physical input is at most 1e9 in its unit)");
            }
            match tr.time_s.last() {
                None if t != 0.0 => return bad("time_s", t, "a trace starts at 0"),
                Some(&prev) if t <= prev => return bad("time_s", t, "time must increase strictly"),
                Some(&prev) if t - prev < MIN_TRACE_STEP_S => {
                    return bad("time_s", t, "steps under 1 ms are not a drive cycle's");
                }
                _ => {}
            }
            if !v.is_finite() || v < 0.0 {
                return bad("speed", v, "must be a finite number >= 0");
            }
            let v_si = v * v_scale;
            if v_si > MAX_TRACE_SPEED_M_S {
                return bad("speed", v, "is above 540 km/h (150 m/s): not a road-vehicle trace (check the unit)");
            }
            if let (Some(&t0), Some(&v0)) = (tr.time_s.last(), tr.speed_m_s.last())
                && ((v_si - v0) / (t - t0)).abs() > MAX_TRACE_ACCEL_M_S2
            {
                return bad("speed", v, "changes faster than 30 m/s² from the row before: not a drive cycle");
            }
            if let (Some(g), Some(j)) = (tr.grade_percent.as_mut(), g_col) {
                let x = get(j);
                if !x.is_finite() || x.abs() > 100.0 {
                    return bad("grade_percent", x, "must be a finite number within ±100");
                }
                g.push(x);
            }
            tr.time_s.push(t);
            tr.speed_m_s.push(v * v_scale);
        }
        if tr.time_s.len() < 2 {
            return Err(TraceError::TooShort(tr.time_s.len()));
        }
        Ok(tr)
    }

    /// The intervals between consecutive points.
    pub fn intervals(&self) -> Vec<Interval> {
        (0..self.time_s.len() - 1)
            .map(|j| {
                let dt = self.time_s[j + 1] - self.time_s[j];
                let (v0, v1) = (self.speed_m_s[j], self.speed_m_s[j + 1]);
                let sin_grade = match &self.grade_percent {
                    Some(g) => (0.5 * (g[j] + g[j + 1]) / 100.0).atan().sin(),
                    None => 0.0,
                };
                Interval { dt_s: dt, v_mean_m_s: 0.5 * (v0 + v1), accel_m_s2: (v1 - v0) / dt, sin_grade }
            })
            .collect()
    }

    /// Distance of the trace, `Σ v̄ Δt` [m].
    pub fn distance_m(&self) -> f64 {
        distance_m(&self.intervals())
    }

    pub fn duration_s(&self) -> f64 {
        self.time_s.last().copied().unwrap_or(0.0)
    }

    pub fn has_grade(&self) -> bool {
        self.grade_percent.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_in_distances() {
        let d = |n: &str| Trace::built_in(n).unwrap().distance_m() / 1000.0;
        assert!((d("wltc3b") - 23.266).abs() < 5e-4, "{}", d("wltc3b"));
        assert!((d("udds") - 11.990).abs() < 5e-4);
        assert!((d("hwfet") - 16.507).abs() < 5e-4);
        assert!((d("us06") - 12.888).abs() < 5e-4);
    }

    #[test]
    fn units_bom_crlf_and_grade() {
        let t = Trace::parse("x", "\u{feff}time_s,speed_kmh,grade_percent\r\n0,0,0\r\n10,36,2\r\n").unwrap();
        assert_eq!(t.speed_m_s, vec![0.0, 10.0]);
        assert_eq!(t.grade_percent, Some(vec![0.0, 2.0]));
        let i = t.intervals()[0];
        assert_eq!((i.dt_s, i.v_mean_m_s, i.accel_m_s2), (10.0, 5.0, 1.0));
        assert!((i.sin_grade - (0.01f64).atan().sin()).abs() < 1e-15);
    }

    #[test]
    fn bad_traces_name_the_line() {
        let e = |t: &str| Trace::parse("x", t).unwrap_err().to_string();
        assert!(e("time_s,speed_m_s\n0,0\n0,1\n").contains("line 3: time_s = 0: time must increase strictly"));
        assert!(e("time_s,speed_m_s\n0,0\n1,-1\n").contains("line 3: speed = -1"));
        assert!(e("time_s,speed_m_s\n0,0\n1,NaN\n").contains("line 3: speed = NaN"));
        assert!(e("time_s,speed_furlong\n0,0\n").contains("\"speed_furlong\""));
        assert!(e("time_s,speed_m_s\n0,0\n").contains("at least 2 points, got 1"));
        assert!(e("time_s,speed_m_s\n0,0\n1,x\n").contains("line 3: expected 2"));
        assert!(e("time_s,speed_m_s\n1,0\n2,1\n").contains("a trace starts at 0"));
    }
}
