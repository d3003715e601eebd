//! The viewer's data, page, server and, where Chromium is installed, what a browser draws.

use std::io::{Read, Write};
use std::net::TcpStream;
use vehpose_data::forecast::{
    BASELINE_COLOUR, ForecastScene, OURS_COLOUR, PairRisk, PoseTrack, RISK_COLOUR,
};
use vehpose_viewer::{SetInfo, ViewerServer, ViewerSet, browser};

/// A standing body with its pelvis at (x, y).
fn body(x: f64, y: f64) -> [[f64; 3]; 15] {
    let offsets = [
        [0.0, 0.0, 0.95],
        [0.0, 0.1, 0.95],
        [0.0, 0.1, 0.5],
        [0.0, 0.1, 0.05],
        [0.0, -0.1, 0.95],
        [0.0, -0.1, 0.5],
        [0.0, -0.1, 0.05],
        [0.0, 0.0, 1.45],
        [0.0, 0.0, 1.75],
        [0.0, 0.2, 1.45],
        [0.0, 0.25, 1.15],
        [0.0, 0.25, 0.9],
        [0.0, -0.2, 1.45],
        [0.0, -0.25, 1.15],
        [0.0, -0.25, 0.9],
    ];
    offsets.map(|o| [x + o[0], y + o[1], o[2]])
}

/// A walk along x at 1.2 m/s (10 Hz) from frame `from` for `n` frames, shifted by `dy`.
fn walk(from: usize, n: usize, dy: f64) -> PoseTrack {
    (from..from + n)
        .map(|t| body(0.12 * t as f64, dy))
        .collect()
}

fn car(cx: f64, cy: f64) -> [[f64; 3]; 8] {
    let (l, w, h) = (4.5, 1.9, 1.5);
    let mut c = [[0.0; 3]; 8];
    for (k, (dx, dy)) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
        .iter()
        .enumerate()
    {
        c[k] = [cx + dx * l / 2.0, cy + dy * w / 2.0, 0.0];
        c[k + 4] = [cx + dx * l / 2.0, cy + dy * w / 2.0, h];
    }
    c
}

/// A sample whose baseline is 0.3 m to the left of the truth and ours 0.1 m to the right.
fn scene(title: &str) -> ForecastScene {
    ForecastScene {
        title: title.to_string(),
        observed: vec![walk(0, 10, 0.0)],
        truth: vec![walk(10, 10, 0.0)],
        forecasts: vec![
            ("tbiformer".into(), BASELINE_COLOUR, vec![walk(10, 10, 0.3)]),
            ("full (ours)".into(), OURS_COLOUR, vec![walk(10, 10, -0.1)]),
        ],
        vehicles: vec![(0..20).map(|t| car(-6.0 + 0.8 * t as f64, 4.0)).collect()],
        fps: 10.0,
        horizons: vec![2, 6, 10],
        skeleton: Default::default(),
        risks: Vec::new(),
    }
}

/// A stream sample: the car passes 0.4 m from the forecast body, flagged.
fn risky_scene(title: &str) -> ForecastScene {
    ForecastScene {
        risks: vec![PairRisk {
            pedestrian: 0,
            vehicle: 0,
            distance_m: 0.4,
            time_s: 0.5,
            point: body(1.8, -0.1)[11],
            flagged: true,
        }],
        ..scene(title)
    }
}

fn info() -> SetInfo {
    SetInfo {
        title: "full vs tbiformer </script><b>".into(),
        split: "test".into(),
        condition: "N_p=1, K=1".into(),
    }
}

fn set() -> ViewerSet {
    ViewerSet::from_scenes(info(), &[scene("a"), scene("b")], &[3, 7]).unwrap()
}

#[test]
fn per_sample_errors_are_the_offsets() {
    let s = set();
    assert_eq!(s.meta.samples.len(), 2);
    assert_eq!(s.meta.samples[1].index, 7);
    assert_eq!((s.meta.t_in, s.meta.t_out), (10, 10));
    assert_eq!(s.meta.horizons, vec![2, 6, 10]);
    let e = &s.meta.samples[0].errors;
    assert_eq!(e[0].model, "tbiformer");
    for (row, mm) in e.iter().zip([300.0, 100.0]) {
        assert_eq!(row.jpe_mm.len(), 10);
        for f in 0..10 {
            assert!((row.jpe_mm[f] - mm).abs() < 0.05, "{row:?}");
            assert!((row.fde_mm[f] - mm).abs() < 0.05, "{row:?}");
            assert!(row.ape_mm[f].abs() < 0.05, "{row:?}");
        }
    }
    assert_eq!(s.meta.models[0].color, "#1f5adc");
    assert_eq!(s.meta.models[1].color, "#dc1e1e");
    assert_eq!(s.meta.truth.color, "#009e3c");
    assert_eq!(s.meta.bones.len(), 14);
    assert_eq!(s.meta.box_edges.len(), 12);
}

