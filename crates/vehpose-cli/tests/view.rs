//! `vehpose view` end to end on the runs of `demo --quick`: the self-contained page, the
//! server, and the browser test (headless Chromium loads the viewer from the running
//! server, waits for the scene, and the screenshot shows the three colours and the
//! vehicles); then the errors.

#![cfg(feature = "viewer")]
mod common;
use common::{s, text, vehpose};
use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Command, Stdio};
use vehpose_viewer::{ViewerMeta, ViewerSet, browser};

/// Kills the server when the test ends, passing or not.
struct Child(std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn get(url: &str, path: &str) -> (u16, String) {
    let addr = url.trim_start_matches("http://").trim_end_matches('/');
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    write!(s, "GET {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n").unwrap();
    let mut reply = String::new();
    s.read_to_string(&mut reply).unwrap();
    let body = reply.split_once("\r\n\r\n").map_or("", |p| p.1).to_string();
    (reply[9..12].parse().unwrap(), body)
}

/// The viewer data inline in a page written by `view --out`.
fn inline_set(page: &std::path::Path) -> ViewerSet {
    let page = std::fs::read_to_string(page).unwrap();
    let start = page.find("type=\"application/json\">").unwrap() + 24;
    let end = start + page[start..].find("</script>").unwrap();
    serde_json::from_str(&page[start..end]).unwrap()
}

#[test]
fn view_writes_serves_and_draws_the_forecasts() {
    let tmp = tempfile::tempdir().unwrap();
    let demo = tmp.path().join("demo");
    let o = vehpose(&["demo", "--quick", "--out", s(&demo)]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        demo.join("viewer.html").is_file(),
        "the demo writes its viewer page"
    );
    let (full, tbi) = (demo.join("runs/full"), demo.join("runs/tbiformer"));

    // One self-contained file with the asked samples inline.
    let html = tmp.path().join("view.html");
    let o = vehpose(&[
        "view",
        "--run",
        s(&full),
        "--baseline",
        s(&tbi),
        "--sample",
        "2,0,1",
        "--out",
        s(&html),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let set = inline_set(&html);
    let indices: Vec<usize> = set.meta.samples.iter().map(|x| x.index).collect();
    assert_eq!(indices, vec![2, 0, 1]);
    assert_eq!(set.meta.models.len(), 2);
    assert_eq!(set.meta.models[1].name, "full (ours)");
    assert_eq!(set.samples[0].forecasts.len(), 2);
    assert_eq!(set.samples[0].truth[0].len(), set.meta.t_out);

    // The server: the first 5 samples by default of --first.
    let mut child = Child(
        Command::new(env!("CARGO_BIN_EXE_vehpose"))
            .args([
                "view",
                "--run",
                s(&full),
                "--baseline",
                s(&tbi),
                "--first",
                "5",
            ])
            .args(["--port", "0"])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap(),
    );
    let mut line = String::new();
    BufReader::new(child.0.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_string();
    let (code, index) = get(&url, "/api/index.json");
    assert_eq!(code, 200);
    let meta: ViewerMeta = serde_json::from_str(&index).unwrap();
    assert_eq!(meta.samples.len(), 5);
    assert_eq!(get(&url, "/api/sample/4.json").0, 200);
    assert_eq!(get(&url, "/api/sample/5.json").0, 404);

    // The browser test; the panel is hidden because its legend has the same colours.
    match browser::find_chromium() {
        None => eprintln!("skipped the browser test: no Chromium (Debian's `chromium`)"),
        Some(chromium) => {
            // The sample whose vehicle is nearest, so that the camera shows it whole.
            let gap = |k: usize| {
                let (_, body) = get(&url, &format!("/api/sample/{k}.json"));
                let x: vehpose_viewer::ViewerSample = serde_json::from_str(&body).unwrap();
                let root = x.observed[0][meta.t_in - 1][0];
                let v = x.vehicles[0][meta.t_in - 1];
                let c = [0, 1].map(|a| v.iter().map(|p| p[a]).sum::<f64>() / 8.0);
                (c[0] - root[0]).hypot(c[1] - root[1])
            };
            let k = (0..5).min_by(|&a, &b| gap(a).total_cmp(&gap(b))).unwrap();
            assert!(
                gap(k) < 9.0,
                "no sample of the quick demo has a vehicle within 9 m"
            );
            let png = tmp.path().join("served.png");
            let last = meta.t_in + meta.t_out - 1;
            let page = format!("{url}?sample={k}&frame={last}&play=0&panel=0");
            let cap = browser::screenshot(&chromium, &page, &png, (1000, 700), 5000).unwrap();
            assert!(cap.dom.contains(&format!("data-sample=\"{k}\"")));
            let colours = browser::LAYER_COLOURS.map(|(_, c)| c);
            let c = browser::census(&png, &colours, 12).unwrap();
            assert!(c.foreground > 7000, "nearly blank: {c:?}");
            for ((name, _), n) in browser::LAYER_COLOURS.iter().zip(&c.near) {
                assert!(*n > 40, "{name}: only {n} pixels: {c:?}");
            }
            // And the command's own screenshot, with the panel.
            let shot = tmp.path().join("shot.png");
            let o = vehpose(&[
                "view",
                "--run",
                s(&full),
                "--baseline",
                s(&tbi),
                "--screenshot",
                s(&shot),
                "--size",
                "800x600",
            ]);
            assert!(o.status.success(), "{}", text(&o));
            let c = browser::census(&shot, &colours, 12).unwrap();
            assert_eq!((c.width, c.height), (800, 600));
        }
    }
    drop(child);

    // Errors name what is wrong and write nothing.
    let bad = tmp.path().join("bad.html");
    for (args, needle) in [
        (vec!["--sample", "99999"], "99999"),
        (vec!["--frame", "999"], "--frame 999"),
        (vec!["--size", "10x", "--screenshot", s(&bad)], "--size"),
        (vec!["--most-different", "2"], "--baseline"),
        (vec!["--split", "nope"], "nope"),
    ] {
        // --out, so that a case that wrongly passes ends instead of serving.
        let mut all = vec!["view", "--run", s(&full), "--out", s(&bad)];
        all.extend(args);
        let o = vehpose(&all);
        assert!(
            !o.status.success() && text(&o).contains(needle),
            "{all:?}: {}",
            text(&o)
        );
    }
    assert!(!bad.exists());

    // A stream's output: replayed through the run, then viewed riskiest first, each sample
    // a forecast group of a frame with its history and true future from the scenes.
    let scenes = demo.join("scenes");
    let jsonl = tmp.path().join("stream.jsonl");
    let o = vehpose(&[
        "stream",
        "--run",
        s(&full),
        "--scenes",
        s(&scenes),
        "--out",
        s(&jsonl),
        "--risk-margin",
        "3",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let stream_html = tmp.path().join("stream.html");
    let o = vehpose(&[
        "view",
        "--run",
        s(&full),
        "--stream",
        s(&jsonl),
        "--scenes",
        s(&scenes),
        "--riskiest",
        "4",
        "--out",
        s(&stream_html),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let set = inline_set(&stream_html);
    assert_eq!(set.samples.len(), 4);
    assert_eq!(set.meta.split, "stream");
    assert!(
        set.meta.risk_color.is_some(),
        "the demo's street has vehicles"
    );
    let least = |k: usize| {
        set.samples[k]
            .risks
            .iter()
            .map(|r| r.distance_m)
            .fold(f64::INFINITY, f64::min)
    };
    assert!((1..4).all(|k| least(k - 1) <= least(k)), "riskiest first");
    assert!(set.samples[0].title.contains("closest"));
    let o = vehpose(&[
        "view",
        "--run",
        s(&full),
        "--stream",
        s(&jsonl),
        "--out",
        s(&bad),
    ]);
    assert!(
        !o.status.success() && text(&o).contains("--scenes"),
        "{}",
        text(&o)
    );
    assert!(!bad.exists());
}
