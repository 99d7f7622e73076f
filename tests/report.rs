//! report.html in a real browser: Debian's Chromium, headless, driven over the Chrome
//! DevTools Protocol. The test scans the shipped Mini file, loads its report, checks that
//! the page runs without script errors, hovers a cell of the first interactive map and
//! compares what the page shows with that cell's row of grid.csv, pins it by a click, and
//! keeps a screenshot (target/tmp/artifacts/report-hover.png).
//!
//! Without a browser the test prints a notice and passes, unless
//! `DRIVESPACE_REQUIRE_BROWSER=1` (CI sets it), where a missing browser fails it.

use crate::common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use drivespace::scan::drawn::sample_axis;
use drivespace::sim::select::Backend;
use serde_json::{Value, json};
use tungstenite::{Message, WebSocket};

fn find_browser() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("DRIVESPACE_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    for dir in std::env::split_paths(&path) {
        for name in ["chromium", "chromium-browser", "google-chrome"] {
            let p = dir.join(name);
            if p.is_file() {
                return Some(p);
            }
        }
    }
    None
}

/// A headless Chromium with its own profile, killed on drop (the profile's folder goes
/// after it, with the field).
struct Browser {
    child: Child,
    port: u16,
    _profile: common::TmpDir,
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Browser {
    fn start(exe: &Path, profile: common::TmpDir) -> Browser {
        let mut child = Command::new(exe)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--remote-debugging-port=0",
                "--window-size=1200,900",
            ])
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg("about:blank")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start chromium");
        // "DevTools listening on ws://127.0.0.1:PORT/devtools/browser/..."
        let stderr = child.stderr.take().expect("stderr");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(|l| l.ok()) {
                if let Some(rest) = line.split("ws://127.0.0.1:").nth(1) {
                    let port: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
                    let _ = tx.send(port.parse::<u16>().unwrap_or(0));
                }
            }
        });
        let port = rx.recv_timeout(Duration::from_secs(60)).expect("chromium prints its DevTools port");
        Browser { child, port, _profile: profile }
    }

    /// The first page target's WebSocket URL (from the /json/list endpoint).
    fn page_ws(&self) -> String {
        let t0 = Instant::now();
        loop {
            let mut s = TcpStream::connect(("127.0.0.1", self.port)).expect("connect to DevTools");
            write!(s, "GET /json/list HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nConnection: close\r\n\r\n", self.port).unwrap();
            s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
            let body = read_http_body(&mut s);
            let json = body.as_str();
            let list: Value = serde_json::from_str(json).unwrap_or(json!([]));
            if let Some(url) = list
                .as_array()
                .and_then(|a| a.iter().find(|t| t["type"] == "page"))
                .and_then(|t| t["webSocketDebuggerUrl"].as_str())
            {
                return url.to_string();
            }
            assert!(t0.elapsed() < Duration::from_secs(30), "no page target: {body}");
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

/// A DevTools session on one page: commands by id, events kept.
struct Cdp {
    ws: WebSocket<TcpStream>,
    next: u64,
    events: Vec<Value>,
}

impl Cdp {
    fn connect(url: &str) -> Cdp {
        let hostport = url.trim_start_matches("ws://").split('/').next().unwrap().to_string();
        let stream = TcpStream::connect(hostport).unwrap();
        stream.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
        let (ws, _) = tungstenite::client(url, stream).expect("WebSocket handshake");
        Cdp { ws, next: 1, events: Vec::new() }
    }

    fn call(&mut self, method: &str, params: Value) -> Value {
        let id = self.next;
        self.next += 1;
        self.ws.send(Message::Text(json!({"id": id, "method": method, "params": params}).to_string().into())).unwrap();
        loop {
            let m = self.ws.read().expect("DevTools message");
            let Message::Text(t) = m else { continue };
            let v: Value = serde_json::from_str(t.as_str()).unwrap();
            if v["id"] == id {
                assert!(v.get("error").is_none(), "{method}: {v}");
                return v["result"].clone();
            }
            self.events.push(v);
        }
    }

    fn eval(&mut self, expr: &str) -> Value {
        let r = self.call("Runtime.evaluate", json!({"expression": expr, "returnByValue": true, "awaitPromise": true}));
        assert!(r.get("exceptionDetails").is_none(), "{expr}: {r}");
        r["result"]["value"].clone()
    }

    fn wait_event(&mut self, method: &str, timeout: Duration) {
        let t0 = Instant::now();
        while !self.events.iter().any(|e| e["method"] == method) {
            assert!(t0.elapsed() < timeout, "no {method}");
            let m = self.ws.read().expect("DevTools message");
            if let Message::Text(t) = m {
                self.events.push(serde_json::from_str(t.as_str()).unwrap());
            }
        }
    }

    /// Script errors: uncaught exceptions, console errors, and error log entries.
    fn errors(&self) -> Vec<String> {
        self.events
            .iter()
            .filter(|e| {
                e["method"] == "Runtime.exceptionThrown"
                    || (e["method"] == "Runtime.consoleAPICalled" && e["params"]["type"] == "error")
                    || (e["method"] == "Log.entryAdded" && e["params"]["entry"]["level"] == "error")
            })
            .map(|e| e.to_string())
            .collect()
    }
}

#[test]
fn report_html_renders_and_hover_shows_the_cell() {
    let Some(exe) = find_browser() else {
        assert!(
            std::env::var("DRIVESPACE_REQUIRE_BROWSER").as_deref() != Ok("1"),
            "DRIVESPACE_REQUIRE_BROWSER=1 but no chromium was found (install Debian's chromium)"
        );
        eprintln!("notice: no chromium found; the report.html browser test is skipped");
        return;
    };
    let d = common::tmp("report-html");
    let out = d.join("out");
    // The file in a folder of a long name: a long unbroken path in the settings table.
    let long = d.join("a".repeat(160));
    std::fs::create_dir_all(&long).unwrap();
    std::fs::copy(common::repo("scans/mini-cooper-se.toml"), long.join("mini.toml")).unwrap();
    let scan = drivespace::scan::Scan::load(&long.join("mini.toml"), &[]).unwrap();
    drivespace::scan::pipeline::run_scan(&scan, &drivespace::scan::pipeline::RunOptions::new(&Backend::Cpu), &out)
        .unwrap();
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    // Self-contained: no external resource is referenced.
    for bad in ["src=\"http", "href=\"http", "src=\"//", "<link", "@import", "url(http"] {
        assert!(!html.contains(bad), "report.html references an external resource ({bad})");
    }
    for want in ["Inputs as resolved", "rated power P_N", "Refined optima", "id=\"canvas-0\"", "data:image/png;base64,"]
    {
        assert!(html.contains(want), "report.html lacks {want}");
    }

    let browser = Browser::start(&exe, common::tmp("chromium-profile"));
    let mut cdp = Cdp::connect(&browser.page_ws());
    cdp.call("Runtime.enable", json!({}));
    cdp.call("Log.enable", json!({}));
    cdp.call("Page.enable", json!({}));
    cdp.call(
        "Emulation.setDeviceMetricsOverride",
        json!({"width": 1100, "height": 900, "deviceScaleFactor": 1, "mobile": false}),
    );
    let url = format!("file://{}", out.join("report.html").display());
    cdp.call("Page.navigate", json!({ "url": url }));
    cdp.wait_event("Page.loadEventFired", Duration::from_secs(60));
    assert_eq!(cdp.eval("document.body.dataset.ready || ''"), json!("1"), "the page's script finished");
    let n_maps = cdp.eval("document.querySelectorAll('canvas.cells').length").as_u64().unwrap();
    assert_eq!(n_maps as usize, scan.objectives.len(), "one interactive map per objective");
    let n_imgs =
        cdp.eval("[...document.images].filter(i => i.complete && i.naturalWidth > 0).length").as_u64().unwrap();
    assert!(n_imgs >= 10, "embedded figures decode: {n_imgs}");
    // Nothing is wider than the page at 1100 px (the settings table's hash and path wrap).
    let fits = cdp.eval(
        "(() => { const b = document.body.getBoundingClientRect().right + 1; \
         return [document.documentElement.scrollWidth, [...document.querySelectorAll('table')].filter(t => t.getBoundingClientRect().right > b).length]; })()",
    );
    assert!(fits[0].as_f64().unwrap() <= 1100.0 && fits[1] == json!(0), "the page fits 1100 px: {fits}");
    // Each map has its axis ticks, a colour bar and the refined optimum marked, where the
    // refinement put it.
    let deco = cdp.eval(
        "(() => { const t = (id) => Number(document.getElementById(id).dataset.ticks || 0); \
         return [t('xaxis-0'), t('yaxis-0'), t('bar-0'), document.getElementById('canvas-0').dataset.optimum || '', document.getElementById('key-0').textContent]; })()",
    );
    for k in 0..3 {
        assert!(deco[k].as_u64().unwrap() >= 3, "ticks on the axes and the colour bar: {deco}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let best = &summary["objectives"][&scan.objectives[0].objective.name]["best"]["x"];
    let g0 = scan.grid.as_ref().unwrap();
    let (a0, a1) = (&g0.axes[0], &g0.axes[1]);
    let (bx, by) = (best[a0.path.name()].as_f64().unwrap(), best[a1.path.name()].as_f64().unwrap());
    let want_x = (bx - a0.min) / (a0.max - a0.min) * 480.0;
    let want_y = (1.0 - (by - a1.min) / (a1.max - a1.min)) * 480.0;
    let at: Vec<f64> = deco[3].as_str().unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    assert!(
        (at[0] - want_x).abs() < 4.0 && (at[1] - want_y).abs() < 4.0,
        "optimum at {at:?}, want ({want_x}, {want_y})"
    );
    assert!(deco[4].as_str().unwrap().contains("star: the refined optimum"), "{deco}");

    // Hover one cell of the first map (a sampled cell away from the edges).
    let g = scan.grid.as_ref().unwrap();
    let (nx, ny) = (g.axes[0].points, g.axes[1].points);
    let (sx, sy) = (sample_axis(nx), sample_axis(ny));
    let (kx, ky) = (sx.len() * 3 / 10, sy.len() * 7 / 10);
    let rect = cdp.eval(
        "(() => { const c = document.getElementById('canvas-0'); c.scrollIntoView({block: 'center'}); \
         const r = c.getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; })()",
    );
    let r: Vec<f64> = rect.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let x = r[0] + (kx as f64 + 0.5) * r[2] / sx.len() as f64;
    let y = r[1] + ((sy.len() - 1 - ky) as f64 + 0.5) * r[3] / sy.len() as f64;
    cdp.call("Input.dispatchMouseEvent", json!({"type": "mouseMoved", "x": x, "y": y}));
    let shown = cdp.eval(
        "(() => { const h = document.getElementById('hover-0'); \
         return {cell: h.dataset.cell, rows: [...h.querySelectorAll('tr')].map(t => [t.dataset.key, t.querySelector('.v').textContent])}; })()",
    );
    let (ix, iy) = (sx[kx], sy[ky]);
    assert_eq!(shown["cell"], json!(format!("{ix},{iy}")), "hover names the cell under the pointer");

    // The cell's row of grid.csv (cell numbering: axis 0 fastest).
    let csv = std::fs::read_to_string(out.join("grid.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let row: Vec<&str> = lines.nth(ix + nx * iy).unwrap().split(',').collect();
    let shown_rows: Vec<(String, String)> = shown["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_str().unwrap().to_string(), p[1].as_str().unwrap().to_string()))
        .collect();
    let shown_value = |key: &str| -> f64 {
        let (_, v) =
            shown_rows.iter().find(|(k, _)| k == key || k.starts_with(&format!("{key} ["))).unwrap_or_else(|| {
                panic!("hover panel lacks {key}: {shown_rows:?}");
            });
        v.parse().unwrap_or_else(|_| panic!("{key}: {v}"))
    };
    let mut checked = 0;
    for key in ["vehicle.gear_ratio", "motor.max_torque_nm", "t100_s", "t_quarter_s", "j1"] {
        let col = header.iter().position(|h| *h == key).unwrap();
        let want: f64 = row[col].parse().unwrap();
        let got = shown_value(key);
        assert!((got - want).abs() <= 1e-5 * want.abs().max(1.0), "{key}: page shows {got}, grid.csv has {want}");
        checked += 1;
    }
    // Speeds are shown in km/h.
    let col = header.iter().position(|h| *h == "vmax_m_s").unwrap();
    let want: f64 = row[col].parse::<f64>().unwrap() * 3.6;
    let got = shown_value("vmax_m_s");
    assert!((got - want).abs() <= 1e-4 * want, "vmax: page shows {got} km/h, grid.csv has {want}");
    assert_eq!(checked, 5);

    // A click pins the cell; the pinned panel keeps it when the pointer moves on.
    cdp.call(
        "Input.dispatchMouseEvent",
        json!({"type": "mousePressed", "x": x, "y": y, "button": "left", "clickCount": 1}),
    );
    cdp.call(
        "Input.dispatchMouseEvent",
        json!({"type": "mouseReleased", "x": x, "y": y, "button": "left", "clickCount": 1}),
    );
    cdp.call("Input.dispatchMouseEvent", json!({"type": "mouseMoved", "x": x + 40.0, "y": y - 40.0}));
    assert_eq!(cdp.eval("document.getElementById('pinned-0').dataset.cell"), json!(format!("{ix},{iy}")));
    assert_ne!(cdp.eval("document.getElementById('hover-0').dataset.cell"), json!(format!("{ix},{iy}")));

    let shot = cdp.call("Page.captureScreenshot", json!({"format": "png"}));
    let png = base64_decode(shot["data"].as_str().unwrap());
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("artifacts");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("report-hover.png"), &png).unwrap();
    assert!(png.starts_with(b"\x89PNG"), "a PNG screenshot");
    eprintln!("screenshot: {}", dir.join("report-hover.png").display());

    let errors = cdp.errors();
    assert!(errors.is_empty(), "script errors: {errors:?}");
}

/// The body of an HTTP/1.1 response (by its Content-Length; the server keeps the connection).
fn read_http_body(s: &mut TcpStream) -> String {
    let mut r = BufReader::new(s);
    let mut len = 0usize;
    loop {
        let mut line = String::new();
        if r.read_line(&mut line).unwrap_or(0) == 0 {
            break;
        }
        let l = line.trim_end();
        if l.is_empty() {
            break;
        }
        if let Some(v) = l.to_ascii_lowercase().strip_prefix("content-length:") {
            len = v.trim().parse().unwrap_or(0);
        }
    }
    let mut body = vec![0u8; len];
    r.read_exact(&mut body).unwrap();
    String::from_utf8_lossy(&body).into_owned()
}

fn base64_decode(s: &str) -> Vec<u8> {
    use base64::Engine as _;
    base64::engine::general_purpose::STANDARD.decode(s).unwrap()
}
