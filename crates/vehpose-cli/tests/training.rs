//! The training commands end to end through the binary: demo --quick writes its report;
//! train → eval → predict on the demo's samples; grid and ablate write their tables and
//! keep finished cells; bad input gives a clear error and no output.

mod common;
use common::{s, text, vehpose};

/// A tiny training configuration for the commands below.
const TINY: &str = "preset = \"tiny\"\n[train]\nlearning_rate = 1e-3\nbatch_size = 8\nepochs = 1\nmax_batches = 2\nmax_validation = 16\n";

#[test]
fn demo_quick_trains_evaluates_and_reports_then_train_eval_predict_grid_ablate() {
    let tmp = tempfile::tempdir().unwrap();
    let demo = tmp.path().join("demo");
    // With the shared real data: the real set, both networks scored there, and the
    // training scenes' motion-capture copies; without it, the report says so.
    let real = common::real();
    let mut args = vec!["demo", "--quick", "--out", s(&demo)];
    if let Some(dir) = &real {
        args.extend(["--real", s(dir)]);
    }
    let o = vehpose(&args);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    let report = std::fs::read_to_string(demo.join("report.md")).unwrap();
    assert!(
        report.contains("## Real tracks (never trained on)"),
        "{report}"
    );
    if real.is_some() {
        for f in [
            "real/real_set.json",
            "runs/full/eval-test-real.json",
            "runs/tbiformer/eval-test-real.json",
            "motion_histograms.png",
            "scenes-train/manifest.json",
        ] {
            assert!(demo.join(f).is_file(), "{f} missing\n{t}");
        }
        for needle in [
            "Real-track errors",
            "against constant velocity",
            "motion-capture bodies",
            "22_08.bvh",
        ] {
            assert!(
                report.contains(needle),
                "{needle} not in the report:\n{report}"
            );
        }
        // The report's real rows are `eval --samples` of the same runs on the real set.
        let ev: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(demo.join("runs/full/eval-test-real.json")).unwrap(),
        )
        .unwrap();
        let fde = ev["evaluation"]["model"]["horizons"]
            .as_array()
            .unwrap()
            .last()
            .unwrap()["fde"]
            .as_f64()
            .unwrap();
        assert!(
            report.contains(&format!("full {fde:.1} mm")),
            "{fde} not in\n{report}"
        );
        // A real set knows no vehicle effects: evaluated without the cause subsets.
        let subsets: Vec<&str> = ev["reliance"]["subsets"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x["subset"].as_str().unwrap())
            .collect();
        assert!(subsets.contains(&"all"), "{subsets:?}");
        assert!(
            !subsets.iter().any(|x| x.starts_with("vehicle-")),
            "{subsets:?}"
        );
    } else {
        assert!(report.contains("No real-data rows"), "{report}");
    }
    // The synthetic test samples know their vehicle effects: the cause subsets, their
    // shares and full's counterfactual accuracy against tbiformer's zero effect.
    let ev: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(demo.join("runs/full/eval-test.json")).unwrap(),
    )
    .unwrap();
    let caused = ev["reliance"]["subsets"]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["subset"] == "vehicle-free")
        .expect("a vehicle-free subset");
    let acc = &caused["effect"];
    assert!(acc["error_last_mm"].as_f64().unwrap().is_finite(), "{acc}");
    for needle in [
        "Where the vehicles cause the motion",
        "Counterfactual accuracy",
        "| vehicle-free |",
    ] {
        assert!(report.contains(needle), "{needle} not in\n{report}");
    }
    for f in [
        "report.md",
        "loss_curves.png",
        "figure5.png",
        "figure5_grid.png",
        "samples/figure3.png",
        "runs/tbiformer/eval-test.json",
        "runs/full/eval-test.json",
        "runs/full/loss.png",
        "runs/full/best/model.safetensors",
    ] {
        assert!(demo.join(f).is_file(), "{f} missing\n{t}");
    }
    let report = std::fs::read_to_string(demo.join("report.md")).unwrap();
    for needle in [
        "tbiformer",
        "full (ours)",
        "zero velocity",
        "constant velocity",
        "JPE at 1.0 s",
        "loss_curves.png",
        "Where vehicles matter",
        "| all |",
        "Vehicle reliance of full",
    ] {
        assert!(
            report.contains(needle),
            "{needle} not in the report:\n{report}"
        );
    }

    // Figure 5 of one sample and a grid; an index out of range is named.
    let (full, tbi) = (demo.join("runs/full"), demo.join("runs/tbiformer"));
    let png = tmp.path().join("f5.png");
    let o = vehpose(&[
        "viz",
        "--run",
        s(&full),
        "--baseline",
        s(&tbi),
        "--sample",
        "0",
        "--out",
        s(&png),
    ]);
    assert!(o.status.success() && png.is_file(), "{}", text(&o));
    let o = vehpose(&[
        "viz",
        "--run",
        s(&full),
        "--sample",
        "99999",
        "--out",
        s(&png),
    ]);
    assert!(
        !o.status.success() && text(&o).contains("99999"),
        "{}",
        text(&o)
    );

    // train → eval → predict on the demo's samples.
    let samples = demo.join("samples");
    let cfg = tmp.path().join("tiny.toml");
    std::fs::write(&cfg, TINY).unwrap();
    let run = tmp.path().join("run");
    // `train` of `full` on the demo's samples, N_p = 1, K = 1.
    let train_full = |config: &std::path::Path, out: &std::path::Path, more: &[&str]| {
        let mut args = vec![
            "train",
            "--samples",
            s(&samples),
            "--condition",
            "1,1",
            "--variant",
            "full",
            "--config",
            s(config),
            "--out",
            s(out),
        ];
        args.extend_from_slice(more);
        vehpose(&args)
    };
    let o = train_full(&cfg, &run, &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(run.join("loss.png").is_file() && run.join("metrics.jsonl").is_file());
    // Extending the run by one epoch resumes it.
    let o = vehpose(&["train", "--out", s(&run), "--resume", "--epochs", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("resuming after epoch 1"), "{}", text(&o));
    let lines = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 2);
    // A session that could train nothing and an evaluation batch of 0 are refused.
    let o = vehpose(&["train", "--out", s(&run), "--resume", "--stop-after", "0"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("at least 1 epoch"), "{}", text(&o));
    let o = vehpose(&["eval", "--run", s(&run), "--batch-size", "0"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("batch size must be at least 1"),
        "{}",
        text(&o)
    );
    // A run whose loss turns non-finite (learning rate 1e30): with --overwrite it leaves the
    // earlier run as it was (it left only the new run.toml); as a new run it leaves nothing,
    // so the same command can be run again (its folder blocked the retry).
    let nan_cfg = tmp.path().join("nan.toml");
    std::fs::write(&nan_cfg, TINY.replace("1e-3", "1e30")).unwrap();
    let before: Vec<(std::path::PathBuf, Vec<u8>)> =
        ["run.toml", "metrics.jsonl", "best/model.safetensors"]
            .iter()
            .map(|f| (run.join(f), std::fs::read(run.join(f)).unwrap()))
            .collect();
    let fresh = tmp.path().join("fresh");
    for (out, overwrite) in [(&run, true), (&fresh, false)] {
        let more: &[&str] = if overwrite { &["--overwrite"] } else { &[] };
        let o = train_full(&nan_cfg, out, more);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(1), "{t}");
        assert!(t.contains("the training loss became"), "{t}");
        let said = if overwrite {
            "is unchanged"
        } else {
            "was not kept"
        };
        assert!(t.contains(said), "{t}");
    }
    for (path, bytes) in &before {
        assert_eq!(
            &std::fs::read(path).unwrap(),
            bytes,
            "{} changed",
            path.display()
        );
    }
    assert!(!fresh.exists(), "a failed new run left its folder");
    let o = vehpose(&["eval", "--run", s(&run), "--split", "test"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(
        t.contains("constant velocity") && t.contains("JPE 1.0s"),
        "{t}"
    );
    // The vehicle reliance beside the metrics: every subset, every counterfactual.
    for needle in [
        "Vehicle reliance",
        "| all |",
        "vehicles swapped",
        "vehicles removed",
        "vehicles 42 m away",
        "forecasts move",
    ] {
        assert!(t.contains(needle), "{needle} not in\n{t}");
    }
    let ev: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("eval-test.json")).unwrap())
            .unwrap();
    assert_eq!(
        ev["evaluation"]["model"]["horizons"]
            .as_array()
            .unwrap()
            .len(),
        3
    );
    let subsets = ev["reliance"]["subsets"].as_array().unwrap();
    assert_eq!(subsets[0]["subset"], "all");
    assert_eq!(subsets[0]["counterfactuals"].as_array().unwrap().len(), 3);
    // `--overwrite` of a run beside which the user keeps a file: refused, run and file kept
    // (it deleted every folder holding a run.toml); without the file, the new run replaces
    // the old one, its evaluation included.
    std::fs::write(run.join("notes.txt"), "my notes").unwrap();
    let o = train_full(&cfg, &run, &["--overwrite"]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains("notes.txt") && t.contains("not replaced"), "{t}");
    assert!(run.join("notes.txt").is_file() && run.join("eval-test.json").is_file());
    std::fs::remove_file(run.join("notes.txt")).unwrap();
    let o = train_full(&cfg, &run, &["--overwrite"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        !run.join("eval-test.json").exists(),
        "the old run's evaluation stayed"
    );

    // compare: tbiformer against full over two seeds on the same test samples; run again,
    // the finished runs are kept.
    let cmp = tmp.path().join("compare");
    let tiny_arm = format!("{}", cfg.display());
    let args = [
        "compare",
        "--samples",
        s(&samples),
        "--condition",
        "1,1",
        "--arm",
        &format!("base=tbiformer:{tiny_arm}"),
        "--arm",
        &format!("ours=full:{tiny_arm}"),
        "--seeds",
        "1,2",
        "--out",
        s(&cmp),
    ];
    let o = vehpose(&args);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    for f in [
        "compare.md",
        "compare.json",
        "runs/base/seed-1/records-test.json",
        "runs/ours/seed-2/best/model.safetensors",
    ] {
        assert!(cmp.join(f).is_file(), "{f} missing\n{t}");
    }
    let md = std::fs::read_to_string(cmp.join("compare.md")).unwrap();
    for needle in [
        "± ",
        "Paired differences",
        "95 % CI",
        "| ours | base | all |",
    ] {
        assert!(md.contains(needle), "{needle} not in\n{md}");
    }
    let o = vehpose(&args);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(cmp.join("compare.md")).unwrap(), md);
    // Real-data rows on the kept runs: any sample folder stands for the real set here. Each
    // arm's row is the seeds' mean of `eval --samples` on the same samples.
    let mut with_real = args.to_vec();
    with_real.extend(["--real-samples", s(&samples)]);
    let o = vehpose(&with_real);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("kept"), "{t}");
    let md = std::fs::read_to_string(cmp.join("compare.md")).unwrap();
    assert!(md.contains("# Real-data rows"), "{md}");
    assert!(md.contains("| constant velocity | all |"), "{md}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cmp.join("compare.json")).unwrap()).unwrap();
    let real_jpe = report["real"]["arms"][0]["subsets"][0]["jpe"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()["mean"]
        .as_f64()
        .unwrap();
    let mut eval_jpe = 0.0;
    for seed in ["seed-1", "seed-2"] {
        let run = cmp.join("runs/base").join(seed);
        let records: Vec<_> = std::fs::read_dir(&run)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().starts_with("records-real-"))
            .collect();
        assert_eq!(records.len(), 1, "{}", run.display());
        let o = vehpose(&[
            "eval",
            "--run",
            s(&run),
            "--samples",
            s(&samples),
            "--tag",
            "real",
            "--no-reliance",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        let ev: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(run.join("eval-test-real.json")).unwrap(),
        )
        .unwrap();
        let h = ev["evaluation"]["model"]["horizons"].as_array().unwrap();
        eval_jpe += h.last().unwrap()["jpe"].as_f64().unwrap() / 2.0;
    }
    assert!(
        (real_jpe - eval_jpe).abs() < 1e-6 * eval_jpe.max(1.0),
        "compare's real row {real_jpe} against eval's {eval_jpe}"
    );
    let o = vehpose(&["eval", "--run", s(&run), "--tag", "x"]);
    assert!(!o.status.success(), "--tag without --samples: {}", text(&o));
    // Kept runs must be what the arms ask for: another schedule is refused, naming the run.
    let mut longer = args.to_vec();
    longer.extend(["--epochs", "5"]);
    let o = vehpose(&longer);
    assert!(
        !o.status.success()
            && text(&o).contains("another configuration")
            && text(&o).contains("seed-1"),
        "{}",
        text(&o)
    );
    let o = vehpose(&[
        "compare",
        "--samples",
        s(&samples),
        "--arm",
        "x=nothing",
        "--out",
        s(&cmp),
    ]);
    assert!(
        !o.status.success() && text(&o).contains("unknown variant"),
        "{}",
        text(&o)
    );

    // predict: one window of 20 observed frames, one pedestrian walking, one parked car.
    let pose = |x: f64| -> Vec<[f64; 3]> {
        (0..15)
            .map(|j| [x + 100.0, 50.0 + 0.01 * j as f64, 0.9 + 0.05 * j as f64])
            .collect()
    };
    let ped: Vec<Vec<[f64; 3]>> = (0..20).map(|t| pose(0.14 * t as f64)).collect();
    let car: Vec<Vec<[f64; 3]>> = (0..20)
        .map(|_| {
            (0..8)
                .map(|c| [105.0 + (c % 2) as f64, 53.0 + (c / 4) as f64, 0.8])
                .collect()
        })
        .collect();
    let input = serde_json::json!({"windows": [{"pedestrians": [ped], "vehicles": [car]}]});
    let inp = tmp.path().join("in.json");
    std::fs::write(&inp, input.to_string()).unwrap();
    let out = tmp.path().join("pred.json");
    let o = vehpose(&[
        "predict",
        "--run",
        s(&run),
        "--input",
        s(&inp),
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let pred: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let f = &pred["forecasts"][0][0];
    assert_eq!(f.as_array().unwrap().len(), 10, "10 forecast frames");
    let x = f[0][0][0].as_f64().unwrap();
    assert!(
        (x - 102.7).abs() < 5.0,
        "forecast near the pedestrian, in world coordinates: {x}"
    );

    // predict from the native scene format: every N_p = 1, K = 1 group at the scenes' ends.
    let o = vehpose(&[
        "predict",
        "--run",
        s(&run),
        "--input",
        s(&demo.join("scenes")),
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let pred: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let n = pred["forecasts"].as_array().unwrap().len();
    assert!(n > 0, "windows found in the scenes");
    assert_eq!(pred["sources"].as_array().unwrap().len(), n);
    assert_eq!(pred["sources"][0]["vehicles"].as_array().unwrap().len(), 1);

    // A window of the wrong length is refused with the file and window named, no output.
    let short = serde_json::json!([{"pedestrians": [ped[..5].to_vec()]}]);
    std::fs::write(&inp, short.to_string()).unwrap();
    let bad_out = tmp.path().join("bad.json");
    let o = vehpose(&[
        "predict",
        "--run",
        s(&run),
        "--input",
        s(&inp),
        "--out",
        s(&bad_out),
    ]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("in.json") && text(&o).contains("window 0"),
        "{}",
        text(&o)
    );
    assert!(!bad_out.exists());
    // A window of another shape than the run's condition, and one far beyond any street:
    // refused, no output (they were forecast without a word, and gave `null` forecasts).
    let far: Vec<Vec<[f64; 3]>> = ped
        .iter()
        .map(|f| f.iter().map(|j| [j[0] * 1e200, j[1], j[2]]).collect())
        .collect();
    for (window, needle) in [
        (
            serde_json::json!({"pedestrians": [ped, ped], "vehicles": [car]}),
            "was trained on N_p = 1, K = 1",
        ),
        (
            serde_json::json!({"pedestrians": [far], "vehicles": [car]}),
            "not a street's",
        ),
        (
            serde_json::json!({"pedestrians": [ped], "vehicles": [car.iter().map(|f| f.iter().map(|c| [c[0] + 5e4, c[1], c[2]]).collect::<Vec<_>>()).collect::<Vec<_>>()]}),
            "spans at most",
        ),
    ] {
        std::fs::write(&inp, serde_json::json!([window]).to_string()).unwrap();
        let o = vehpose(&[
            "predict",
            "--run",
            s(&run),
            "--input",
            s(&inp),
            "--out",
            s(&bad_out),
        ]);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(1), "{t}");
        assert!(
            t.contains("window 0") && t.contains(needle),
            "{needle}: {t}"
        );
        assert!(!bad_out.exists());
    }

    // grid over one cell, then again: the finished cells are kept.
    let grid = tmp.path().join("grid");
    let args = [
        "grid",
        "--samples",
        s(&samples),
        "--out",
        s(&grid),
        "--config",
        s(&cfg),
        "--np",
        "1",
        "--k",
        "1",
    ];
    let o = vehpose(&args);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    let table = std::fs::read_to_string(grid.join("table2.md")).unwrap();
    assert!(
        table.contains("1P TBIFormer 1.0s") && table.contains("MPJPE") && table.contains("**"),
        "{table}"
    );
    assert!(table.contains("Relative change"), "{table}");
    let o = vehpose(&args);
    assert!(text(&o).contains("finished earlier, kept"), "{}", text(&o));
    // Real-data rows on the kept cells (the same samples stand for the real set here): the
    // same table, from `eval --samples` of each cell's runs.
    let mut with_real = args.to_vec();
    with_real.extend(["--real-samples", s(&samples)]);
    let o = vehpose(&with_real);
    assert!(o.status.success(), "{}", text(&o));
    let real = std::fs::read_to_string(grid.join("table2-real.md")).unwrap();
    assert!(
        real.contains("Real-data rows") && real.contains("1P TBIFormer 1.0s"),
        "{real}"
    );
    let cells: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(grid.join("table2-real.json")).unwrap())
            .unwrap();
    let ev: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(grid.join("np1_k1/full/eval-test-real.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(cells[0]["ours"], ev["evaluation"]["model"]);
    // A kept cell made with another configuration is refused, not reported as the new one.
    let mut longer = args.to_vec();
    longer.extend(["--epochs", "2"]);
    let o = vehpose(&longer);
    assert!(
        !o.status.success() && text(&o).contains("another configuration"),
        "{}",
        text(&o)
    );

    // ablate with two groupings.
    let abl = tmp.path().join("ablate");
    let o = vehpose(&[
        "ablate",
        "--samples",
        s(&samples),
        "--condition",
        "1,1",
        "--out",
        s(&abl),
        "--config",
        s(&cfg),
        "--groups",
        "1,12",
    ]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    let table = std::fs::read_to_string(abl.join("table3.md")).unwrap();
    for row in [
        "TBIFormer",
        "+ vehicle center",
        "w/o TRPE",
        "1 group",
        "12 groups",
        "0.2s, 0.4s, 0.6s, 0.8s, 1.0s",
    ] {
        assert!(table.contains(row), "{row} not in\n{table}");
    }
}

#[test]
fn training_errors_name_what_is_wrong() {
    let tmp = tempfile::tempdir().unwrap();
    // Resuming a run that does not exist.
    let run = tmp.path().join("nothing");
    let o = vehpose(&["train", "--out", s(&run), "--resume"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("no run to resume"), "{}", text(&o));
    // Samples that are not there.
    let o = vehpose(&[
        "train",
        "--samples",
        s(&tmp.path().join("no-samples")),
        "--condition",
        "1,1",
        "--out",
        s(&run),
    ]);
    assert!(!o.status.success());
    assert!(text(&o).contains("no-samples"), "{}", text(&o));
    assert!(!run.exists(), "no run folder for a failed start");
    // A bad condition and a bad variant.
    let o = vehpose(&[
        "train",
        "--samples",
        "x",
        "--condition",
        "1;1",
        "--out",
        s(&run),
    ]);
    assert!(text(&o).contains("N_p,K"), "{}", text(&o));
    let o = vehpose(&[
        "train",
        "--samples",
        "x",
        "--condition",
        "1,1",
        "--variant",
        "big",
        "--out",
        s(&run),
    ]);
    let t = text(&o);
    assert!(
        t.contains("invalid value 'big'") && t.contains("no-trpe"),
        "{t}"
    );
    // Evaluating a folder that is not a run.
    let o = vehpose(&["eval", "--run", s(tmp.path())]);
    assert!(!o.status.success());
    assert!(text(&o).contains("run.toml"), "{}", text(&o));
}