#[test]
fn risks_reach_the_page_and_a_risk_of_no_vehicle_is_refused() {
    let plain = set();
    assert_eq!(plain.meta.risk_color, None);
    assert!(
        !vehpose_viewer::script_json(&plain)
            .unwrap()
            .contains("risk")
    );
    let s = ViewerSet::from_scenes(info(), &[scene("a"), risky_scene("r")], &[0, 1]).unwrap();
    assert_eq!(s.meta.risk_color.as_deref(), Some("#ff8c00"));
    assert!(s.samples[0].risks.is_empty());
    assert_eq!(s.samples[1].risks, risky_scene("r").risks);
    let mut bad = risky_scene("bad");
    bad.risks[0].vehicle = 3;
    let e = ViewerSet::from_scenes(info(), &[bad], &[4])
        .unwrap_err()
        .to_string();
    assert!(e.contains("sample 4") && e.contains("vehicle 3"), "{e}");
}

#[test]
fn bad_scenes_are_refused_with_the_sample_named() {
    let mut nan = scene("nan");
    nan.truth[0][4][2][1] = f64::NAN;
    let e = ViewerSet::from_scenes(info(), &[scene("a"), nan], &[0, 5])
        .unwrap_err()
        .to_string();
    assert!(e.contains("sample 5") && e.contains("frame 4"), "{e}");

    let mut other = scene("other");
    other.forecasts.pop();
    let e = ViewerSet::from_scenes(info(), &[scene("a"), other], &[0, 1])
        .unwrap_err()
        .to_string();
    assert!(e.contains("sample 1") && e.contains("models"), "{e}");

    let mut short = scene("short");
    short.forecasts[1].2[0].pop();
    let e = ViewerSet::from_scenes(info(), &[short], &[2])
        .unwrap_err()
        .to_string();
    assert!(e.contains("sample 2") && e.contains("9 frames"), "{e}");

    assert!(ViewerSet::from_scenes(info(), &[], &[]).is_err());
}

#[test]
fn the_page_carries_the_data_and_the_bundle() {
    let s = set();
    let page = s.page().unwrap();
    // The title's "</script>" is escaped, so only the page's own two elements close.
    assert_eq!(page.matches("</script>").count(), 2);
    assert!(
        vehpose_viewer::VIEWER_JS.len() > 100_000,
        "three.js is bundled"
    );
    assert!(page.contains(vehpose_viewer::VIEWER_JS));
    let start = page
        .find("id=\"vehpose-data\" type=\"application/json\">")
        .unwrap();
    let json = &page[start..];
    let json = &json[json.find('>').unwrap() + 1..json.find("</script>").unwrap()];
    let back: ViewerSet = serde_json::from_str(json).unwrap();
    assert_eq!(back.meta, s.meta);
    assert_eq!(back.samples.len(), 2);
    assert_eq!(back.samples[0].truth[0][3], s.samples[0].truth[0][3]);

    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("view.html");
    vehpose_viewer::write_html(&s, &out).unwrap();
    assert_eq!(std::fs::read_to_string(&out).unwrap(), page);
    // The served page has no inline samples.
    let served = vehpose_viewer::served_page();
    assert!(served.contains("type=\"application/json\"></script>"));
}

/// One HTTP/1.0 request to the server: (status, body).
fn http(url: &str, method: &str, path: &str) -> (u16, String) {
    let addr = url.trim_start_matches("http://").trim_end_matches('/');
    let mut s = TcpStream::connect(addr).unwrap();
    write!(s, "{method} {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n").unwrap();
    let mut reply = String::new();
    s.read_to_string(&mut reply).unwrap();
    let status = reply[9..12].parse().unwrap();
    let body = reply.split_once("\r\n\r\n").map_or("", |p| p.1).to_string();
    (status, body)
}

