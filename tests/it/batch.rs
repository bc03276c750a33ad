//! Integration tests: `odoins batch` over a manifest of recorded and simulated drives.

use std::path::Path;

use crate::support::{odoins as cli, scratch};

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// Ten drives, one with a corrupt IMU file: nine reports, one error line that
/// names the file, exit code 1; the good recorded drive's report is `align`'s.
#[test]
fn ten_drives_with_one_corrupt_file_give_nine_reports_and_one_error() {
    let dir = scratch("batch", "ten");
    let rec = dir.join("rec");
    let (code, _, err) = cli(&["simulate", "--seed", "4", "--out", s(&rec), "--quiet"]);
    assert_eq!(code, 0, "{err}");
    let bad = dir.join("bad");
    std::fs::create_dir_all(&bad).expect("scratch");
    let imu = std::fs::read_to_string(rec.join("imu.csv")).expect("imu");
    let mut lines: Vec<String> = imu.lines().map(str::to_owned).collect();
    let mut fields: Vec<String> = lines[500].split(',').map(str::to_owned).collect();
    fields[2] = "oops".to_owned();
    lines[500] = fields.join(",");
    std::fs::write(bad.join("imu.csv"), lines.join("\n") + "\n").expect("write");
    std::fs::copy(rec.join("odo.csv"), bad.join("odo.csv")).expect("copy");
    let mut manifest = String::from(
        "[[drive]]\nname = \"rec\"\nimu = \"rec/imu.csv\"\nodo = \"rec/odo.csv\"\nsensors = \"rec/sensors.toml\"\n\n\
         [[drive]]\nname = \"bad\"\nimu = \"bad/imu.csv\"\nodo = \"bad/odo.csv\"\n\n",
    );
    for seed in 1..=8 {
        manifest +=
            &format!("[[drive]]\nname = \"sim-{seed}\"\nscenario = \"default\"\nseed = {seed}\n\n");
    }
    let mpath = dir.join("manifest.toml");
    std::fs::write(&mpath, manifest).expect("manifest");
    let out = dir.join("out");
    let (code, stdout, err) = cli(&[
        "batch",
        s(&mpath),
        "--jobs",
        "2",
        "--out",
        s(&out),
        "--quiet",
    ]);
    assert_eq!(code, 1, "some drive failed: exit 1\n{stdout}{err}");
    let reports: Vec<_> = std::fs::read_dir(&out)
        .expect("out dir")
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
        .collect();
    assert_eq!(reports.len(), 9);
    assert!(!out.join("bad.json").exists());
    let summary = std::fs::read_to_string(out.join("summary.csv")).expect("summary");
    let rows: Vec<&str> = summary.lines().collect();
    assert_eq!(rows.len(), 11, "{summary}");
    let header_fields = rows[0].split(',').count();
    let errors: Vec<&&str> = rows.iter().filter(|r| r.contains(",error,")).collect();
    assert_eq!(errors.len(), 1, "{summary}");
    assert!(errors[0].starts_with("bad,"), "{summary}");
    assert!(
        errors[0].contains("imu.csv"),
        "the error names the file: {}",
        errors[0]
    );
    for r in &rows[1..] {
        if !r.contains(",error,") {
            assert_eq!(r.split(',').count(), header_fields, "{r}");
            let k: f64 = r
                .split(',')
                .nth(2)
                .expect("k")
                .parse()
                .expect("k is a number");
            assert!((k - 1.002).abs() < 1e-3, "{r}");
        }
    }
    // The recorded drive's report is what `align` gives for the same files.
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("rec.json")).expect("rec report"))
            .expect("json");
    let alone = dir.join("alone.json");
    let (code, _, err) = cli(&[
        "align",
        "--imu",
        s(&rec.join("imu.csv")),
        "--odo",
        s(&rec.join("odo.csv")),
        "--sensors",
        s(&rec.join("sensors.toml")),
        "--report",
        s(&alone),
        "--quiet",
        "--allow-degraded",
    ]);
    assert_eq!(code, 0, "{err}");
    let a: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&alone).expect("report")).expect("json");
    assert_eq!(j["estimates"], a["estimates"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unusable_manifest_is_refused_with_exit_2() {
    let dir = scratch("batch", "bad");
    let m = dir.join("m.toml");
    for text in [
        "[[drive]]\nname = \"a\"\nscenario = \"default\"\n[[drive]]\nname = \"a\"\nscenario = \"default\"\n",
        "[[drive]]\nname = \"a/b\"\nscenario = \"default\"\n",
        "[[drive]]\nname = \"a\"\nimu = \"x.csv\"\n",
        "[[drive]]\nname = \"a\"\nscenario = \"default\"\ncolour = \"red\"\n",
        "",
    ] {
        std::fs::write(&m, text).expect("write");
        let (code, _, err) = cli(&["batch", s(&m), "--out", s(&dir.join("o")), "--quiet"]);
        assert_eq!(code, 2, "{text}: {err}");
        assert!(err.contains("m.toml"), "{err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
