//! The scripts' feature selection (scripts/features.sh, sourced by scripts/env.sh), run through bash with
//! fixtures in place of the machine: which feature set `scripts/demo.sh` and `scripts/test.sh` build, and that
//! the two feature sets never share a build directory. Builds nothing: the script-level cases run the real
//! demo.sh and test.sh (copied next to a stub set-up) with a stub `cargo` on PATH.

use std::fs;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn fixture(name: &str) -> String {
    root()
        .join("tests/fixtures")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

/// Mesa's manifests as Debian's mesa-vulkan-drivers installs them, on a machine with or without the GPUs.
const LVP_ICD: &str = r#"{
    "ICD": {
        "api_version": "1.1.230",
        "library_path": "/usr/lib/x86_64-linux-gnu/libvulkan_lvp.so"
    },
    "file_format_version": "1.0.0"
}
"#;
const INTEL_ICD: &str = r#"{
    "ICD": {
        "api_version": "1.3.230",
        "library_path": "/usr/lib/x86_64-linux-gnu/libvulkan_intel.so"
    },
    "file_format_version": "1.0.0"
}
"#;
const RADEON_ICD: &str = r#"{
    "ICD": {
        "api_version": "1.3.230",
        "library_path": "/usr/lib/x86_64-linux-gnu/libvulkan_radeon.so"
    },
    "file_format_version": "1.0.0"
}
"#;
/// NVIDIA's manifest as its driver installs it.
const NVIDIA_ICD: &str = r#"{
    "file_format_version" : "1.0.1",
    "ICD": {
        "library_path": "libGLX_nvidia.so.0",
        "api_version" : "1.3.277"
    }
}
"#;

/// A machine's Vulkan side: its manifests folder, and the NVIDIA device node's path.
struct Machine {
    dir: tempfile::TempDir,
}

impl Machine {
    fn new(icds: &[(&str, &str)], nvidia_node: bool) -> Self {
        let dir = tempfile::tempdir().unwrap();
        fs::create_dir(dir.path().join("icd.d")).unwrap();
        for (name, text) in icds {
            fs::write(dir.path().join("icd.d").join(name), text).unwrap();
        }
        if nvidia_node {
            fs::write(dir.path().join("nvidia0"), "").unwrap();
        }
        Self { dir }
    }

    /// Debian with mesa-vulkan-drivers and no GPU: lavapipe plus Mesa's hardware drivers.
    fn lavapipe() -> Self {
        Self::new(
            &[
                ("lvp_icd.x86_64.json", LVP_ICD),
                ("intel_icd.x86_64.json", INTEL_ICD),
                ("radeon_icd.x86_64.json", RADEON_ICD),
            ],
            false,
        )
    }

    fn nvidia() -> Self {
        Self::new(
            &[
                ("lvp_icd.x86_64.json", LVP_ICD),
                ("nvidia_icd.json", NVIDIA_ICD),
            ],
            true,
        )
    }

    fn env(&self, summary: &str) -> Vec<(String, String)> {
        vec![
            ("HOMER_VULKANINFO_SUMMARY".into(), summary.into()),
            (
                "HOMER_VULKAN_ICD_DIR".into(),
                self.dir.path().join("icd.d").to_string_lossy().into_owned(),
            ),
            (
                "HOMER_NVIDIA_DEVICE".into(),
                self.dir
                    .path()
                    .join("nvidia0")
                    .to_string_lossy()
                    .into_owned(),
            ),
        ]
    }
}

