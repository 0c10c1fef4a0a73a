//! Nothing is lost on failure: `homer remove` and `homer train` killed with SIGKILL while they
//! write their outputs, then run again with the same arguments, end with exactly the files of an
//! uninterrupted run (byte for byte; run records equal once their timings are left out), and a
//! full disk under `--out` gives a clear error, leaves the inputs untouched and leaves no
//! half-written file under a final name.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod removal_util;
use removal_util::BUILTIN_REMOVAL;

/// The shared scene and prompts (the training-view count is not needed here).
fn scene_and_prompts(dir: &Path, test_views: u32) -> (PathBuf, PathBuf) {
    let (scene, prompts, _) = removal_util::scene_and_prompts(dir, test_views);
    (scene, prompts)
}

fn homer() -> Command {
    Command::new(env!("CARGO_BIN_EXE_homer"))
}

fn remove_args(scene: &Path, prompts: &Path, out: &Path) -> Vec<String> {
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let mut args: Vec<String> = BUILTIN_REMOVAL.iter().map(|a| a.to_string()).collect();
    args.extend([
        "remove".into(),
        "--scene".into(),
        s(scene),
        "--prompts".into(),
        s(prompts),
        "--out".into(),
        s(out),
    ]);
    args
}

fn train_args(scene: &Path, out: &Path) -> Vec<String> {
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let fast = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fast.toml");
    [
        "--config",
        fast,
        "--set",
        "gs.init_random_count=500",
        "train",
        "--backend",
        "gs",
        "--device",
        "cpu",
        "--steps",
        "20",
        "--scene",
        &s(scene),
        "--out",
        &s(out),
    ]
    .iter()
    .map(|a| a.to_string())
    .collect()
}

fn run_ok(args: &[String]) {
    let out = homer().args(args).output().expect("run homer");
    assert!(
        out.status.success(),
        "homer {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Every file under `root`, by path relative to it, with its bytes.
fn files(root: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut all = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let rel = path
                    .strip_prefix(root)
                    .unwrap()
                    .to_str()
                    .unwrap()
                    .to_string();
                all.insert(rel, std::fs::read(&path).unwrap());
            }
        }
    }
    all
}

/// Whether any file exists under `dir` (temporaries included).
fn any_file(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|mut entries| entries.next().is_some())
}

/// Starts `args`, waits until `started(out)` holds, and kills the process with SIGKILL. Panics
/// if the process finished first: then nothing was interrupted and the test would prove nothing.
fn kill_when(args: &[String], started: impl Fn() -> bool) {
    let mut child = homer()
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn homer");
    let deadline = Instant::now() + Duration::from_secs(120);
    while !started() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("homer {args:?} ended ({status}) before it could be interrupted");
        }
        assert!(
            Instant::now() < deadline,
            "homer {args:?} never started writing"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    // `Child::kill` sends SIGKILL on Unix: no destructor, no flush, no cleanup runs.
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success(), "the run was killed, not finished");
}

/// A JSON run record without the fields that hold wall-clock times (they differ between any two
/// runs), so the rest can be compared exactly.
fn without_timings(mut v: serde_json::Value) -> serde_json::Value {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(map) => {
                map.retain(|k, _| {
                    !(k.contains("seconds")
                        || k.contains("time")
                        || k.ends_with("_ms")
                        || k.starts_with("started")
                        || k == "created"
                        || k == "date")
                });
                map.values_mut().for_each(strip);
            }
            serde_json::Value::Array(items) => items.iter_mut().for_each(strip),
            _ => {}
        }
    }
    strip(&mut v);
    v
}

/// The files of `got` equal those of `want`: the same names, the same bytes, except JSON files,
/// compared without their timings, and the pages listed in `timed`, whose text holds timings
/// (their images are files of their own and compared).
fn assert_same_outputs(want_dir: &Path, got_dir: &Path, timed: &[&str]) {
    let (want, got) = (files(want_dir), files(got_dir));
    // Run records name their output folder, which is the one thing the two runs were told apart.
    let (want_root, got_root) = (want_dir.to_str().unwrap(), got_dir.to_str().unwrap());
    assert_eq!(
        want.keys().collect::<Vec<_>>(),
        got.keys().collect::<Vec<_>>(),
        "the rerun's files differ from a clean run's"
    );
    let mut compared = 0;
    for (name, bytes) in &want {
        if timed.contains(&name.as_str()) {
            continue;
        }
        if name.ends_with(".json") {
            let parse = |b: &[u8]| {
                let text = String::from_utf8_lossy(b).replace(got_root, want_root);
                without_timings(serde_json::from_str(&text).unwrap())
            };
            if parse(bytes) == parse(&got[name]) {
                continue;
            }
            let pretty = |b: &[u8]| serde_json::to_string_pretty(&parse(b)).unwrap();
            let (a, b) = (pretty(bytes), pretty(&got[name]));
            let lines: Vec<_> = a
                .lines()
                .zip(b.lines())
                .filter(|(x, y)| x != y)
                .take(5)
                .collect();
            panic!("{name} differs from a clean run's: {lines:?}");
        }
        assert!(bytes == &got[name], "{name} differs from a clean run's");
        compared += 1;
    }
    assert!(compared > 0, "nothing compared byte for byte");
}