/// Serves `set` on a free port while `f` runs.
fn with_server(set: ViewerSet, f: impl FnOnce(&str)) {
    let server = ViewerServer::bind("127.0.0.1:0").unwrap();
    let url = server.url().to_string();
    let stop = server.stopper();
    let handle = std::thread::spawn(move || server.serve(&set));
    f(&url);
    stop.stop();
    handle.join().unwrap().unwrap();
}

#[test]
fn the_server_answers_the_page_the_index_and_each_sample() {
    let s = set();
    let expected = s.clone();
    with_server(s, |url| {
        let (code, page) = http(url, "GET", "/");
        assert_eq!(code, 200);
        assert!(page.contains("<canvas id=\"view\">"));
        let (code, index) = http(url, "GET", "/api/index.json");
        assert_eq!(code, 200);
        let meta: vehpose_viewer::ViewerMeta = serde_json::from_str(&index).unwrap();
        assert_eq!(meta, expected.meta);
        let (code, one) = http(url, "GET", "/api/sample/1.json?x=1");
        assert_eq!(code, 200);
        let one: vehpose_viewer::ViewerSample = serde_json::from_str(&one).unwrap();
        assert_eq!(one, expected.samples[1]);
        let (code, msg) = http(url, "GET", "/api/sample/2.json");
        assert_eq!(code, 404);
        assert!(msg.contains("samples 0 to 1"), "{msg}");
        assert_eq!(http(url, "GET", "/nothing").0, 404);
        assert_eq!(http(url, "POST", "/").0, 405);
    });
}

#[test]
fn a_taken_port_is_a_clear_error() {
    let first = ViewerServer::bind("127.0.0.1:0").unwrap();
    let addr = first
        .url()
        .trim_start_matches("http://")
        .trim_end_matches('/');
    let e = ViewerServer::bind(addr).err().unwrap().to_string();
    assert!(e.contains(addr), "{e}");
}

/// The browser test: headless Chromium loads the served viewer at the last forecast frame,
/// waits until the page says its scene is drawn, and the screenshot shows the truth, both
/// models and the vehicle's black edges. The self-contained file draws the same. The panel
/// is hidden (`panel=0`) because its legend has swatches of the same colours.
#[test]
fn chromium_draws_the_served_and_the_offline_viewer() {
    let Some(chromium) = browser::find_chromium() else {
        eprintln!("skipped: no Chromium (install Debian's `chromium` or set VEHPOSE_CHROMIUM)");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let colours = browser::LAYER_COLOURS.map(|(_, c)| c);
    let check = |png: &std::path::Path| {
        let c = browser::census(png, &colours, 12).unwrap();
        assert_eq!((c.width, c.height), (1000, 700));
        let total = (c.width * c.height) as usize;
        assert!(c.foreground > total / 50, "nearly blank: {c:?}");
        for ((name, _), n) in browser::LAYER_COLOURS.iter().zip(&c.near) {
            assert!(*n > 60, "{name}: only {n} pixels in {c:?}");
        }
    };
    let s = set();
    let offline = dir.path().join("view.html");
    vehpose_viewer::write_html(&s, &offline).unwrap();
    with_server(s, |url| {
        let png = dir.path().join("served.png");
        let cap = browser::screenshot(
            &chromium,
            &format!("{url}?sample=1&frame=19&play=0&panel=0"),
            &png,
            (1000, 700),
            4000,
        )
        .unwrap();
        assert!(cap.dom.contains("data-sample=\"1\""));
        check(&png);
        std::fs::copy(&png, std::env::temp_dir().join("vehpose-viewer-served.png")).ok();
    });
    let png = dir.path().join("offline.png");
    let url = format!("file://{}?frame=19&play=0&panel=0", offline.display());
    browser::screenshot(&chromium, &url, &png, (1000, 700), 4000).unwrap();
    check(&png);
    // A stream sample: the flagged vehicle's edges and the closest point in the risk colour.
    let risky = ViewerSet::from_scenes(info(), &[risky_scene("r")], &[0]).unwrap();
    let page = dir.path().join("risk.html");
    vehpose_viewer::write_html(&risky, &page).unwrap();
    let png = dir.path().join("risk.png");
    let url = format!("file://{}?frame=15&play=0&panel=0", page.display());
    browser::screenshot(&chromium, &url, &png, (1000, 700), 4000).unwrap();
    let c = browser::census(&png, &[RISK_COLOUR, [0, 0, 0]], 12).unwrap();
    assert!(
        c.near[0] > 60,
        "risk colour: only {} pixels in {c:?}",
        c.near[0]
    );
    std::fs::copy(&png, std::env::temp_dir().join("vehpose-viewer-risk.png")).ok();
}

/// The controls, driven as a person would by `web/tests/interact.mjs` (playwright-core and
/// headless Chromium): stepping samples by button, key and list, play / pause, the slider
/// and arrow keys, every toggle, top and reset view, orbit and zoom, and no page errors.
#[test]
fn chromium_works_every_control() {
    let Some(chromium) = browser::find_chromium() else {
        eprintln!("skipped: no Chromium (install Debian's `chromium` or set VEHPOSE_CHROMIUM)");
        return;
    };
    let modules = std::path::Path::new(vehpose_viewer::NODE_MODULES);
    if !modules.join("playwright-core").is_dir() {
        eprintln!(
            "skipped: playwright-core is not installed (the bundle came from VEHPOSE_VIEWER_JS)"
        );
        return;
    }
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("web/tests/interact.mjs");
    let three =
        ViewerSet::from_scenes(info(), &[scene("a"), scene("b"), scene("c")], &[0, 1, 2]).unwrap();
    // And a stream's output, where every sample has risks: one more toggle and layer.
    let risky = [risky_scene("a"), risky_scene("b"), risky_scene("c")];
    let stream = ViewerSet::from_scenes(info(), &risky, &[0, 1, 2]).unwrap();
    for set in [three, stream] {
        interact(&script, &chromium, modules, set);
    }
}

/// Runs `web/tests/interact.mjs` against `set` served on localhost.
fn interact(
    script: &std::path::Path,
    chromium: &std::path::Path,
    modules: &std::path::Path,
    set: ViewerSet,
) {
    with_server(set, |url| {
        let out = std::process::Command::new("node")
            .arg(script)
            .arg(url)
            .arg(chromium)
            .arg(modules)
            .output()
            .expect("node runs (the build used it)");
        let said = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(out.status.success(), "{said}");
        assert!(said.contains("all viewer controls work"), "{said}");
    });
}

/// Sends raw bytes and returns the status code of the reply (0 when the server closed the
/// connection without one).
fn raw_status(url: &str, request: &[u8]) -> u16 {
    let addr = url.trim_start_matches("http://").trim_end_matches('/');
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(std::time::Duration::from_secs(20)))
        .unwrap();
    // The server may close while a long request is still being written.
    let _ = s.write_all(request);
    let mut reply = Vec::new();
    let _ = s.read_to_end(&mut reply);
    let reply = String::from_utf8_lossy(&reply);
    reply.get(9..12).and_then(|c| c.parse().ok()).unwrap_or(0)
}

