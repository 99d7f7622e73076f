//! Forgiving inputs (the first hour of a new user): typos named with a did-you-mean, tyre
//! sizes with a service description, conflicting keys shown with their values, plausibility
//! warnings for unit mistakes, drive-cycle files in the common spreadsheet forms, and
//! `--cycle` names in any case, with the built-ins listed and duplicates run once.

use crate::common::{bin, tmp};

const MINI: &str = "scans/mini-cooper-se.toml";
const RANGE: &str = "scans/mini-cooper-se-range.toml";

fn run(args: &[&str]) -> (Option<i32>, String, String) {
    let o = bin().args(args).output().unwrap();
    (o.status.code(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn a_misspelt_key_is_named_with_its_line_and_a_did_you_mean() {
    let d = tmp("first-hour-typo");
    let text = std::fs::read_to_string(crate::common::repo(MINI)).unwrap();
    for (from, to, want) in [
        ("drag_coefficient = ", "drag_coef = ", "unknown field `drag_coef` (did you mean `drag_coefficient`?)"),
        ("body_mass_kg = 1450", "body_mas_kg = 1450", "unknown field `body_mas_kg` (did you mean `body_mass_kg`?)"),
        ("zone_ratio = ", "zone_ratioo = ", "unknown field `zone_ratioo` (did you mean `zone_ratio`?)"),
    ] {
        assert!(text.contains(from), "{from}");
        let f = d.join("typo.toml");
        std::fs::write(&f, text.replacen(from, to, 1)).unwrap();
        let (code, _, e) = run(&["validate", f.to_str().unwrap()]);
        assert_eq!(code, Some(2), "{e}");
        assert!(e.contains(want) && e.contains("typo.toml:"), "{want:?} in {e}");
        assert!(!e.contains("missing required keys"), "the typo, not the key it leaves missing: {e}");
    }
    // Nothing close: no suggestion, the list of keys.
    std::fs::write(d.join("far.toml"), text.replacen("drag_coefficient = ", "colour = ", 1)).unwrap();
    let (_, _, e) = run(&["validate", d.join("far.toml").to_str().unwrap()]);
    assert!(e.contains("unknown field `colour`, expected one of") && !e.contains("did you mean"), "{e}");
}

#[test]
fn tyre_sizes_may_carry_a_service_description() {
    let diameter = |tyre: &str| drivespace::model::params::tyre_diameter_m(tyre);
    assert_eq!(diameter("235/55ZR19 91V").unwrap(), diameter("235/55R19").unwrap());
    assert_eq!(diameter("215/55 R17 94W XL").unwrap(), diameter("215/55R17").unwrap());
    for bad in ["235/55R19V", "235/55R", "235-55R19 91V"] {
        assert!(diameter(bad).is_err(), "{bad}");
    }
}

/// A `--set` of one form of a quantity replaces the file's other forms (a gearbox for a
/// single ratio, a tyre size for a wheel diameter, a peak power for a zone ratio); a file
/// that gives two is refused with both values shown; an error names the value it refuses.
#[test]
fn a_set_replaces_the_other_forms_and_conflicts_show_their_values() {
    let (code, out, e) = run(&["simulate", MINI, "--set", "vehicle.gear_ratios=[14,8]", "--json"]);
    assert_eq!(code, Some(0), "{e}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(j["shift_speed_m_s"].is_number(), "a two-speed car now: {j}");
    let kona = "scans/cars/hyundai-kona-64.toml";
    let (code, out, e) =
        run(&["validate", kona, "--set", "vehicle.wheel_diameter_m=0.66", "--set", "motor.base_speed_rpm=3600"]);
    assert_eq!(code, Some(0), "{e}");
    assert!(out.contains("0.66000 m") && !out.contains("(from tyre"), "the diameter replaces the tyre: {out}");
    assert!(out.contains("(3600 rpm)"), "the base speed replaces the peak power: {out}");
    let (code, _, e) = run(&["validate", MINI, "--set", "motor.max_power_kw=168000"]);
    assert_eq!(code, Some(2));
    assert!(e.contains("motor.max_power_kw = 168000 (corner speed 454054 rad/s at 370 Nm)"), "{e}");
    let d = tmp("first-hour-both");
    let text = std::fs::read_to_string(crate::common::repo(MINI)).unwrap();
    let f = d.join("both.toml");
    std::fs::write(&f, text.replacen("[vehicle]", "[vehicle]\ngear_ratios = [10.0, 6.0]", 1)).unwrap();
    let (code, _, e) = run(&["validate", f.to_str().unwrap()]);
    assert_eq!(code, Some(2));
    assert!(e.contains("vehicle.gear_ratio = 13 and vehicle.gear_ratios = [10.0, 6.0]: both given"), "{e}");
}

/// Inputs far outside production cars run, with a warning naming the likely unit mistake,
/// on every command and in summary.json; the shipped files give none.
#[test]
fn unit_mistakes_are_warned_about_not_refused() {
    for (set, want) in [
        (
            "vehicle.rolling_coefficient=0.9",
            "vehicle.rolling_coefficient = 0.9: above 0.05, outside production cars; a percentage?",
        ),
        ("vehicle.body_mass_kg=7000", "pounds?"),
        ("motor.max_torque_nm=3600", "torque at the wheels (times the gear ratio)?"),
        ("vehicle.frontal_area_m2=23", "square feet?"),
        ("vehicle.wheel_diameter_m=17", "inches or millimetres?"),
    ] {
        let (code, out, e) = run(&["simulate", MINI, "--set", set]);
        assert_eq!(code, Some(0), "{set}: a warning, not an error: {e}");
        assert!(e.contains("warning: ") && e.contains(want), "{want:?} in {e}");
        assert!(out.contains("0-100 km/h"), "{out}");
    }
    let (_, _, e) = run(&["validate", MINI, "--set", "vehicle.rolling_coefficient=2"]);
    assert!(e.contains("the car cannot move"), "{e}");
    for f in std::fs::read_dir(crate::common::repo("scans"))
        .unwrap()
        .chain(std::fs::read_dir(crate::common::repo("scans/cars")).unwrap())
    {
        let p = f.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let (_, _, e) = run(&["validate", p.to_str().unwrap()]);
            assert!(!e.contains("warning:"), "{}: {e}", p.display());
        }
    }
    let d = tmp("first-hour-warn");
    let out = d.join("out");
    let (code, _, e) = run(&[
        "scan",
        "scans/mini-cooper-se-paper.toml",
        "--backend",
        "cpu",
        "--starts",
        "0",
        "--set",
        "vehicle.rolling_coefficient=0.2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(0), "{e}");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(j["warnings"][0].as_str().unwrap().contains("rolling_coefficient"), "{}", j["warnings"]);
}

/// Traces as spreadsheets write them: semicolons with decimal commas, tabs, units in
/// brackets; a header-less file and a speed without a unit get errors that say what to write.
#[test]
fn drive_cycle_files_in_the_common_forms() {
    let d = tmp("first-hour-cycles");
    let forms = [
        ("semi.csv", "Time (s);Speed (km/h)\n0;0\n10;36\n20;72\n30;0\n"),
        ("tab.csv", "time_s\tspeed_kmh\n0\t0\n10\t36\n20\t72\n30\t0\n"),
        ("brackets.csv", "Time [s],Speed [m/s]\n0,0\n10,10\n20,20\n30,0\n"),
        ("canonical.csv", "time_s,speed_kmh\n0,0\n10,36\n20,72\n30,0\n"),
    ];
    let mut energies = Vec::new();
    for (name, text) in forms {
        let f = d.join(name);
        std::fs::write(&f, text).unwrap();
        let (code, out, e) = run(&["simulate", RANGE, "--cycle", f.to_str().unwrap(), "--json"]);
        assert_eq!(code, Some(0), "{name}: {e}");
        let j: serde_json::Value = serde_json::from_str(&out).unwrap();
        let stem = name.trim_end_matches(".csv");
        energies.push(j[format!("{stem}_wh")].as_f64().unwrap());
    }
    assert!(energies.windows(2).all(|w| w[0] == w[1]), "the same trace in every form: {energies:?}");
    for (name, text, want) in [
        ("nohdr.csv", "0,0\n10,36\n", "line 1 holds numbers, not a header"),
        ("unit.csv", "time,speed\n0,0\n10,10\n", "column \"speed\" names no unit"),
        ("minutes.csv", "Time (min),Speed (km/h)\n0,0\n1,10\n", "time is read in seconds"),
    ] {
        let f = d.join(name);
        std::fs::write(&f, text).unwrap();
        let (code, _, e) = run(&["simulate", RANGE, "--cycle", f.to_str().unwrap()]);
        assert_eq!(code, Some(2), "{name}: {e}");
        assert!(e.contains(want) && e.contains(name), "{want:?} in {e}");
    }
}

#[test]
fn cycle_names_in_any_case_listed_and_run_once() {
    let (code, out, e) = run(&["simulate", RANGE, "--cycle", "WLTC3b", "--cycle", "UDDS", "--json"]);
    assert_eq!(code, Some(0), "{e}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    // WLTC 3b is in the file already: run once, no error.
    assert!(j["wltc3b_wh"].is_number() && j["udds_wh"].is_number(), "{j}");
    for (arg, want) in [
        ("wltp", "did you mean wltc3b?"),
        ("hwfett", "did you mean hwfet?"),
        ("nothing", "(wltc3b, udds, hwfet, us06)"),
    ] {
        let (code, _, e) = run(&["simulate", RANGE, "--cycle", arg]);
        assert_eq!(code, Some(2), "{arg}: {e}");
        assert!(e.contains(want) && e.contains("neither a built-in cycle"), "{want:?} in {e}");
    }
}

/// Results say what they found: each optimum with the metrics its objective names, t100,
/// each cycle's consumption and range, and whether its constraints hold, in `scan`'s and
/// `optimize`'s output and in report.html.
#[test]
fn optima_say_what_they_found() {
    let d = tmp("first-hour-found");
    let out = d.join("out");
    let (code, stdout, e) = run(&["scan", RANGE, "--backend", "cpu", "--starts", "1", "--out", out.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{e}");
    let lines: Vec<&str> = stdout.lines().collect();
    let at = lines.iter().position(|l| l.trim_start().starts_with("quickest_200km J = ")).unwrap();
    let found = lines[at + 1];
    for k in ["t100_s ", " s, wltc3b_range_km ", " km", "wltc3b_wh_per_km ", " Wh/km", "every constraint holds"] {
        assert!(found.contains(k), "{k:?} in {found}");
    }
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("what it is") && html.contains("wltc3b_range_km "), "report.html lists the optima's metrics");
    // Its interactive maps carry the hatching of the constrained objectives and where their
    // optimum lies (the browser test draws them).
    let data = html.split("<script type=\"application/json\" id=\"scan-data\">").nth(1).unwrap();
    let data: serde_json::Value = serde_json::from_str(data.split("</script>").next().unwrap()).unwrap();
    for o in data["objectives"].as_array().unwrap() {
        assert!(
            !o["infeasible"].as_str().unwrap().is_empty()
                && o["hatch"].as_str().unwrap().starts_with("infeasible: fails "),
            "{}",
            o["name"]
        );
        assert_eq!(o["best"].as_array().map(|b| b.len()), Some(2), "{}", o["name"]);
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let row = md.lines().find(|l| l.starts_with("| quickest\\_200km |")).unwrap_or_else(|| panic!("{md}"));
    assert!(row.contains("wltc3b\\_range\\_km ") && row.contains(" km, ") && row.contains("| yes |"), "{row}");
    let (code, stdout, e) = run(&["optimize", RANGE, "--objective", "frugal_8s"]);
    assert_eq!(code, Some(0), "{e}");
    assert!(
        stdout.contains("  found       wltc3b_wh_per_km ") && stdout.contains("  feasible    every constraint holds"),
        "{stdout}"
    );
}

/// A constrained objective's map colours the cells that meet its constraints by the
/// objective itself (there J is its leading metric, in its unit) and leaves the rest to the
/// hatching, so its colour scale spans the feasible values, not the penalties.
#[test]
fn constrained_maps_colour_the_feasible_cells() {
    use drivespace::scan::outputs::figures::{objective_color_range, objective_values};
    let scan = crate::common::load(RANGE, &[]);
    let grid =
        drivespace::scan::evaluate::evaluate(&scan, &drivespace::sim::select::Backend::Cpu, false, false).unwrap();
    let o = scan.objective_index("frugal_8s").unwrap();
    let (values, infeasible) = objective_values(&scan, &grid, o);
    let wh = scan.metric_names.entries.iter().find(|e| e.0 == "wltc3b_wh_per_km").unwrap().1;
    let (mut shown, mut hatched) = (0, 0);
    for c in 0..grid.cells() {
        match values[c] {
            Some(j) => {
                shown += 1;
                assert!(!infeasible[c]);
                // Feasible within the stated 0.1 % tolerance: at most a sliver of penalty.
                let d = j - grid.metric(c, wh).unwrap();
                assert!((-1e-9..0.1).contains(&d), "cell {c}: J is the consumption where feasible ({d})");
            }
            None if infeasible[c] => hatched += 1,
            None => {}
        }
    }
    assert!(shown > 1000 && hatched > 1000, "{shown} shown, {hatched} hatched");
    let (lo, hi) = objective_color_range(&scan.objectives[o], &values);
    let (lo, hi) = (10f64.powf(lo), 10f64.powf(hi));
    assert!(lo > 100.0 && hi < 200.0, "the scale spans the feasible consumption: {lo} .. {hi} Wh/km");
    // Each objective's map draws its own constraints only (and not one a file contour
    // already draws at the same level); metric maps draw none, and say which cycle.
    let specs = drivespace::scan::outputs::figures::heatmap_specs(&scan, &grid, &[]);
    let labels = |file: &str| -> Vec<String> {
        let s = &specs.iter().find(|(i, _)| i.file == file).unwrap_or_else(|| panic!("{file}")).1;
        s.contours.iter().map(|c| c.label.clone()).collect()
    };
    let quick = labels("heatmap_quickest_200km.png");
    assert!(quick.iter().any(|l| l == "wltc3b_range_km >= 200 (constraint)"), "{quick:?}");
    assert!(!quick.iter().any(|l| l.starts_with("t100_s <= 8")), "frugal_8s's constraint is not drawn here: {quick:?}");
    let frugal = labels("heatmap_frugal_8s.png");
    assert!(frugal.iter().any(|l| l == "t100 = 8 s"), "{frugal:?}");
    assert!(
        !frugal.iter().any(|l| l.starts_with("t100_s <= 8")),
        "its t100 <= 8 is the file's t100 = 8 s line: {frugal:?}"
    );
    assert!(!labels("heatmap_t100_s.png").iter().any(|l| l.contains("(constraint)")));
    // The legend's hatching names every constraint, also those no line shows (a miss that
    // is zero on one side has no iso-line).
    let hatch = &specs.iter().find(|(i, _)| i.file == "heatmap_frugal_8s.png").unwrap().1.hatch_label;
    assert_eq!(hatch, "infeasible: fails t100_s <= 8 or wltc3b_miss_s <= 0 or us06_miss_s <= 0");
    let wh = specs.iter().find(|(i, _)| i.file == "heatmap_wltc3b_wh_per_km.png").unwrap();
    assert!(wh.1.title.starts_with("WLTC3B: "), "{}", wh.1.title);
}

/// The masses a datasheet does not give have documented estimates, reported as defaults
/// applied: the rotating mass at 4 % of the body mass, the rotor inertia at 0.05 kg m² per
/// 100 kW. `validate` shows how much the rolling speed term adds at 130 km/h.
#[test]
fn unpublished_masses_have_documented_estimates() {
    let d = tmp("first-hour-masses");
    let text = std::fs::read_to_string(crate::common::repo("scans/cars/nissan-leaf-40.toml")).unwrap();
    let bare: String = text
        .lines()
        .filter(|l| !l.starts_with("rotating_mass_kg") && !l.starts_with("rotor_inertia_kg_m2"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_ne!(bare, text);
    let f = d.join("leaf.toml");
    std::fs::write(&f, &bare).unwrap();
    let scan = drivespace::scan::Scan::load(&f, &[]).unwrap();
    let cfg = scan.nominal.resolve().unwrap();
    assert!((cfg.m3_kg - 0.04 * cfg.m2_kg).abs() < 1e-9, "{}", cfg.m3_kg);
    assert!((cfg.rotor_inertia_kg_m2 - 0.0005 * cfg.p_n_w / 1000.0).abs() < 1e-12, "{}", cfg.rotor_inertia_kg_m2);
    let (code, out, e) = run(&["validate", f.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{e}");
    assert!(out.contains("vehicle.rotating_mass_kg = 4 % of vehicle.body_mass_kg"), "{out}");
    assert!(out.contains("vehicle.rotor_inertia_kg_m2 = 0.05 kg m^2 per 100 kW"), "{out}");
    assert!(out.contains("rolling resistance at 130 km/h") && out.contains("80.7"), "{out}");
}

/// `compare` can add a gearbox to a single-ratio file: its table shows every run's metrics
/// (the variant's shift speed beside the file's `-`) and its plot gains the gear panel.
#[test]
fn compare_adds_a_gearbox_and_shows_it() {
    let d = tmp("first-hour-compare");
    let png = d.join("cmp.png");
    let (code, out, e) =
        run(&["compare", MINI, "--variant", "vehicle.gear_ratios=[14,8]", "--plot", png.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{e}");
    let row = out.lines().find(|l| l.trim_start().starts_with("shift_speed_m_s")).expect("a shift-speed row");
    assert!(row.contains(" -") && row.contains("km/h"), "{row}");
    let five = image::open(&png).unwrap().height();
    let (code, _, e) = run(&["compare", MINI, "--variant", "vehicle.gear_ratio=9", "--plot", png.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{e}");
    assert!(five > image::open(&png).unwrap().height(), "the gear panel adds height");
    // The plot's legend names every run by its colour; the table's name column fits the
    // longest metric name.
    use drivespace::scan::compare;
    let runs =
        compare::compare(&crate::common::repo(MINI), &[], &["vehicle.gear_ratios=[14,8]".into()], &["wltc3b".into()])
            .unwrap();
    let p = compare::plot(&runs);
    let names: Vec<&str> = p.legend.iter().map(|l| l.0.as_str()).collect();
    assert_eq!(names, ["file: the file", "variant 1: vehicle.gear_ratios=[14,8]"]);
    assert_ne!(p.legend[0].1, p.legend[1].1);
    let t = compare::table(&runs);
    let line = |name: &str| t.lines().find(|l| l.trim_start().starts_with(name)).unwrap();
    let (head, row) = (line("metric "), line("wltc3b_range_estimate_km "));
    assert_eq!(head.find(" file").unwrap() + 5, row.find('-').unwrap() + 1, "columns align:\n{t}");
}

/// A Pareto front may be subject to an objective's constraints: only the cells that meet
/// them compete (the unconstrained front of t100 against WLTC consumption is made of cars
/// that miss the cycles; the constrained one of cars that follow both and reach 100 km/h in
/// 8 s). An unknown objective is an error naming the ones there are.
#[test]
fn pareto_fronts_subject_to_constraints() {
    let d = tmp("first-hour-pareto");
    let out = d.join("out");
    let set =
        r#"scan.pareto=[["t100_s","wltc3b_wh_per_km"], {pair=["t100_s","wltc3b_wh_per_km"], subject_to="frugal_8s"}]"#;
    let (code, _, e) =
        run(&["scan", RANGE, "--backend", "cpu", "--starts", "0", "--out", out.to_str().unwrap(), "--set", set]);
    assert_eq!(code, Some(0), "{e}");
    let rows = |f: &str| -> Vec<Vec<f64>> {
        std::fs::read_to_string(out.join(f))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
            .collect()
    };
    let free = rows("pareto_t100_s_wltc3b_wh_per_km.csv");
    let bound = rows("pareto_t100_s_wltc3b_wh_per_km_subject_to_frugal_8s.csv");
    assert!(!free.is_empty() && !bound.is_empty());
    // Columns: gear ratio, peak torque, t100, consumption.
    assert!(bound.iter().all(|r| r[2] <= 8.0 * 1.001), "every constrained cell reaches 100 km/h in 8 s");
    assert!(free.iter().any(|r| r[2] > 8.0 * 1.001), "the free front has slower cars");
    assert!(bound.iter().all(|r| r[0] < 10.2), "no constrained cell has a ratio that caps the speed below the cycles'");
    let bad = r#"scan.pareto=[{pair=["t100_s","wltc3b_wh_per_km"], subject_to="nope"}]"#;
    let (code, _, e) = run(&["validate", RANGE, "--set", bad]);
    assert_eq!(code, Some(2));
    assert!(e.contains("scan.pareto[0].subject_to = \"nope\": no such objective") && e.contains("frugal_8s"), "{e}");
}

/// A reference point is drawn on an N-D slice only where it lies on it: its coordinates on
/// the axes the slice holds fixed are nearest the slice's grid values there.
#[test]
fn reference_points_only_on_the_slices_they_lie_on() {
    let axes = r#"scan.axes=[{path="vehicle.gear_ratio",min=4,max=16,points=12},{path="motor.max_torque_nm",min=150,max=700,points=12},{path="vehicle.body_mass_kg",min=1250,max=1650,points=3},{path="vehicle.drag_coefficient",min=0.25,max=0.35,points=3}]"#;
    let mut scan = crate::common::load("scans/mini-cooper-se-4d.toml", &[axes]);
    let grid =
        drivespace::scan::evaluate::evaluate(&scan, &drivespace::sim::select::Backend::Cpu, false, false).unwrap();
    let at = grid.point(grid.best_cell(0));
    let (on, off) = (vec![9.0, 400.0, at[2], at[3]], vec![9.0, 400.0, at[2], if at[3] > 0.3 { 0.25 } else { 0.35 }]);
    let g = scan.grid.as_mut().unwrap();
    g.reference_points =
        serde_json::from_value(serde_json::json!([{"label": "on", "x": on}, {"label": "off", "x": off}])).unwrap();
    let specs = drivespace::scan::outputs::figures::slice_specs(&scan, &grid, &[]);
    let (_, s) = specs.iter().find(|(i, _)| i.file == "heatmap_j1_gear_ratio-max_torque_nm.png").unwrap();
    let labels: Vec<&str> = s.references.iter().map(|r| r.0.as_str()).collect();
    assert_eq!(labels, ["on"], "{}", s.subtitle);
    assert!(s.subtitle.contains("1 reference point(s) off this slice not drawn"), "{}", s.subtitle);
}

/// The file chooses the metric maps: by default the performance indexes, power, total mass
/// and the cycles' consumption, range and misses, not the derived masses and friction;
/// `"all"` for every metric that varies, or a list, drawn in its order. Objectives always
/// get their maps. A misspelt name is an error with a did-you-mean.
#[test]
fn the_file_chooses_the_metric_maps() {
    let files = |sets: &[&str]| -> Vec<String> {
        let scan = crate::common::load(RANGE, sets);
        let grid =
            drivespace::scan::evaluate::evaluate(&scan, &drivespace::sim::select::Backend::Cpu, false, false).unwrap();
        drivespace::scan::outputs::figures::heatmap_specs(&scan, &grid, &[]).into_iter().map(|(i, _)| i.file).collect()
    };
    let small = r#"scan.axes=[{path="vehicle.gear_ratio",min=4,max=14,points=8},{path="motor.max_torque_nm",min=150,max=500,points=8}]"#;
    let default = files(&[small]);
    for want in
        ["heatmap_frugal_8s.png", "heatmap_t100_s.png", "heatmap_wltc3b_wh_per_km.png", "heatmap_wltc3b_range_km.png"]
    {
        assert!(default.iter().any(|f| f == want), "{want} in {default:?}");
    }
    for not in ["heatmap_m1_kg.png", "heatmap_friction_torque_nm.png", "heatmap_m2_kg.png", "heatmap_wltc3b_wh.png"] {
        assert!(!default.iter().any(|f| f == not), "{not} in {default:?}");
    }
    let all = files(&[small, "scan.maps=\"all\""]);
    assert!(all.iter().any(|f| f == "heatmap_m1_kg.png") && all.len() > default.len());
    let two = files(&[small, r#"scan.maps=["wltc3b_range_km","t100_s"]"#]);
    assert_eq!(two[two.len() - 2..], ["heatmap_wltc3b_range_km.png", "heatmap_t100_s.png"]);
    assert_eq!(two.len(), 4, "two objectives and the two metrics: {two:?}");
    let (code, _, e) = run(&["validate", RANGE, "--set", r#"scan.maps=["t100s"]"#]);
    assert_eq!(code, Some(2));
    assert!(e.contains("scan.maps[0] = \"t100s\": unknown metric (did you mean t100_s?)"), "{e}");
}

/// `fronts` overlays the Pareto fronts of several scans' output folders (here the Mini and a
/// lighter Mini, each subject to frugal_8s's constraints): each front as its scan wrote it,
/// named by its scan (and folder, where two scans share a name). A folder without that
/// front is an error that lists the fronts it has.
#[test]
fn fronts_of_several_scans_in_one_plot() {
    let d = tmp("first-hour-fronts");
    let axes = r#"scan.axes=[{path="vehicle.gear_ratio",min=4,max=14,points=24},{path="motor.max_torque_nm",min=150,max=500,points=24}]"#;
    let pareto = r#"scan.pareto=[{pair=["t100_s","wltc3b_wh_per_km"], subject_to="frugal_8s"}]"#;
    let (a, b) = (d.join("a"), d.join("b"));
    for (out, mass) in [(&a, "1450"), (&b, "1300")] {
        let m = format!("vehicle.body_mass_kg={mass}");
        let args = ["scan", RANGE, "--backend", "cpu", "--starts", "0", "--out", out.to_str().unwrap()];
        let (code, _, e) = run(&[&args[..], &["--set", axes, "--set", pareto, "--set", &m]].concat());
        assert_eq!(code, Some(0), "{e}");
    }
    let png = d.join("fronts.png");
    let (code, out, e) = run(&[
        "fronts",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--pair",
        "t100_s,wltc3b_wh_per_km",
        "--subject-to",
        "frugal_8s",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(0), "{e}");
    assert!(image::open(&png).is_ok() && out.matches("mini-cooper-se-range (").count() == 2, "{out}");
    let (plot, fronts) =
        drivespace::scan::fronts::overlay(&[a.clone(), b.clone()], "t100_s", "wltc3b_wh_per_km", Some("frugal_8s"))
            .unwrap();
    let csv = std::fs::read_to_string(a.join("pareto_t100_s_wltc3b_wh_per_km_subject_to_frugal_8s.csv")).unwrap();
    assert_eq!(fronts[0].points.len(), csv.lines().count() - 1);
    assert_eq!(plot.overlay.len(), 2);
    // The lighter car's front lies below: less consumption at every t100 both reach.
    let best = |f: &drivespace::scan::fronts::Front| f.points.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    assert!(best(&fronts[1]) < best(&fronts[0]));
    let (code, _, e) = run(&["fronts", a.to_str().unwrap(), "--pair", "t100_s,vmax_m_s"]);
    assert_eq!(code, Some(2));
    assert!(
        e.contains("no pareto_t100_s_vmax_m_s.csv")
            && e.contains("pareto_t100_s_wltc3b_wh_per_km_subject_to_frugal_8s.csv"),
        "{e}"
    );
}
