//! Issue 23's hostile inputs, one regression test per symptom: each gives a
//! clear error (exit 1) or is survived; none panics (101), aborts (134) or
//! destroys an input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn hitter(dir: &Path, args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_hitter"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    eprintln!(
        "$ hitter {}\nstatus: {}\nstdout:\n{}\nstderr:\n{}",
        args.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Exit 1 (a bad input, not a crash) with every needle in stderr.
fn refused(out: &Output, needles: &[&str]) {
    assert_eq!(out.status.code(), Some(1), "exit 1 expected");
    let err = String::from_utf8_lossy(&out.stderr);
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}: {err}");
    }
}

/// `hitter ball predict` from `input` to `output` on the hit plane x = -1.37.
fn predict(dir: &Path, input: &str, output: &str) -> Output {
    hitter(
        dir,
        &[
            "ball",
            "predict",
            "--input",
            input,
            "--plane-x",
            "-1.37",
            "--output",
            output,
        ],
    )
}

/// A short `t,x,y,z` recording of one incoming ball.
fn recording(dir: &Path) -> PathBuf {
    let rows: String = (0..60)
        .map(|k| {
            let t = k as f64 / 360.0;
            format!(
                "{t},{},{},{}\n",
                1.2 - 5.5 * t,
                0.1 - 0.2 * t,
                0.3 + t - 4.9 * t * t
            )
        })
        .collect();
    let path = dir.join("in.csv");
    std::fs::write(&path, format!("t,x,y,z\n{rows}")).unwrap();
    path
}

#[test]
fn issue_23_an_absurd_ball_count_is_refused_not_allocated() {
    let dir = tempfile::tempdir().unwrap();
    for balls in ["18446744073709551615", "1000000000", "0"] {
        let out = hitter(dir.path(), &["sim", "--balls", balls]);
        refused(&out, &["serves", "1 to 10000"]);
    }
}

#[test]
fn issue_23_a_rally_of_zero_shots_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = hitter(dir.path(), &["sim", "rally", "--max-shots", "0"]);
    refused(&out, &["shot limit of at least 1"]);
}

#[test]
fn issue_23_an_unwritable_plot_path_fails_before_the_session() {
    let dir = tempfile::tempdir().unwrap();
    let out = hitter(
        dir.path(),
        &["sim", "--balls", "2", "--plot", "no/such/dir/fig.svg"],
    );
    refused(&out, &["--plot", "no/such/dir/fig.svg"]);
    assert!(
        !String::from_utf8_lossy(&out.stdout).contains("ball  1"),
        "no ball is played before the path is checked"
    );
}

#[test]
fn issue_23_an_output_that_is_the_input_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let input = recording(dir.path());
    let before = std::fs::read(&input).unwrap();
    let same = input.to_str().unwrap();
    let also_same = "./in.csv"; // the same file by another path
    let cases: [&[&str]; 4] = [
        &[
            "ball",
            "predict",
            "--input",
            same,
            "--plane-x",
            "-1.37",
            "--output",
            also_same,
        ],
        &["ball", "spin", "--input", same, "--output", same],
        &["plan", "--input", same, "--output", also_same],
        &["log", "from-csv", same, also_same],
    ];
    for args in cases {
        refused(&hitter(dir.path(), args), &["is the input"]);
        assert_eq!(
            std::fs::read(&input).unwrap(),
            before,
            "{args:?} changed the input"
        );
    }
    let log = dir.path().join("run.mcap");
    assert!(hitter(
        dir.path(),
        &["log", "from-csv", same, log.to_str().unwrap()]
    )
    .status
    .success());
    let logged = std::fs::read(&log).unwrap();
    let out = hitter(
        dir.path(),
        &["replay", "run.mcap", "--output", "./run.mcap"],
    );
    refused(&out, &["is the log being replayed"]);
    assert_eq!(std::fs::read(&log).unwrap(), logged);
}

#[test]
fn issue_23_a_failed_output_leaves_no_half_written_file() {
    let dir = tempfile::tempdir().unwrap();
    let input = recording(dir.path());
    // The output's folder does not exist: nothing is created, no temporary file is left.
    let out = predict(dir.path(), input.to_str().unwrap(), "missing/out.csv");
    refused(&out, &["missing/out.csv"]);
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    assert_eq!(left, vec!["in.csv".to_string()], "{left:?}");
}

