//! The command line: bad input is a clear error that writes nothing; `config` round-trips;
//! `episode --trace --dump-frames` writes the documented files.

use std::path::Path;
use std::process::{Command, Output, Stdio};

#[path = "common/cli.rs"]
mod cli_run;
use cli_run::{arg, fails_with, one_cell, stderr, ulag};

/// Run an episode that must fail; check the message and that no output file appeared.
fn rejects(extra: &[&str], needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let trace = dir.path().join("trace.csv");
    let frames = dir.path().join("frames");
    let mut args = vec![
        "episode",
        "--trace",
        trace.to_str().unwrap(),
        "--dump-frames",
        frames.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = ulag(&args);
    let err = stderr(&o);
    assert!(!o.status.success(), "{extra:?} should fail");
    for n in needles {
        assert!(err.contains(n), "{extra:?}: stderr lacks {n:?}: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        !trace.exists() && !frames.exists(),
        "{extra:?} wrote output"
    );
}

#[test]
fn bad_input_is_a_clear_error_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[servo\nmax_step_m = 0.003\n").unwrap();
    rejects(
        &["--config", bad.to_str().unwrap()],
        &["bad.toml", "malformed TOML"],
    );
    let unknown = dir.path().join("unknown.toml");
    std::fs::write(&unknown, "[servo]\nmax_stp_m = 0.003\n").unwrap();
    rejects(
        &["--config", unknown.to_str().unwrap()],
        &["servo.max_stp_m", "servo.max_step_m"],
    );
    let range = dir.path().join("range.toml");
    std::fs::write(&range, "[servo]\nmax_step_m = 9\n").unwrap();
    rejects(
        &["--config", range.to_str().unwrap()],
        &[&format!(
            "{}: `servo.max_step_m` = 9 is out of range",
            range.display()
        )],
    );
    rejects(
        &["--set", "camera.fov=60"],
        &["camera.fov", "camera.fov_y_deg"],
    );
    rejects(
        &["--set", "servo.max_step_m=-0.003"],
        &["servo.max_step_m", "0.0001 ..= 0.05"],
    );
    rejects(&["--lag-ms", "-100"], &["lag", "non-negative"]);
    rejects(&["--shift-cm", "20"], &["shift", "reachable workspace"]);
    rejects(&["--mode", "magic"], &["unknown mode `magic`"]);
    rejects(
        &["--set", "sensor.frame_dropout_prob=1.5"],
        &["sensor.frame_dropout_prob", "probability"],
    );
}

#[test]
fn bench_sizes_take_spaces_around_their_items() {
    let o = ulag(&[
        "bench",
        "kernels",
        "--backend",
        "cpu",
        "--sizes",
        " 8, 16",
        "--reps",
        "1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout).into_owned();
    assert_eq!(
        table
            .lines()
            .filter(|l| l.trim_end().ends_with("cpu"))
            .count(),
        2,
        "{table}"
    );
    let o = ulag(&["bench", "kernels", "--sizes", "8, x"]);
    fails_with(&o, &["--sizes", "`x` is not a number"]);
}

#[test]
fn bench_refuses_zero_threads() {
    let o = ulag(&["bench", "--threads", "0"]);
    let e = stderr(&o);
    assert!(!o.status.success(), "{e}");
    assert!(e.contains("--threads 0") && e.contains("1 ..= 1024"), "{e}");
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn config_prints_the_full_default_toml() {
    let o = ulag(&["config"]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    let parsed = ulag::Config::from_toml_str(&text, Path::new("stdout")).unwrap();
    assert_eq!(parsed, ulag::Config::default());
    for section in [
        "[servo]",
        "[guard]",
        "[camera]",
        "[sensor]",
        "[contact]",
        "[two_stage]",
        "[offsets]",
    ] {
        assert!(text.contains(section), "{section} missing");
    }
    let o = ulag(&[
        "config",
        "--profile",
        "clean",
        "--set",
        "servo.max_step_m=0.004",
    ]);
    let c = ulag::Config::from_toml_str(&String::from_utf8(o.stdout).unwrap(), Path::new("stdout"))
        .unwrap();
    assert_eq!(c.servo.max_step_m, 0.004);
    assert_eq!(c.sensor, ulag::config::SensorConfig::clean());
}

fn npy_shape(path: &Path) -> (usize, usize, usize) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..8], b"\x93NUMPY\x01\x00");
    let hl = u16::from_le_bytes([b[8], b[9]]) as usize;
    let header = std::str::from_utf8(&b[10..10 + hl]).unwrap();
    assert!(header.contains("'descr': '<f4'") && header.contains("'fortran_order': False"));
    let shape = header
        .split("'shape': (")
        .nth(1)
        .unwrap()
        .split(')')
        .next()
        .unwrap();
    let dims: Vec<usize> = shape
        .split(',')
        .map(|s| s.trim().parse().unwrap())
        .collect();
    (dims[0], dims[1], (b.len() - 10 - hl) / 4)
}

#[test]
fn episode_writes_trace_and_frames() {
    let dir = tempfile::tempdir().unwrap();
    let trace = dir.path().join("t.csv");
    let frames = dir.path().join("frames");
    let o = ulag(&[
        "episode",
        "--mode",
        "nearest",
        "--shift-cm",
        "6",
        "--lag-ms",
        "200",
        "--seed",
        "3",
        "--trace",
        trace.to_str().unwrap(),
        "--dump-frames",
        frames.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8(o.stdout).unwrap();
    for k in [
        "success",
        "outcome",
        "retarget latency",
        "EE travel",
        "final cube error",
    ] {
        assert!(out.contains(k), "summary lacks {k}: {out}");
    }
    let mut rdr = csv::Reader::from_path(&trace).unwrap();
    let h = rdr.headers().unwrap().clone();
    for col in ulag::io::trace::TRACE_HEADER {
        assert!(h.iter().any(|c| c == col), "trace lacks {col}");
    }
    let rows: Vec<_> = rdr.records().map(|r| r.unwrap()).collect();
    assert!(rows.len() > 50);
    assert!(
        rows.iter().any(|r| &r[1] == "lag"),
        "the lag phase is traced"
    );
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(frames.join("frame_0.json")).unwrap())
            .unwrap();
    for k in [
        "width",
        "height",
        "fx",
        "fy",
        "cx",
        "cy",
        "world_from_camera",
        "cube",
        "q",
        "gripper_width_m",
        "proxy",
        "quality",
    ] {
        assert!(meta.get(k).is_some(), "frame json lacks {k}");
    }
    assert_eq!(meta["width"], 640);
    assert_eq!(meta["cube"]["edge"], 0.04);
    assert_eq!(meta["world_from_camera"].as_array().unwrap().len(), 4);
    let (h, w, n) = npy_shape(&frames.join("frame_0_depth.npy"));
    assert_eq!((h, w, n), (480, 640, 480 * 640));
    for suffix in ["_depth.png", "_seg.png", "_cloud.ply"] {
        assert!(frames.join(format!("frame_0{suffix}")).exists());
    }
    let ply = std::fs::read_to_string(frames.join("frame_0_cloud.ply")).unwrap();
    let count: usize = ply
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(count, meta["cloud_points"].as_u64().unwrap() as usize);
    assert!(count > 300);
    let rt: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(frames.join("retarget.json")).unwrap())
            .unwrap();
    assert_eq!(rt["mode"], "nearest");
    assert!(rt["fresh_cloud"].as_str().unwrap().ends_with("_cloud.ply"));
}

#[test]
fn dumped_depth_and_intrinsics_reproduce_the_cloud() {
    // The documented conventions, checked from the files alone: pixel (r, c) is the ray
    // through u = c, v = r; world = world_from_camera · (d·(u−cx)/fx, d·(v−cy)/fy, d).
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("f");
    let o = ulag(&[
        "episode",
        "--mode",
        "none",
        "--shift-cm",
        "0",
        "--lag-ms",
        "0",
        "--profile",
        "clean",
        "--dump-frames",
        frames.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(frames.join("frame_0.json")).unwrap())
            .unwrap();
    let f = |k: &str| meta[k].as_f64().unwrap();
    let (fx, fy, cx, cy) = (f("fx"), f("fy"), f("cx"), f("cy"));
    let t: Vec<Vec<f64>> = meta["world_from_camera"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        })
        .collect();
    let b = std::fs::read(frames.join("frame_0_depth.npy")).unwrap();
    let hl = u16::from_le_bytes([b[8], b[9]]) as usize;
    let depth: Vec<f32> = b[10 + hl..]
        .chunks(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let dec = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(frames.join("frame_0_seg.png")).unwrap(),
    ));
    let mut reader = dec.read_info().unwrap();
    let mut seg = vec![0u8; reader.output_buffer_size().unwrap()];
    reader.next_frame(&mut seg).unwrap();
    let w = 640usize;
    let ply = std::fs::read_to_string(frames.join("frame_0_cloud.ply")).unwrap();
    let pts: Vec<[f64; 3]> = ply
        .lines()
        .skip_while(|l| *l != "end_header")
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    let mut k = 0;
    for (i, (&d, &l)) in depth.iter().zip(&seg).enumerate() {
        if l != 2 || d <= 0.0 {
            continue;
        }
        let (r, c) = ((i / w) as f64, (i % w) as f64);
        let pc = [d as f64 * (c - cx) / fx, d as f64 * (r - cy) / fy, d as f64];
        for a in 0..3 {
            let world = t[a][0] * pc[0] + t[a][1] * pc[1] + t[a][2] * pc[2] + t[a][3];
            assert!(
                (world - pts[k][a]).abs() < 1e-5,
                "point {k} axis {a}: {world} vs {}",
                pts[k][a]
            );
        }
        k += 1;
    }
    assert_eq!(
        k,
        pts.len(),
        "every cube pixel with depth is a cloud point, in row-major order"
    );
    assert!(k > 300);
}

/// A degenerate pair of clouds (points on one line, whose rotation about that line ICP cannot
/// fix): `ulag icp` and `ulag bench icp` both report the fallback, the same one.
#[test]
fn bench_icp_reports_the_fallback_of_a_degenerate_registration() {
    let dir = tempfile::tempdir().unwrap();
    let line =
        |dy: f32| -> Vec<[f32; 3]> { (0..50).map(|i| [0.001 * i as f32, dy, 0.0]).collect() };
    let (src, tgt) = (dir.path().join("a.ply"), dir.path().join("b.ply"));
    ulag::io::dumps::write_ply(&src, &line(0.0)).unwrap();
    ulag::io::dumps::write_ply(&tgt, &line(0.001)).unwrap();
    let (s, t) = (src.to_str().unwrap(), tgt.to_str().unwrap());
    let icp = ulag(&["icp", s, t]);
    let bench = ulag(&["bench", "icp", s, t, "--reps", "2", "--threads", "1"]);
    assert!(
        icp.status.success() && bench.status.success(),
        "{}{}",
        stderr(&icp),
        stderr(&bench)
    );
    let v: serde_json::Value = serde_json::from_slice(&icp.stdout).unwrap();
    let b: serde_json::Value = serde_json::from_slice(&bench.stdout).unwrap();
    assert_eq!(
        v["fallback"], "degenerate (collinear) correspondences",
        "{v}"
    );
    for k in ["fallback", "converged", "fitness", "iterations"] {
        assert_eq!(b[k], v[k], "bench icp {k}: {b}");
    }
}

#[test]
fn icp_command_registers_ply_files_and_rejects_bad_ones() {
    let dir = tempfile::tempdir().unwrap();
    // A small box-corner cloud and the same shifted by 1 cm in x, one ASCII, one binary.
    let pts: Vec<[f32; 3]> = (0..400)
        .map(|i| {
            let (u, v) = ((i % 20) as f32 * 0.002, (i / 20) as f32 * 0.002);
            match i % 3 {
                0 => [u, v, 0.04],
                1 => [0.04, u, v],
                _ => [u, 0.04, v],
            }
        })
        .collect();
    let src = dir.path().join("src.ply");
    ulag::io::dumps::write_ply(&src, &pts).unwrap();
    let tgt = dir.path().join("tgt.ply");
    let mut bin = format!("ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nend_header\n", pts.len()).into_bytes();
    for p in &pts {
        for (k, v) in p.iter().enumerate() {
            bin.extend_from_slice(&(v + if k == 0 { 0.01 } else { 0.0 }).to_le_bytes());
        }
        bin.push(200);
    }
    std::fs::write(&tgt, bin).unwrap();
    let o = ulag(&[
        "icp",
        src.to_str().unwrap(),
        tgt.to_str().unwrap(),
        "--max-dist",
        "0.03",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in [
        "transform",
        "fitness",
        "inlier_rmse",
        "iterations",
        "converged",
    ] {
        assert!(v.get(k).is_some(), "lacks {k}");
    }
    let tx = v["transform"][0][3].as_f64().unwrap();
    assert!((tx - 0.01).abs() < 1e-3, "recovered x shift {tx}");
    assert!(v["fitness"].as_f64().unwrap() > 0.95);

    // `ulag bench icp` times the same registration and reports the same result.
    let (s, t) = (src.to_str().unwrap(), tgt.to_str().unwrap());
    let o = ulag(&["bench", "icp", s, t, "--reps", "3", "--threads", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let b: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in [
        "fitness",
        "inlier_rmse",
        "iterations",
        "converged",
        "fallback",
    ] {
        assert_eq!(b[k], v[k], "bench icp {k}");
    }
    assert_eq!(b["reps"], 3);
    assert_eq!(b["points"], serde_json::json!([400, 400]));
    let (min_ms, median_ms) = (
        b["min_ms"].as_f64().unwrap(),
        b["median_ms"].as_f64().unwrap(),
    );
    assert!(
        min_ms > 0.0 && median_ms.is_finite(),
        "times {min_ms}, {median_ms}"
    );
    assert!(min_ms <= median_ms);
    for bad in [
        vec!["bench", "icp", s],
        vec!["bench", "grid", s, t],
        vec!["bench", "icp", s, t, "--max-iter", "0"],
        vec!["bench", "icp", s, t, "--max-dist", "-1"],
    ] {
        let o = ulag(&bad);
        assert!(!o.status.success(), "{bad:?} should fail");
        assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    }

    let missing = dir.path().join("nope.ply");
    let o = ulag(&["icp", missing.to_str().unwrap(), tgt.to_str().unwrap()]);
    assert!(
        !o.status.success() && stderr(&o).contains("nope.ply"),
        "{}",
        stderr(&o)
    );
    let broken = dir.path().join("broken.ply");
    std::fs::write(&broken, "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nend_header\n0 0\n1 1\n2 2\n").unwrap();
    let o = ulag(&["icp", broken.to_str().unwrap(), tgt.to_str().unwrap()]);
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("broken.ply") && e.contains("no `z` property"),
        "{e}"
    );
    let short = dir.path().join("short.ply");
    std::fs::write(&short, "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n").unwrap();
    let o = ulag(&["icp", short.to_str().unwrap(), tgt.to_str().unwrap()]);
    assert!(
        !o.status.success() && stderr(&o).contains("expected 5 vertices"),
        "{}",
        stderr(&o)
    );
    assert!(!stderr(&o).contains("panicked"));
}

/// Run ulag with the window-system environment of a headless machine: no XDG_RUNTIME_DIR and
/// nothing that would turn Mesa's device-select layer off or ask it for a device (the probe
/// itself must keep it quiet).
fn ulag_headless(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ulag"))
        .args(args)
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("NODEVICE_SELECT")
        .env_remove("MESA_VK_DEVICE_SELECT")
        .env_remove("DRI_PRIME")
        .output()
        .expect("run ulag")
}

#[test]
fn probing_wgpu_prints_no_window_system_errors() {
    let o = ulag_headless(&["adapters"]);
    let err = stderr(&o);
    assert!(o.status.success(), "ulag adapters failed: {err}");
    assert!(!err.contains("XDG_RUNTIME_DIR"), "ulag adapters: {err}");
    let listed = String::from_utf8_lossy(&o.stdout).into_owned();
    if listed.contains("no wgpu adapter found") {
        eprintln!("no wgpu adapter: the GPU grid run is skipped");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = ulag_headless(&[
        "grid",
        "--out",
        out.to_str().unwrap(),
        "--backend",
        "gpu",
        "--modes",
        "uar-pf",
        "--shifts-cm",
        "4",
        "--lags-ms",
        "200",
        "--seeds",
        "1",
        "--quiet",
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "1-episode GPU grid failed: {err}");
    assert!(
        !err.contains("XDG_RUNTIME_DIR"),
        "grid --backend gpu: {err}"
    );
    let rows = std::fs::read_to_string(out.join("episodes.csv")).unwrap();
    assert_eq!(rows.lines().count(), 2, "{rows}");
}

#[test]
fn a_missing_adapter_is_still_reported() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = Command::new(env!("CARGO_BIN_EXE_ulag"))
        .args(["grid", "--out", out.to_str().unwrap(), "--backend", "gpu"])
        .args(one_cell("1"))
        .env("WGPU_ADAPTER_NAME", "no adapter has this name")
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .expect("run ulag");
    let err = stderr(&o);
    assert!(!o.status.success(), "an unknown adapter name ran: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains("WGPU_ADAPTER_NAME=\"no adapter has this name\" matches no adapter"),
        "{err}"
    );
    assert!(!out.exists(), "wrote {}", out.display());
}

/// `ulag args` with `WGPU_BACKEND=value`.
fn ulag_with_backends(value: &str, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ulag"))
        .args(args)
        .env("WGPU_BACKEND", value)
        .output()
        .expect("run ulag")
}

#[cfg(feature = "gpu")]
#[test]
fn a_wgpu_backend_that_names_no_backend_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    for backend in ["auto", "gpu"] {
        let mut args = vec!["grid", "--out", arg(&out), "--backend", backend];
        args.extend(one_cell("1"));
        let o = ulag_with_backends("bogus", &args);
        fails_with(
            &o,
            &[
                "WGPU_BACKEND=\"bogus\"",
                "[\"bogus\"] is no wgpu backend",
                "vulkan",
            ],
        );
        assert!(!out.exists(), "--backend {backend} wrote {}", out.display());
    }
    fails_with(
        &ulag_with_backends("vulkan,bogus", &["adapters"]),
        &["[\"bogus\"]"],
    );
    fails_with(
        &ulag_with_backends(" , ", &["adapters"]),
        &["names no backend"],
    );
    // wgpu's own spellings, any case, spaced: listed as before (whatever the machine has).
    let o = ulag_with_backends("Vulkan, gl", &["adapters"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The CPU backend does not read it.
    let mut args = vec!["grid", "--out", arg(&out), "--backend", "cpu"];
    args.extend(one_cell("1"));
    assert!(ulag_with_backends("bogus", &args).status.success());
}

/// `--quiet` (any command): nothing on stderr when the command succeeds — no `auto:` adapter
/// note, no backend line, no note of what was written — and the error when it fails.
#[test]
fn quiet_prints_nothing_on_stderr_when_the_command_succeeds() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let shard = |k: &str| dir.path().join(format!("shard{k}"));
    let r = run.to_str().unwrap();
    let (s0, s1) = (shard("0"), shard("1"));
    let merged = dir.path().join("merged");
    let cell = one_cell("2");
    let runs: Vec<Vec<&str>> = vec![
        [&["grid", "--out", r][..], &cell, &["--quiet"]].concat(),
        vec!["grid", "--resume", r, "--quiet"],
        [&["grid", "--out", r, "--force"][..], &cell, &["--quiet"]].concat(),
        vec!["report", r, "--quiet"],
        [
            &[
                "grid",
                "--out",
                s0.to_str().unwrap(),
                "--shard",
                "0/2",
                "--quiet",
            ][..],
            &cell,
        ]
        .concat(),
        [
            &[
                "grid",
                "--out",
                s1.to_str().unwrap(),
                "--shard",
                "1/2",
                "--quiet",
            ][..],
            &cell,
        ]
        .concat(),
        vec![
            "merge",
            s0.to_str().unwrap(),
            s1.to_str().unwrap(),
            "--out",
            merged.to_str().unwrap(),
            "--quiet",
        ],
        vec!["--quiet", "episode", "--backend", "cpu"],
        vec!["compare", r, merged.to_str().unwrap(), "--quiet"],
    ];
    for args in &runs {
        let o = ulag(args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        assert_eq!(stderr(&o), "", "{args:?} printed on stderr with --quiet");
    }
    // Without --quiet the same report says what it wrote; a failing command still says why.
    assert!(stderr(&ulag(&["report", r])).contains("episodes ->"));
    let o = ulag(&[&["grid", "--out", r][..], &cell, &["--quiet"]].concat());
    assert!(
        !o.status.success() && stderr(&o).contains("--resume"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_closed_stdout_ends_a_command_quietly() {
    // `ulag config | head -0`: the reader is gone before the first line is written.
    let mut child = Command::new(env!("CARGO_BIN_EXE_ulag"))
        .arg("config")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run ulag");
    drop(child.stdout.take());
    let o = child.wait_with_output().expect("wait for ulag");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !err.contains("panicked") && o.status.code() != Some(101),
        "{:?}: {err}",
        o.status
    );
}
