//! The one CSV reader of every table file a scan reads (torque tables, efficiency maps, OCV
//! tables, drive-cycle traces), and its one header rule.
//!
//! - A UTF-8 byte-order mark, CRLF line ends, blank lines and `#` comment lines are skipped.
//! - The separator is read from the first line: tabs, semicolons (with semicolons a decimal
//!   comma is read too, `12,5`), or commas.
//! - A header cell names a quantity and its unit, in any case, as `quantity_unit` or as a
//!   spreadsheet writes it, `Quantity (unit)` / `Quantity [unit]`: `speed_rpm`,
//!   `Speed (rpm)` and `SPEED [RPM]` are one column ([`Header::of`]).

/// The separator of a CSV file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sep {
    Comma,
    Semicolon,
    Tab,
}

impl Sep {
    /// The separator of a file whose first line is `line`.
    pub fn of(line: &str) -> Sep {
        if line.contains('\t') {
            Sep::Tab
        } else if line.contains(';') {
            Sep::Semicolon
        } else {
            Sep::Comma
        }
    }

    pub fn char(self) -> char {
        match self {
            Sep::Comma => ',',
            Sep::Semicolon => ';',
            Sep::Tab => '\t',
        }
    }

    /// The separator as an error message names it ("separated by commas").
    pub fn name(self) -> &'static str {
        match self {
            Sep::Comma => "commas",
            Sep::Semicolon => "semicolons",
            Sep::Tab => "tabs",
        }
    }

    /// A cell as a number: a decimal point, or with semicolons a decimal comma as well.
    pub fn number(self, cell: &str) -> Option<f64> {
        let c = cell.trim();
        if self == Sep::Semicolon && c.contains(',') { c.replace(',', ".").parse().ok() } else { c.parse().ok() }
    }

    /// A line's cells, trimmed.
    pub fn cells(self, line: &str) -> Vec<&str> {
        line.split(self.char()).map(str::trim).collect()
    }
}

/// The lines of a CSV text that hold data: `(line number from 1, the line trimmed)`, with
/// the byte-order mark, blank lines and `#` comments left out.
pub fn lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    text.lines()
        .enumerate()
        .map(|(n, l)| (n + 1, l.trim_end_matches('\r').trim().trim_start_matches('\u{feff}')))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

/// A header cell read by the one header rule: its quantity (the first word) and its unit
/// (the rest), lower case, split at spaces, `_`, brackets and parentheses.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    pub quantity: String,
    pub unit: String,
}

impl Header {
    /// `speed_rpm`, `Speed (rpm)` and `SPEED [RPM]` all give quantity `speed`, unit `rpm`;
    /// `w_rad_s` gives `w`, `rad s`; `soc` gives `soc`, no unit.
    pub fn of(cell: &str) -> Header {
        let lower = cell.trim().to_ascii_lowercase();
        let mut tokens = lower.split([' ', '_', '(', ')', '[', ']']).filter(|t| !t.is_empty());
        let quantity = tokens.next().unwrap_or_default().to_string();
        let unit = tokens.collect::<Vec<_>>().join(" ");
        Header { quantity, unit }
    }

    /// Whether this cell is `quantity` in one of `units` (`""` for none).
    pub fn is(&self, quantity: &str, units: &[&str]) -> bool {
        self.quantity == quantity && units.contains(&self.unit.as_str())
    }
}

/// The units of an angular speed in rad/s, and in rpm, as a header writes them.
pub const RAD_S: [&str; 3] = ["rad s", "rad/s", "rad per s"];
pub const RPM: [&str; 2] = ["rpm", "1/min"];
/// A torque in Nm.
pub const NM: [&str; 3] = ["nm", "n m", "n.m"];
/// A share: none (0–1), or in per cent.
pub const SHARE: [&str; 1] = [""];
pub const PERCENT: [&str; 2] = ["percent", "%"];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_read_by_one_rule() {
        for c in ["speed_rpm", "Speed (rpm)", "SPEED [RPM]", " speed  rpm "] {
            assert!(Header::of(c).is("speed", &RPM), "{c}");
        }
        assert!(Header::of("w_rad_s").is("w", &RAD_S));
        assert!(Header::of("Torque [Nm]").is("torque", &NM));
        assert!(Header::of("efficiency_percent").is("efficiency", &PERCENT));
        assert!(Header::of("Efficiency (%)").is("efficiency", &PERCENT));
        assert!(Header::of("soc").is("soc", &SHARE));
        assert!(Header::of("Voltage (V)").is("voltage", &["v"]));
    }

    #[test]
    fn separators_and_decimal_commas() {
        assert_eq!(Sep::of("a;b"), Sep::Semicolon);
        assert_eq!(Sep::of("a\tb"), Sep::Tab);
        assert_eq!(Sep::of("a,b"), Sep::Comma);
        assert_eq!(Sep::Semicolon.number("12,5"), Some(12.5));
        assert_eq!(Sep::Comma.number("12,5"), None);
        let l: Vec<(usize, &str)> = lines("\u{feff}# c\r\n\r\na,b\r\n1,2\n").collect();
        assert_eq!(l, [(3, "a,b"), (4, "1,2")]);
    }
}