#[test]
fn issue_23_a_urdf_that_is_a_device_is_refused_not_read_for_ever() {
    let dir = tempfile::tempdir().unwrap();
    let out = hitter(
        dir.path(),
        &["sim", "stand", "--seconds", "0.1", "--urdf", "/dev/zero"],
    );
    refused(&out, &["/dev/zero", "not a regular file"]);
}

/// Issue 23: `--plane-x nan` exited 1 while `--plane-x abc` exited 2; every
/// number a flag takes must be finite, a usage error (2) otherwise; and "no
/// strike possible" has its own code (3), not the usage error's.
#[test]
fn issue_23_non_finite_numbers_are_usage_errors_and_no_strike_has_its_own_code() {
    let dir = tempfile::tempdir().unwrap();
    let input = recording(dir.path());
    let input = input.to_str().unwrap();
    for bad in ["nan", "inf", "-inf", "1e999", "abc"] {
        let out = hitter(
            dir.path(),
            &[
                "ball",
                "predict",
                "--input",
                input,
                "--plane-x",
                bad,
                "--output",
                "o.csv",
            ],
        );
        assert_eq!(out.status.code(), Some(2), "--plane-x {bad}");
        let out = hitter(
            dir.path(),
            &[
                "sim",
                "ball",
                "--state",
                "1,0,0.3,-5,0,1",
                "--seconds",
                bad,
                "--output",
                "o.csv",
            ],
        );
        assert_eq!(out.status.code(), Some(2), "--seconds {bad}");
    }
    // A ball flying away from us: no strike is possible.
    let out = hitter(
        dir.path(),
        &["plan", "--state", "0.5,0,0.3,5,0,1", "--json"],
    );
    assert_eq!(out.status.code(), Some(3));
}

/// Issue 23: `--topspin 1e308,1e308` searched 23 s for a serve before
/// "closest miss inf m".
#[test]
fn issue_23_an_absurd_spin_range_is_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let out = hitter(
        dir.path(),
        &["sim", "--balls", "1", "--topspin", "1e308,1e308"],
    );
    refused(&out, &["topspin", "at most 1000 rad/s"]);
}

/// Issue 23: the drag integrator went unstable above ~4,000 m/s with exit
/// code 0; balls could start under the table or the floor.
#[test]
fn issue_23_a_ball_that_cannot_exist_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    for (state, needle) in [
        ("1,0,0.3,-4000,0,0", "speed 4000.0 m/s"),
        ("1,0,-3,-5,0,1", "below the floor"),
        ("0.5,0,0.0,-5,0,1", "inside the table top"),
    ] {
        let out = hitter(
            dir.path(),
            &["sim", "ball", "--state", state, "--output", "o.csv"],
        );
        refused(&out, &[needle]);
    }
    let out = hitter(
        dir.path(),
        &["plan", "--state", "1,0,0.3,-4000,0,0", "--json"],
    );
    // The planner answers that such a ball is not in flight (no strike, exit 3).
    assert_eq!(out.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&out.stdout).contains("not in flight"));
}

/// Issue 23: a recording whose every sample is rejected exited 0 with no word.
#[test]
fn issue_23_a_file_with_no_valid_row_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let rows: String = (0..50)
        .map(|k| format!("{},nan,nan,nan\n", k as f64 / 360.0))
        .collect();
    std::fs::write(dir.path().join("blind.csv"), format!("t,x,y,z\n{rows}")).unwrap();
    let out = predict(dir.path(), "blind.csv", "o.csv");
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no valid prediction in 50 rows") && err.contains("50 invalid"),
        "{err}"
    );
}

/// Writing to a pipe or a device writes in place: renaming a temporary file
/// over `/dev/null` replaced the device node with a regular file (seen here,
/// as root). Tested on a FIFO of the test's own, so a regression harms nothing.
#[test]
fn outputs_to_pipes_and_devices_are_written_in_place() {
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    let dir = tempfile::tempdir().unwrap();
    let input = recording(dir.path());
    let fifo = dir.path().join("pipe");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
    };
    let out = predict(dir.path(), input.to_str().unwrap(), "pipe");
    // Should the program have failed before opening the pipe, a writer that
    // opens it without blocking releases the reader (no reader left: ENXIO).
    let _ = std::fs::OpenOptions::new()
        .write(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(&fifo);
    assert!(out.status.success());
    let text = reader.join().unwrap();
    assert!(text.starts_with("t,valid,t_hit"), "{text}");
    assert_eq!(text.lines().count(), 61);
    assert!(
        std::fs::metadata(&fifo).unwrap().file_type().is_fifo(),
        "the FIFO was replaced"
    );
}