/// A bash with none of the selection's variables from the caller's environment.
fn bash(cwd: &Path, script: &str, env: &[(String, String)]) -> Output {
    let mut command = Command::new("bash");
    command.arg("-c").arg(script).current_dir(cwd);
    for var in [
        "HOMER_NO_GPU",
        "HOMER_GPU",
        "HOMER_VULKANINFO_SUMMARY",
        "HOMER_VULKAN_ICD_DIR",
        "HOMER_NVIDIA_DEVICE",
        "CARGO_TARGET_DIR",
    ] {
        command.env_remove(var);
    }
    for (key, value) in env {
        command.env(key, value);
    }
    let output = command.output().expect("bash runs");
    assert!(
        output.status.success(),
        "bash failed: {script}\nstdout: {}\nstderr: {}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// The feature sets the demo and the tests pick, with their reasons.
fn selection(env: &[(String, String)]) -> (String, String, String) {
    let target = tempfile::tempdir().unwrap();
    let mut env = env.to_vec();
    env.push((
        "CARGO_TARGET_DIR".into(),
        target.path().to_string_lossy().into_owned(),
    ));
    let output = bash(
        &root(),
        "set -euo pipefail; source scripts/env.sh; \
         homer_demo_features; echo \"$homer_feature_set\"; echo \"$homer_feature_why\"; \
         homer_test_features; echo \"$homer_feature_set\"",
        &env,
    );
    let stdout = String::from_utf8(output.stdout).unwrap();
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 3, "{stdout}");
    (
        lines[0].to_string(),
        lines[2].to_string(),
        lines[1].to_string(),
    )
}

fn with(mut env: Vec<(String, String)>, key: &str, value: &str) -> Vec<(String, String)> {
    env.push((key.into(), value.into()));
    env
}

#[test]
fn lavapipe_only_demo_builds_cpu_tests_build_gpu() {
    let machine = Machine::lavapipe();
    let (demo, test, why) = selection(&machine.env(&fixture("vulkaninfo_lavapipe.txt")));
    assert_eq!(demo, "cpu", "{why}");
    assert_eq!(test, "gpu");
    assert!(why.contains("llvmpipe"), "{why}");
}

#[test]
fn discrete_nvidia_gpu_makes_the_demo_a_gpu_build() {
    let machine = Machine::nvidia();
    let (demo, test, why) = selection(&machine.env(&fixture("vulkaninfo_nvidia_llvmpipe.txt")));
    assert_eq!(demo, "gpu", "{why}");
    assert_eq!(test, "gpu");
    assert!(why.contains("NVIDIA H100"), "{why}");
}

#[test]
fn vulkaninfo_is_authoritative_when_it_lists_only_llvmpipe() {
    // The NVIDIA node and manifest are there but its driver did not load: the demo stays a CPU build.
    let machine = Machine::nvidia();
    let (demo, _, why) = selection(&machine.env(&fixture("vulkaninfo_lavapipe.txt")));
    assert_eq!(demo, "cpu", "{why}");
}

#[test]
fn the_device_type_decides_not_only_the_name() {
    // A CPU device under a name the script does not know is still no GPU; an integrated GPU is one.
    let machine = Machine::lavapipe();
    let lavapipe = fs::read_to_string(fixture("vulkaninfo_lavapipe.txt")).unwrap();
    let renamed = lavapipe
        .replace(
            "llvmpipe (LLVM 15.0.6, 256 bits)",
            "Example Software Rasterizer",
        )
        .replace(
            "driverName         = llvmpipe",
            "driverName         = example",
        );
    assert_ne!(renamed, lavapipe);
    let integrated = renamed.replace(
        "PHYSICAL_DEVICE_TYPE_CPU",
        "PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU",
    );
    let dir = tempfile::tempdir().unwrap();
    let (cpu_file, gpu_file) = (dir.path().join("cpu.txt"), dir.path().join("igpu.txt"));
    fs::write(&cpu_file, renamed).unwrap();
    fs::write(&gpu_file, integrated).unwrap();
    let (demo, _, why) = selection(&machine.env(cpu_file.to_str().unwrap()));
    assert_eq!(demo, "cpu", "{why}");
    let (demo, _, why) = selection(&machine.env(gpu_file.to_str().unwrap()));
    assert_eq!(demo, "gpu", "{why}");
}

#[test]
fn no_driver_and_no_vulkaninfo_both_build_cpu() {
    let machine = Machine::new(&[], false);
    let (demo, test, why) = selection(&machine.env("absent"));
    assert_eq!(demo, "cpu", "{why}");
    assert_eq!(test, "cpu");
}

#[test]
fn without_vulkaninfo_only_nvidia_node_plus_manifest_counts_as_a_gpu() {
    // Mesa's manifests for Intel and AMD are installed whether or not such a GPU is there.
    let (demo, test, why) = selection(&Machine::lavapipe().env("absent"));
    assert_eq!((demo.as_str(), test.as_str()), ("cpu", "gpu"), "{why}");
    let (demo, _, why) = selection(&Machine::nvidia().env("absent"));
    assert_eq!(demo, "gpu", "{why}");
    let node_only = Machine::new(&[("lvp_icd.x86_64.json", LVP_ICD)], true);
    assert_eq!(selection(&node_only.env("absent")).0, "cpu");
    let manifest_only = Machine::new(&[("nvidia_icd.json", NVIDIA_ICD)], false);
    assert_eq!(selection(&manifest_only.env("absent")).0, "cpu");
}

#[test]
fn homer_no_gpu_forces_cpu_and_homer_gpu_forces_the_demo() {
    let machine = Machine::nvidia();
    let summary = fixture("vulkaninfo_nvidia_llvmpipe.txt");
    let (demo, test, _) = selection(&with(machine.env(&summary), "HOMER_NO_GPU", "1"));
    assert_eq!((demo.as_str(), test.as_str()), ("cpu", "cpu"));
    let lavapipe = Machine::lavapipe();
    let (demo, test, _) = selection(&with(
        lavapipe.env(&fixture("vulkaninfo_lavapipe.txt")),
        "HOMER_NO_GPU",
        "1",
    ));
    assert_eq!((demo.as_str(), test.as_str()), ("cpu", "cpu"));
    let (demo, _, _) = selection(&with(
        lavapipe.env(&fixture("vulkaninfo_lavapipe.txt")),
        "HOMER_GPU",
        "1",
    ));
    assert_eq!(demo, "gpu");
}

#[test]
fn the_feature_sets_have_different_build_directories_and_gpu_keeps_the_cached_one() {
    let home = tempfile::tempdir().unwrap();
    let env = vec![(
        "HOME".to_string(),
        home.path().to_string_lossy().into_owned(),
    )];
    let output = bash(
        &root(),
        "set -euo pipefail; source scripts/env.sh; echo \"$CARGO_TARGET_DIR\"; \
         homer_target_dir gpu; homer_target_dir cpu; homer_bin gpu; homer_bin cpu",
        &env,
    );
    let stdout = String::from_utf8(output.stdout).unwrap();
    let lines: Vec<&str> = stdout.lines().collect();
    let cached = home.path().join(".cache/homer-target");
    assert_eq!(
        lines[0],
        cached.to_str().unwrap(),
        "the default build directory moved"
    );
    assert_eq!(
        lines[1], lines[0],
        "the GPU build (tests, CI) must stay in $CARGO_TARGET_DIR"
    );
    assert_ne!(lines[2], lines[1]);
    assert_eq!(lines[3], format!("{}/debug/homer", lines[1]));
    assert_eq!(lines[4], format!("{}/debug/homer", lines[2]));
    assert_ne!(lines[3], lines[4]);
}

/// The real demo.sh, test.sh, env.sh and features.sh in a scratch checkout with a stub set-up, and a stub
/// cargo that logs its build directory and arguments and, for `build`, writes a `debug/homer` that says
/// which feature set built it.
struct Checkout {
    dir: tempfile::TempDir,
}

const STUB_CARGO: &str = r#"#!/usr/bin/env bash
printf '%s|%s\n' "$CARGO_TARGET_DIR" "$*" >>"$STUB_CARGO_LOG"
if [ "$1" = build ]; then
  set=cpu
  for arg in "$@"; do [ "$arg" = gpu ] && set=gpu; done
  mkdir -p "$CARGO_TARGET_DIR/debug"
  printf '#!/usr/bin/env bash\necho "homer[%s] $*"\n' "$set" >"$CARGO_TARGET_DIR/debug/homer"
  chmod +x "$CARGO_TARGET_DIR/debug/homer"
fi
"#;

impl Checkout {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let scripts = dir.path().join("scripts");
        fs::create_dir_all(&scripts).unwrap();
        for name in ["demo.sh", "test.sh", "env.sh", "features.sh"] {
            fs::copy(root().join("scripts").join(name), scripts.join(name)).unwrap();
        }
        fs::write(scripts.join("setup.sh"), "#!/usr/bin/env bash\n").unwrap();
        let bin = dir.path().join("stub-bin");
        fs::create_dir(&bin).unwrap();
        fs::write(bin.join("cargo"), STUB_CARGO).unwrap();
        for file in [scripts.join("setup.sh"), bin.join("cargo")] {
            fs::set_permissions(&file, fs::Permissions::from_mode(0o755)).unwrap();
        }
        Self { dir }
    }

    fn target(&self) -> PathBuf {
        self.dir.path().join("target")
    }

    /// Runs `scripts/NAME ARGS` on `machine`; returns stdout, stderr and the cargo log's new lines.
    fn run(
        &self,
        name: &str,
        args: &str,
        env: Vec<(String, String)>,
    ) -> (String, String, Vec<String>) {
        let log = self.dir.path().join("cargo.log");
        let _ = fs::remove_file(&log);
        let mut env = env;
        env.push((
            "PATH".into(),
            format!(
                "{}:{}",
                self.dir.path().join("stub-bin").display(),
                std::env::var("PATH").unwrap_or_default()
            ),
        ));
        env.push(("STUB_CARGO_LOG".into(), log.to_string_lossy().into_owned()));
        env.push((
            "CARGO_TARGET_DIR".into(),
            self.target().to_string_lossy().into_owned(),
        ));
        let output = bash(self.dir.path(), &format!("scripts/{name} {args}"), &env);
        let log = fs::read_to_string(&log).unwrap_or_default();
        (
            String::from_utf8(output.stdout).unwrap(),
            String::from_utf8(output.stderr).unwrap(),
            log.lines().map(str::to_string).collect(),
        )
    }
}

