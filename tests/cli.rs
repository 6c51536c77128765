//! The `swarmcover cells` command line: output format and one-line errors.

#[path = "common/cli.rs"]
mod cli;
mod common;

use std::process::Command;

fn cells(args: &[&str], stdin: &str) -> (i32, String, String) {
    let out = cli::run_with_stdin(&[&["cells"], args].concat(), stdin, &[]);
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

fn prints_one_row_per_agent_then_pairs() {
    let (code, out, _) = cells(
        &[
            "--backend",
            "cpu",
            "--world",
            "0,0,10,10",
            "--grid",
            "100x100",
            "--density",
            "uniform",
            "--neighbours",
        ],
        "x,y\n2.5,5\n7.5,5\n",
    );
    assert_eq!(code, 0);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines[0], "agent,mass,cx,cy,cost,cells");
    let row: Vec<f64> = lines[1].split(',').map(|f| f.parse().unwrap()).collect();
    assert_eq!(row[0], 0.0);
    assert!(
        (row[1] - 50.0).abs() < 1e-9 && (row[2] - 2.5).abs() < 1e-9 && (row[3] - 5.0).abs() < 1e-9
    );
    assert_eq!(row[5], 5000.0);
    assert_eq!(&lines[3..], ["k,l", "0,1"]);
}

fn cpu_and_gpu_backends_agree() {
    let input = "1,1\n4,7\n8,2\n";
    let args = [
        "--grid",
        "64x48",
        "--density",
        "ring:cx=5,cy=5,r=3,sigma2=0.2,peak=1,floor=0.01",
    ];
    let (c1, cpu, _) = cells(&[&args[..], &["--backend", "cpu"]].concat(), input);
    let (c2, gpu, err) = cells(&[&args[..], &["--backend", "gpu"]].concat(), input);
    assert_eq!(c1, 0);
    if c2 != 0 && err.contains("no GPU adapter") {
        common::harness::skip_no_adapter(&err);
        return;
    }
    assert_eq!(c2, 0, "{err}");
    for (a, b) in cpu.lines().zip(gpu.lines()).skip(1) {
        let a: Vec<f64> = a.split(',').map(|f| f.parse().unwrap()).collect();
        let b: Vec<f64> = b.split(',').map(|f| f.parse().unwrap()).collect();
        assert!((a[1] - b[1]).abs() <= 1e-5 * a[1], "{a:?} vs {b:?}");
        assert_eq!(a[5], b[5]);
    }
}

fn bad_input_is_one_line_on_stderr_and_nothing_on_stdout() {
    let cases: [(&[&str], &str, &str); 9] = [
        (&["--density", "ring:cx=5"], "1,1\n", "missing key"),
        (&["--density", "wobble"], "1,1\n", "unknown density term"),
        (&[], "1,1\n2,x\n", "stdin:2"),
        (&[], "1,1\nnan,2\n", "not finite"),
        (&[], "1,1,1\n", "expected two numbers `x,y`"),
        (&[], "", "no agents"),
        (&["--grid", "0x10"], "1,1\n", "zero side"),
        (&["--world", "0,0,-1,10"], "1,1\n", "x0 < x1"),
        (
            &["--agents", "/nonexistent/agents.csv"],
            "",
            "/nonexistent/agents.csv",
        ),
    ];
    for (args, stdin, needle) in cases {
        let (code, out, err) = cells(&[args, &["--backend", "cpu"]].concat(), stdin);
        assert_ne!(code, 0, "{args:?}");
        assert!(out.is_empty(), "{args:?} printed {out}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: `{err}` lacks `{needle}`");
    }
}

fn info_lists_adapters_and_says_what_auto_takes() {
    let out = Command::new(env!("CARGO_BIN_EXE_swarmcover"))
        .arg("info")
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let auto = text
        .lines()
        .find(|l| l.starts_with("`--backend auto` takes"))
        .unwrap_or_else(|| panic!("{text}"));
    let hardware = swarmcover::gpu::list_adapters().iter().any(|a| !a.software);
    if !swarmcover::gpu::adapter_chosen_by_env() {
        assert_eq!(auto.contains("CPU backend"), !hardware, "{auto}");
    }
    for a in swarmcover::gpu::list_adapters() {
        assert!(text.contains(&a.name), "{} missing from:\n{text}", a.name);
    }
}

/// GL is a fallback: beside a Vulkan adapter it is not searched (nor its driver loaded), and
/// with no Vulkan driver (the loader pointed at none) `info` finds the GL adapter instead.
fn gl_is_searched_only_when_vulkan_finds_no_adapter() {
    if swarmcover::gpu::adapter_chosen_by_env() {
        return;
    }
    let adapters = swarmcover::gpu::list_adapters();
    if !adapters.iter().any(|a| a.backend == "Vulkan") {
        common::harness::skip_no_adapter("a Vulkan adapter beside GL");
        return;
    }
    assert!(
        adapters.iter().all(|a| a.backend != "Gl"),
        "GL listed beside Vulkan: {adapters:?}"
    );
    let without_vulkan = Command::new(env!("CARGO_BIN_EXE_swarmcover"))
        .arg("info")
        .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
        .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
        .output()
        .unwrap();
    let text = String::from_utf8(without_vulkan.stdout).unwrap();
    assert!(!text.contains("(Vulkan,"), "{text}");
    // A machine with Vulkan but no EGL has no fallback to find; where EGL is, it is found.
    if std::path::Path::new("/usr/lib/x86_64-linux-gnu/libEGL_mesa.so.0").exists() {
        assert!(
            text.contains("(Gl,"),
            "no GL adapter without Vulkan:\n{text}"
        );
    }
}

harness_main!(
    prints_one_row_per_agent_then_pairs,
    cpu_and_gpu_backends_agree,
    bad_input_is_one_line_on_stderr_and_nothing_on_stdout,
    info_lists_adapters_and_says_what_auto_takes,
    gl_is_searched_only_when_vulkan_finds_no_adapter,
);