/// A truncated copy of one of `out`'s files under the temporary name a killed writer leaves
/// (`<name>.tmp-<pid>` of a process that no longer runs), so the rerun must clear it.
fn plant_stale_temporary(out: &Path) -> PathBuf {
    let (name, bytes) = files(out)
        .into_iter()
        .find(|(n, _)| !n.contains(".tmp-"))
        .expect("the interrupted run wrote a file");
    let stale = out.join(format!("{name}.tmp-4194999"));
    std::fs::write(&stale, &bytes[..bytes.len() / 2]).unwrap();
    stale
}

#[test]
fn remove_killed_while_writing_then_rerun_equals_a_clean_run() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, prompts) = scene_and_prompts(dir.path(), 1);
    let clean = dir.path().join("clean");
    run_ok(&remove_args(&scene, &prompts, &clean));

    let out = dir.path().join("interrupted");
    let args = remove_args(&scene, &prompts, &out);
    let inpainted = out.join("inpainted");
    kill_when(&args, || any_file(&inpainted));
    assert!(
        !out.join("report.json").exists(),
        "the run record is written last: the kill came before the end"
    );
    let stale = plant_stale_temporary(&out);
    run_ok(&args);
    assert!(
        !stale.exists(),
        "the rerun cleared the killed run's temporary"
    );
    assert_same_outputs(&clean, &out, &["report.html"]);
}

#[test]
fn train_killed_during_test_renders_then_rerun_equals_a_clean_run() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, _) = scene_and_prompts(dir.path(), 3);
    let clean = dir.path().join("clean");
    run_ok(&train_args(&scene, &clean));

    let out = dir.path().join("interrupted");
    let args = train_args(&scene, &out);
    let renders = out.join("renders/test");
    kill_when(&args, || any_file(&renders));
    assert!(
        !out.join("metrics.json").exists(),
        "metrics follow the renders: the kill came before them"
    );
    let stale = plant_stale_temporary(&out);
    run_ok(&args);
    assert!(
        !stale.exists(),
        "the rerun cleared the killed run's temporary"
    );
    assert_same_outputs(&clean, &out, &["report.html"]);
}

/// A tmpfs of `kib` KiB mounted on a new folder, unmounted when dropped; `None` (with a message)
/// where this process may not mount one (not root, or no mount namespace rights).
struct SmallDisk(PathBuf);

impl SmallDisk {
    fn mount(at: &Path, kib: u64) -> Option<Self> {
        std::fs::create_dir_all(at).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs"])
            .arg(at)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            eprintln!("skipping the full-disk check: `mount -t tmpfs` is not allowed here");
            return None;
        }
        Some(SmallDisk(at.to_path_buf()))
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn full_disk_under_out_is_a_clear_error_and_leaves_no_partial_file() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, prompts) = scene_and_prompts(dir.path(), 1);
    let clean = dir.path().join("clean");
    run_ok(&remove_args(&scene, &prompts, &clean));
    let clean_files = files(&clean);
    let total: usize = clean_files.values().map(Vec::len).sum();
    let before = files(&scene);
    let prompts_before = std::fs::read(&prompts).unwrap();
    // Disks that fill at many points of the run: page by page through the small mask PNGs
    // (written whole from a buffer on close, where a buffered writer used to swallow the error
    // and rename an empty file into place), then at eighths of all the outputs.
    let eighths = (2..8).map(|k| (total * k / 8 / 1024) as u64);
    for kib in (8..=48).step_by(4).chain(eighths) {
        let mount_point = dir.path().join(format!("small_{kib}"));
        let Some(disk) = SmallDisk::mount(&mount_point, kib) else {
            return;
        };
        let run = homer()
            .args(remove_args(&scene, &prompts, &disk.0))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "a {kib} KiB disk fails the run");
        assert!(
            stderr.contains("No space left on device") && stderr.contains(disk.0.to_str().unwrap()),
            "the error says the disk is full and names the file: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(files(&scene) == before, "the scene is untouched");
        assert_eq!(std::fs::read(&prompts).unwrap(), prompts_before);
        let written = files(&disk.0);
        for (name, bytes) in &written {
            assert!(
                !name.contains(".tmp-"),
                "a temporary was left behind: {name}"
            );
            let want = clean_files
                .get(name)
                .unwrap_or_else(|| panic!("{name} is not an output of a clean run"));
            // Every file under a final name is whole: the removal is deterministic, so the
            // images are exactly a clean run's, and the records parse.
            if name.ends_with(".json") {
                assert!(
                    serde_json::from_slice::<serde_json::Value>(bytes).is_ok(),
                    "{name} is cut short"
                );
            } else {
                assert!(
                    bytes == want,
                    "{name} under a {kib} KiB disk is not the complete file ({} of {} bytes)",
                    bytes.len(),
                    want.len()
                );
            }
        }
    }
}