#[test]
fn demo_and_test_scripts_build_and_run_their_own_feature_sets() {
    let checkout = Checkout::new();
    let gpu_dir = checkout.target();
    let cpu_dir = gpu_dir.join("cpu");
    let nvidia = Machine::nvidia();
    let lavapipe = Machine::lavapipe();

    // A GPU machine: the demo builds with the feature, in the tests' directory, and runs that binary.
    let (stdout, stderr, log) = checkout.run(
        "demo.sh",
        "--out /tmp/x",
        nvidia.env(&fixture("vulkaninfo_nvidia_llvmpipe.txt")),
    );
    assert_eq!(
        log,
        [format!(
            "{}|build --features gpu --locked --bin homer",
            gpu_dir.display()
        )]
    );
    assert_eq!(stdout.trim(), "homer[gpu] demo --out /tmp/x");
    let said: Vec<&str> = stderr.lines().filter(|l| l.starts_with("demo:")).collect();
    assert_eq!(said.len(), 1, "{stderr}");
    assert!(
        said[0].contains("with --features gpu") && said[0].contains("NVIDIA H100"),
        "{}",
        said[0]
    );

    // lavapipe only: a featureless build elsewhere, which leaves the GPU build's binary alone.
    let (stdout, stderr, log) = checkout.run(
        "demo.sh",
        "--out /tmp/y",
        lavapipe.env(&fixture("vulkaninfo_lavapipe.txt")),
    );
    assert_eq!(
        log,
        [format!("{}|build --locked --bin homer", cpu_dir.display())]
    );
    assert_eq!(stdout.trim(), "homer[cpu] demo --out /tmp/y");
    let said: Vec<&str> = stderr.lines().filter(|l| l.starts_with("demo:")).collect();
    assert_eq!(said.len(), 1, "{stderr}");
    assert!(
        said[0].contains("without the gpu feature") && said[0].contains("llvmpipe"),
        "{}",
        said[0]
    );
    let gpu_binary = fs::read_to_string(gpu_dir.join("debug/homer")).unwrap();
    assert!(
        gpu_binary.contains("homer[gpu]"),
        "the CPU build replaced the GPU build's binary"
    );

    // The tests: the GPU build in $CARGO_TARGET_DIR wherever a driver is, lavapipe included.
    let (_, _, log) = checkout.run(
        "test.sh",
        "--test gs_cli",
        lavapipe.env(&fixture("vulkaninfo_lavapipe.txt")),
    );
    assert_eq!(
        log,
        [format!(
            "{}|test --features gpu --locked --test gs_cli",
            gpu_dir.display()
        )]
    );
    let (_, stderr, log) = checkout.run(
        "test.sh",
        "",
        with(
            lavapipe.env(&fixture("vulkaninfo_lavapipe.txt")),
            "HOMER_NO_GPU",
            "1",
        ),
    );
    assert_eq!(log, [format!("{}|test --locked", cpu_dir.display())]);
    assert!(stderr.contains("HOMER_NO_GPU"), "{stderr}");
    let (_, _, log) = checkout.run("test.sh", "", Machine::new(&[], false).env("absent"));
    assert_eq!(log, [format!("{}|test --locked", cpu_dir.display())]);
}
