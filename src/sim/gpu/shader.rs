//! The kernels' WGSL source, composed once per process: the structs generated from the Rust
//! lists ([`crate::sim::params`]: `Params`, `P4` and `pack` from the coefficient list,
//! `CycleParams` and `Gears` (an array of `model::MAX_GEARS` of them) from the cycle list,
//! `GearParams` and `in_gear` from the gear list, the settings and state structs from their
//! `gpu_struct!` declarations), then
//! `shaders/common.wgsl` (the torque table and its lookup; the zone torque, the loss
//! formula and the compensated sum, instantiated for `f32` and `vec4<f32>`), then the
//! kernel's own file. Neither kernel file declares a struct that Rust also declares.

use std::fmt::Write as _;
use std::sync::OnceLock;

use crate::sim::params::{
    GpuCycleParams, GpuCycleSettings, GpuCycleState, GpuGearParams, GpuParams, GpuSettings, GpuState,
};

/// The shared WGSL text (see the file's header for its two parts).
pub const COMMON: &str = include_str!("../../../shaders/common.wgsl");
/// The acceleration kernel's own text.
pub const SCAN_KERNEL: &str = include_str!("../../../shaders/scan.wgsl");
/// The drive-cycle kernel's own text.
pub const CYCLE_KERNEL: &str = include_str!("../../../shaders/cycle.wgsl");

/// The line in `common.wgsl` after which every function is instantiated for both widths.
const WIDTHS_MARKER: &str = "// @widths";

fn wgsl_struct(out: &mut String, name: &str, fields: &[(&str, String)]) {
    let _ = writeln!(out, "struct {name} {{");
    for (f, t) in fields {
        let _ = writeln!(out, "    {f}: {t},");
    }
    out.push_str("}\n\n");
}

/// `common.wgsl` with its width-generic part instantiated for `f32` (suffix `1`) and
/// `vec4<f32>` (suffix `4`).
fn common() -> String {
    let (head, generic) = COMMON.split_once(WIDTHS_MARKER).expect("common.wgsl has its @widths marker");
    let mut out = String::from(head);
    for (t, suffix) in [("f32", "1"), ("vec4<f32>", "4")] {
        out.push_str(&generic.replace("$T", t).replace("$S", suffix));
    }
    out
}

/// `P4` (four configurations' `Params` as vec4 lanes) and `pack`, from the coefficient list.
fn lanes4(out: &mut String) {
    let fields = GpuParams::wgsl_fields();
    out.push_str("// Four configurations' constants as vec4 lanes (generated with Params).\nstruct P4 {\n");
    for (f, _) in &fields {
        let _ = writeln!(out, "    {f}: vec4<f32>,");
    }
    out.push_str("}\n\nfn pack(a: Params, b: Params, c: Params, d: Params) -> P4 {\n    var q: P4;\n");
    for (f, _) in &fields {
        let _ = writeln!(out, "    q.{f} = vec4(a.{f}, b.{f}, c.{f}, d.{f});");
    }
    out.push_str("    return q;\n}\n\n");
}

/// `in_gear`: lane by lane, the coefficients of gear `g[lane]` (the gear list).
fn in_gear(out: &mut String) {
    out.push_str("// Lane by lane, the coefficients of gear g[lane] (generated with GearParams).\n");
    out.push_str("fn in_gear(p: P4, q: G4, g: vec4<u32>) -> P4 {\n    var r = p;\n");
    for f in GpuGearParams::GEAR_COEFFS {
        let _ = writeln!(out, "    r.{f} = vec4(q.a.{f}[g.x], q.b.{f}[g.y], q.c.{f}[g.z], q.d.{f}[g.w]);");
    }
    out.push_str("    return r;\n}\n\n");
}

fn header(out: &mut String, kernel: &str) {
    let _ = writeln!(
        out,
        "// drivespace {kernel} kernel, composed by src/sim/gpu/shader.rs: generated structs, then\n\
         // shaders/common.wgsl, then shaders/{kernel}.wgsl.\n"
    );
}

/// The acceleration kernel's full source.
pub fn scan_source() -> &'static str {
    static SRC: OnceLock<String> = OnceLock::new();
    SRC.get_or_init(|| {
        let mut s = String::new();
        header(&mut s, "scan");
        wgsl_struct(&mut s, GpuSettings::WGSL_NAME, &GpuSettings::wgsl_fields());
        wgsl_struct(&mut s, GpuParams::WGSL_NAME, &GpuParams::wgsl_fields());
        wgsl_struct(&mut s, GpuState::WGSL_NAME, &GpuState::wgsl_fields());
        wgsl_struct(&mut s, GpuGearParams::WGSL_NAME, &GpuGearParams::wgsl_fields());
        lanes4(&mut s);
        in_gear(&mut s);
        s.push_str(&common());
        s.push_str(SCAN_KERNEL);
        s
    })
}

/// The drive-cycle kernel's full source.
pub fn cycle_source() -> &'static str {
    static SRC: OnceLock<String> = OnceLock::new();
    SRC.get_or_init(|| {
        let mut s = String::new();
        header(&mut s, "cycle");
        wgsl_struct(&mut s, GpuCycleSettings::WGSL_NAME, &GpuCycleSettings::wgsl_fields());
        wgsl_struct(&mut s, GpuCycleParams::WGSL_NAME, &GpuCycleParams::wgsl_fields());
        wgsl_struct(&mut s, GpuCycleState::WGSL_NAME, &GpuCycleState::wgsl_fields());
        let _ = writeln!(
            s,
            "// One configuration's coefficients in each of its gears.\nalias Gears = array<{}, {}>;\n",
            GpuCycleParams::WGSL_NAME,
            crate::model::MAX_GEARS
        );
        s.push_str(&common());
        s.push_str(CYCLE_KERNEL);
        s
    })
}

/// Every generated struct of a kernel as `(WGSL name, Rust (field, offset) list, Rust size)`,
/// for the layout test.
pub type StructLayout = (&'static str, Vec<(&'static str, usize)>, usize);

/// The generated structs of the acceleration kernel.
pub fn scan_layouts() -> Vec<StructLayout> {
    use std::mem::size_of;
    vec![
        (GpuSettings::WGSL_NAME, GpuSettings::layout(), size_of::<GpuSettings>()),
        (GpuParams::WGSL_NAME, GpuParams::layout(), size_of::<GpuParams>()),
        (GpuState::WGSL_NAME, GpuState::layout(), size_of::<GpuState>()),
        (GpuGearParams::WGSL_NAME, GpuGearParams::layout(), size_of::<GpuGearParams>()),
    ]
}

/// The generated structs of the drive-cycle kernel.
pub fn cycle_layouts() -> Vec<StructLayout> {
    use std::mem::size_of;
    vec![
        (GpuCycleSettings::WGSL_NAME, GpuCycleSettings::layout(), size_of::<GpuCycleSettings>()),
        (GpuCycleParams::WGSL_NAME, GpuCycleParams::layout(), size_of::<GpuCycleParams>()),
        (GpuCycleState::WGSL_NAME, GpuCycleState::layout(), size_of::<GpuCycleState>()),
    ]
}
