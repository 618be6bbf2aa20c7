//! `aifnav bench roofline` on the smallest sizes: every row is read against
//! the limits measured just before and just after it (the higher of each),
//! and the JSON it writes says which.

use std::process::Command;

#[test]
fn each_row_is_read_against_the_higher_limits_measured_around_it() {
    let out = std::env::temp_dir().join(format!("aifnav-roofline-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let run = Command::new(env!("CARGO_BIN_EXE_aifnav"))
        .args(["bench", "roofline", "--iters", "1", "--train-iters", "1"])
        .args(["--global-steps", "1", "--hypotheses", "2", "--frames", "4"])
        .args(["--limit-repeats", "1", "--out"])
        .arg(&out)
        .output()
        .expect("the aifnav binary runs");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("roofline.json")).unwrap()).unwrap();
    let rows = doc["rows"].as_array().unwrap();
    let samples = doc["limit_samples"].as_array().unwrap();
    assert_eq!(rows.len(), 7);
    // One measurement before the first row, one after each.
    assert_eq!(samples.len(), rows.len() + 1);
    let gflops = |i: usize| samples[i]["gemm_gflops"].as_f64().unwrap();
    let gbytes = |i: usize| {
        let b = &samples[i]["bandwidth"];
        b["read"]
            .as_f64()
            .unwrap()
            .max(b["triad"].as_f64().unwrap())
            / 1e9
    };
    for (i, row) in rows.iter().enumerate() {
        let name = row["name"].as_str().unwrap();
        assert!(gflops(i) > 0.0 && gbytes(i) > 0.0, "{name}");
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(1.0);
        assert!(
            close(
                row["limit_gflops"].as_f64().unwrap(),
                gflops(i).max(gflops(i + 1))
            ),
            "{name}: {row}"
        );
        assert!(
            close(
                row["limit_gbytes_per_s"].as_f64().unwrap(),
                gbytes(i).max(gbytes(i + 1))
            ),
            "{name}: {row}"
        );
        let bound = row["bound_ms"].as_f64().unwrap();
        let ms = row["ms"].as_f64().unwrap();
        assert!(bound > 0.0 && ms > 0.0, "{name}: {row}");
        assert!(
            close(row["fraction_of_bound"].as_f64().unwrap(), bound / ms),
            "{name}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}