/// Hostile requests (issue 16): a declared body of 10¹⁴ bytes (tiny_http aborted the whole
/// process on it), a head of 1 MB, a foreign `Host` (DNS rebinding), a client that sends
/// half a request and waits. Each gets an error or a closed connection, and the server goes
/// on answering.
#[test]
fn hostile_requests_do_not_bring_the_server_down() {
    with_server(set(), |url| {
        let addr = url.trim_start_matches("http://").trim_end_matches('/');
        let huge =
            format!("POST / HTTP/1.1\r\nHost: {addr}\r\nContent-Length: 99999999999999\r\n\r\n");
        assert_eq!(raw_status(url, huge.as_bytes()), 405);
        let get_body =
            format!("GET / HTTP/1.1\r\nHost: {addr}\r\nContent-Length: 99999999999999\r\n\r\n");
        assert_eq!(raw_status(url, get_body.as_bytes()), 413);
        let big_head = format!(
            "GET / HTTP/1.1\r\nHost: {addr}\r\nX-Filler: {}\r\n\r\n",
            "a".repeat(1 << 20)
        );
        assert_ne!(raw_status(url, big_head.as_bytes()), 200);
        let port = addr.rsplit_once(':').unwrap().1;
        let rebound = format!("GET / HTTP/1.1\r\nHost: attacker.example:{port}\r\n\r\n");
        assert_eq!(raw_status(url, rebound.as_bytes()), 403);
        // Half a request, held open: the others are still answered meanwhile.
        let mut slow = TcpStream::connect(addr).unwrap();
        slow.write_all(b"GET / HTTP/1.1\r\nHo").unwrap();
        let (code, page) = http(url, "GET", "/");
        assert_eq!(code, 200);
        assert!(page.contains("<canvas id=\"view\">"));
        drop(slow);
    });
}