/// Issue 23: `hitter run --from` a CSV with `t = inf`, or `--speed 1e-300`,
/// panicked in `Duration::from_secs_f64`.
#[test]
fn issue_23_times_too_far_to_wait_for_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let input = recording(dir.path());
    let input = input.to_str().unwrap();
    let out = hitter(
        dir.path(),
        &[
            "run",
            "--from",
            input,
            "--output",
            "slow.mcap",
            "--speed",
            "1e-300",
            "--ipc-root",
            "ipc",
        ],
    );
    refused(&out, &["too far to wait for", "hitter node mocap failed"]);
    std::fs::write(
        dir.path().join("inf.csv"),
        "t,x,y,z\n0,1,0,0.3\ninf,1,0,0.3\n",
    )
    .unwrap();
    let out = hitter(
        dir.path(),
        &[
            "run",
            "--from",
            "inf.csv",
            "--output",
            "inf.mcap",
            "--ipc-root",
            "ipc",
        ],
    );
    refused(&out, &["inf.csv:3", "finite t"]);
}

/// Issue 23: `sim ball --seconds 1e9` wrote until the disk was full; `policy
/// run --output m.onnx` overwrote the model and `ball fit X --output X` the data.
#[test]
fn issue_23_absurd_durations_and_more_same_path_outputs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = hitter(
        dir.path(),
        &[
            "sim",
            "ball",
            "--state",
            "1,0,0.3,-5,0,1",
            "--seconds",
            "1e9",
            "--output",
            "o.csv",
        ],
    );
    refused(&out, &["10^7 rows"]);
    assert!(!dir.path().join("o.csv").exists());
    let input = recording(dir.path());
    let before = std::fs::read(&input).unwrap();
    let out = hitter(
        dir.path(),
        &["ball", "fit", "in.csv", "--output", "./in.csv"],
    );
    refused(&out, &["is the input"]);
    assert_eq!(std::fs::read(&input).unwrap(), before);
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/onnx/small.onnx");
    let copy = dir.path().join("m.onnx");
    std::fs::copy(&model, &copy).unwrap();
    let obs: String = (0..2)
        .map(|_| format!("{}\n", vec!["0.1"; 104].join(",")))
        .collect();
    std::fs::write(dir.path().join("obs.csv"), obs).unwrap();
    let out = hitter(
        dir.path(),
        &[
            "policy", "run", "--model", "m.onnx", "--obs", "obs.csv", "--output", "m.onnx",
        ],
    );
    refused(&out, &["is the input"]);
    assert_eq!(
        std::fs::read(&copy).unwrap(),
        std::fs::read(&model).unwrap()
    );
}

/// Issue 23: a child signalled before its signal handler was in place left the
/// output MCAP missing or without its end magic. Every early SIGTERM leaves
/// either no log (killed before the program ran) or a complete one.
#[test]
fn issue_23_an_early_sigterm_never_leaves_half_a_log() {
    let dir = tempfile::tempdir().unwrap();
    for k in 0..8 {
        let log = dir.path().join(format!("r{k}.mcap"));
        let mut child = Command::new(env!("CARGO_BIN_EXE_hitter"))
            .args(["node", "recorder", "--output", log.to_str().unwrap()])
            .env("HITTER_IPC_ROOT", dir.path().join("ipc"))
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // A few milliseconds in: loading, parsing options, opening the bus.
        std::thread::sleep(std::time::Duration::from_millis(2 * k as u64)); // the signal's moment, not a wait for a condition
                                                                            // SAFETY: kill(2) on our own child, not yet reaped, with SIGTERM.
        unsafe {
            libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
        }
        let status = child.wait().unwrap();
        if let Ok(bytes) = std::fs::read(&log) {
            assert!(
                bytes.ends_with(b"\x89MCAP0\r\n"),
                "run {k} ({status}): a log without its end"
            );
        }
    }
}

/// `sim walk --seconds 1e9` would have simulated for days (and reserved a
/// sample buffer of terabytes); a command beyond the policy's range is refused
/// too, both before the policy file is looked for.
#[test]
fn absurd_walks_are_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no.onnx");
    let missing = missing.to_str().unwrap();
    let out = hitter(
        dir.path(),
        &["sim", "walk", "--seconds", "1e9", "--policy", missing],
    );
    refused(&out, &["--seconds 1000000000", "at most 3600 s"]);
    let out = hitter(
        dir.path(),
        &["sim", "walk", "--command", "3,0,0", "--policy", missing],
    );
    refused(&out, &["trained range"]);
}
