//! The reader fuzz harness, shared by `tests/fuzz_readers.rs` (a short run in the suite) and
//! `benches/fuzz_readers.rs` (the long run of `scripts/fuzz.sh`).
//!
//! Every reader a user's file reaches is a *family* of one or more targets, each a valid file
//! built here with homer's own writers and the reader that takes it back. An input is a seed
//! mutated the way real files go bad (truncated, bytes flipped, inserted or dropped, a number
//! replaced by an extreme one, a region duplicated) or plain random bytes, drawn from proptest's
//! deterministic `TestRng`, so a run is reproducible from its seed. Each input is parsed under
//! `catch_unwind` (a panic is saved to a file and counted), timed (a watchdog thread saves the
//! input and ends the process when one takes longer than the limit: a thread stuck in a loop
//! cannot be stopped otherwise), and its allocations are counted by the harness's global
//! allocator (the most bytes live at once must stay within a multiple of the input's size, so
//! a header claiming 10^9 points cannot allocate for them before the data is there).

#![allow(dead_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use homer::field::gs::splats::from_points;
use homer::field::nerf::NerfConfig;
use homer::field::nerf::field::Architecture;
use homer::field::nerf::model::NerfModel;
use homer::field::nerf::sampler::SceneNorm;
use homer::homm::{ObjectPrompt, Prompts};
use homer::train::AdamState;
use homer::train::gs::checkpoint::Checkpoint;
use homer::train::gs::densify::DensifyState;
use homer::train::nerf::checkpoint::NerfCheckpoint;
use proptest::prelude::Rng as _;
use proptest::test_runner::{RngAlgorithm, TestRng};

/// Counts the calling thread's live heap bytes and their peak (only while `COUNTING` is set on
/// that thread, so the suite's other tests running beside it do not count).
pub struct CountingAlloc;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

fn note(delta: isize) {
    // `try_with`: the thread-locals may be gone while a thread exits.
    let _ = COUNTING.try_with(|c| {
        if c.get() {
            let _ = LIVE.try_with(|l| {
                let now = l.get() + delta;
                l.set(now);
                let _ = PEAK.try_with(|p| p.set(p.get().max(now)));
            });
        }
    });
}

// SAFETY: every call is forwarded to the system allocator unchanged; the bookkeeping touches
// only const-initialised thread-locals, which never allocate.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size() as isize);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note(-(layout.size() as isize));
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size() as isize);
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size as isize - layout.size() as isize);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// A reader under test: whether it accepted the bytes.
pub type Parse = Box<dyn Fn(&[u8]) -> bool + Send + Sync>;

/// One valid file and the reader for it.
pub struct Target {
    pub name: &'static str,
    pub seed: Vec<u8>,
    /// Parses the bytes: whether the reader accepted them (counted, to show how deep the
    /// inputs reach; an error is as good an outcome as a value, a panic is not).
    pub parse: Parse,
}

/// The readers of one file format.
pub struct Family {
    pub name: &'static str,
    pub targets: Vec<Target>,
    /// Whether the format is text (mutations then also replace numbers inside it).
    pub text: bool,
}

fn target(
    name: &'static str,
    seed: Vec<u8>,
    parse: impl Fn(&[u8]) -> bool + Send + Sync + 'static,
) -> Target {
    Target {
        name,
        seed,
        parse: Box::new(parse),
    }
}

fn text_of(b: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(b)
}

/// The tiny NeRF the seeds are written with (the smallest architecture the unit tests train).
fn tiny_nerf() -> NerfModel {
    let config = NerfConfig {
        levels: 2,
        log2_table: 6,
        max_res: 32,
        hidden: 4,
        color_hidden: 4,
        appearance_dim: 2,
        proposal_levels: 1,
        proposal_log2_table: 4,
        proposal_max_res: vec![16],
        proposal_samples: vec![4],
        field_samples: 4,
        ..NerfConfig::default()
    };
    let arch = Architecture::new(&config, 2).expect("the tiny NeRF configuration is valid");
    let mut rng = rand_pcg::Pcg64::new(1, 2);
    let params = arch.init(&mut rng, 1.0);
    NerfModel {
        config,
        arch,
        norm: SceneNorm {
            rotation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            center: [0.5, -1.0, 2.0],
            scale: 0.25,
        },
        num_images: 2,
        steps: 7,
        params,
    }
}

/// Every family, its seeds written by homer's writers into `dir` and read back as bytes.
pub fn families(dir: &Path) -> Vec<Family> {
    let read = |p: &Path| std::fs::read(p).unwrap_or_else(|e| panic!("seed {}: {e}", p.display()));
    let synth = homer::synth::generate(&homer::synth::SynthConfig {
        views: 3,
        test_views: 0,
        width: 32,
        height: 24,
        objects: 1,
        seed: 5,
        points: 12,
        ..Default::default()
    })
    .expect("a tiny generated scene");
    let bin = dir.join("bin");
    let txt = dir.join("txt");
    homer::scene::write_colmap_binary(&bin, &synth.scene).expect("COLMAP binary seed");
    homer::scene::write_colmap_text(&txt, &synth.scene).expect("COLMAP text seed");
    let llff = dir.join("poses_bounds.npy");
    homer::scene::write_poses_bounds(&llff, &synth.scene).expect("poses_bounds seed");
    let p = |name: &str| dir.join(name);
    let colmap_file = |d: &Path, stem: &str| {
        let f = ["bin", "txt"]
            .iter()
            .map(|ext| d.join(format!("{stem}.{ext}")))
            .find(|f| f.exists())
            .unwrap_or_else(|| panic!("no {stem} under {}", d.display()));
        read(&f)
    };
    use homer::scene::colmap::{binary, text};
    let colmap_binary = Family {
        name: "colmap-binary",
        text: false,
        targets: vec![
            target("cameras.bin", colmap_file(&bin, "cameras"), |b| {
                binary::parse_cameras(Path::new("cameras.bin"), b).is_ok()
            }),
            target("images.bin", colmap_file(&bin, "images"), |b| {
                binary::parse_images(Path::new("images.bin"), b).is_ok()
            }),
            target("points3D.bin", colmap_file(&bin, "points3D"), |b| {
                binary::parse_points3d(Path::new("points3D.bin"), b).is_ok()
            }),
        ],
    };
    let colmap_text = Family {
        name: "colmap-text",
        text: true,
        targets: vec![
            target("cameras.txt", colmap_file(&txt, "cameras"), |b| {
                text::parse_cameras(Path::new("cameras.txt"), &text_of(b)).is_ok()
            }),
            target("images.txt", colmap_file(&txt, "images"), |b| {
                text::parse_images(Path::new("images.txt"), &text_of(b)).is_ok()
            }),
            target("points3D.txt", colmap_file(&txt, "points3D"), |b| {
                text::parse_points3d(Path::new("points3D.txt"), &text_of(b)).is_ok()
            }),
        ],
    };
    let npy = Family {
        name: "poses_bounds.npy",
        text: false,
        targets: vec![target("poses_bounds.npy", read(&llff), |b| {
            homer::scene::llff::parse_poses_bounds(Path::new("poses_bounds.npy"), b).is_ok()
        })],
    };
    // The images it names do not exist: w and h are given, so none is opened.
    let transforms = br#"{"camera_model": "OPENCV", "fl_x": 30.5, "fl_y": 31.0, "cx": 16.0, "cy": 12.0,
 "w": 32, "h": 24, "k1": 0.01, "k2": -0.002, "p1": 0.0, "p2": 0.0,
 "frames": [
  {"file_path": "images/a.png", "transform_matrix": [[1,0,0,0.5],[0,1,0,0],[0,0,1,2],[0,0,0,1]]},
  {"file_path": "images/b.png", "fl_x": 29.0, "transform_matrix": [[0,-1,0,0],[1,0,0,1],[0,0,1,-2],[0,0,0,1]]}
 ]}"#;
    let transforms_dir = dir.join("ns");
    let transforms_path = transforms_dir.join("transforms.json");
    let nerfstudio = Family {
        name: "transforms.json",
        text: true,
        targets: vec![target("transforms.json", transforms.to_vec(), move |b| {
            homer::scene::nerfstudio::parse_transforms(&transforms_path, &text_of(b)).is_ok()
        })],
    };
    let mut rng = rand_pcg::Pcg64::new(3, 4);
    let pts: Vec<[f32; 3]> = (0..5).map(|i| [i as f32, 1.0 - i as f32, 2.0]).collect();
    let splats = from_points(&pts, &[[0.2, 0.4, 0.6]; 5], 0.1, &mut rng);
    let splat_ply = Family {
        name: "splat-ply",
        text: false,
        targets: vec![target(
            "splats.ply",
            homer::field::gs::ply::to_bytes(&splats),
            |b| homer::field::gs::ply::from_bytes(b, Path::new("splats.ply")).is_ok(),
        )],
    };
    let points_path = p("points.ply");
    homer::points::ply::save(
        &pts.iter()
            .map(|&q| (q, [0.1, 0.5, 0.9]))
            .collect::<Vec<_>>(),
        &points_path,
    )
    .expect("points seed");
    let points_ply = Family {
        name: "points-ply",
        text: false,
        targets: vec![target("points.ply", read(&points_path), |b| {
            homer::points::ply::from_bytes(b, Path::new("points.ply")).is_ok()
        })],
    };
    let prompts = Prompts {
        view: "view_000.png".into(),
        objects: vec![
            ObjectPrompt {
                bbox: Some([3.0, 4.0, 20.5, 18.0]),
                polygon: Vec::new(),
                points: vec![[10.0, 11.0]],
            },
            ObjectPrompt {
                bbox: None,
                polygon: vec![[1.0, 1.0], [9.0, 1.0], [5.0, 8.0]],
                points: Vec::new(),
            },
        ],
        keep_points: vec![[2.0, 3.0]],
    };
    let prompt_file = Family {
        name: "prompt-file",
        text: true,
        targets: vec![target(
            "prompts.json",
            prompts.to_json().into_bytes(),
            |b| Prompts::from_json(&text_of(b), "prompts.json").is_ok(),
        )],
    };
    let config_seed =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/default.toml"))
            .unwrap_or_else(|_| "[gs]\nsteps = 100\n[nerf]\nlevels = 4\n".into());
    let config = Family {
        name: "config+set",
        text: true,
        targets: vec![
            target("config.toml", config_seed.into_bytes(), |b| {
                homer::config::from_text::<homer::config::Config>(
                    Path::new("config.toml"),
                    &text_of(b),
                    &[],
                ).is_ok()
            }),
            // `--set` items: one per line of the input.
            target(
                "--set",
                b"gs.steps=300\nnerf.levels=4\ninpaint.method=\"lama\"\nhomm.builtin.threshold=0.5\neval.masks=[1, 2]\n".to_vec(),
                |b| {
                    let items: Vec<String> = text_of(b).lines().map(str::to_string).collect();
                    homer::config::from_text::<homer::config::Config>(
                        Path::new("none.toml"),
                        "",
                        &items,
                    )
                    .is_ok()
                },
            ),
        ],
    };
    let model = tiny_nerf();
    let model_path = p("model");
    model.save(&model_path).expect("NeRF model seed");
    let nerf_model = Family {
        name: "nerf-model",
        text: false,
        targets: vec![target("model", read(&model_path), |b| {
            NerfModel::from_bytes_as(Path::new("model"), b, "model", 0).is_ok()
        })],
    };
    let ck_path = p("nerf-checkpoint.bin");
    let adam = AdamState::zeros(&model.params, model.config.adam_eps);
    NerfCheckpoint { model, adam }
        .save(&ck_path)
        .expect("NeRF checkpoint seed");
    let nerf_checkpoint = Family {
        name: "nerf-checkpoint",
        text: false,
        targets: vec![target("checkpoint.bin", read(&ck_path), |b| {
            NerfCheckpoint::from_bytes(Path::new("checkpoint.bin"), b).is_ok()
        })],
    };
    let gs_path = p("gs-checkpoint.bin");
    let n = splats.len();
    let adam = AdamState::zeros(&splats.data, 1e-15);
    homer::train::gs::checkpoint::save(
        &Checkpoint {
            step: 12,
            planned_steps: 100,
            splats,
            adam,
            densify: DensifyState::new(n),
        },
        &gs_path,
    )
    .expect("splat checkpoint seed");
    let gs_checkpoint = Family {
        name: "gs-checkpoint",
        text: false,
        targets: vec![target("checkpoint.bin", read(&gs_path), |b| {
            homer::train::gs::checkpoint::from_bytes(b, Path::new("checkpoint.bin")).is_ok()
        })],
    };
    vec![
        colmap_binary,
        colmap_text,
        npy,
        nerfstudio,
        splat_ply,
        points_ply,
        prompt_file,
        config,
        nerf_model,
        nerf_checkpoint,
        gs_checkpoint,
    ]
}

/// A small random-number helper over proptest's deterministic generator.
struct Draw(TestRng);

impl Draw {
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.0.next_u64() % n as u64) as usize
        }
    }
    fn byte(&mut self) -> u8 {
        self.0.next_u64() as u8
    }
    fn chance(&mut self, one_in: usize) -> bool {
        self.below(one_in) == 0
    }
}

/// Integers a corrupt header is likely to hold.
const EXTREMES: [u64; 10] = [
    0,
    1,
    u8::MAX as u64,
    i32::MAX as u64,
    u32::MAX as u64,
    1 << 31,
    1_000_000_000,
    1 << 40,
    i64::MAX as u64,
    u64::MAX,
];
/// The same, and other troublesome numbers, as text.
const EXTREME_TEXT: [&str; 16] = [
    "0",
    "18446744073709551615",
    "4611686018427387904",
    "-1",
    "1000000000",
    "4294967296",
    "18446744073709551616",
    "99999999999999999999999",
    "1e308",
    "-1e308",
    "1e-320",
    "NaN",
    "inf",
    "",
    "0.5",
    "-0",
];

/// Replaces one decimal number in `bytes` by an extreme one.
fn replace_number(bytes: &mut Vec<u8>, d: &mut Draw) {
    let len = bytes.len();
    let starts: Vec<usize> = (0..len)
        .filter(|&i| bytes[i].is_ascii_digit() && (i == 0 || !bytes[i - 1].is_ascii_digit()))
        .collect();
    if !starts.is_empty() {
        let s = starts[d.below(starts.len())];
        let mut e = s;
        while e < len && (bytes[e].is_ascii_digit() || bytes[e] == b'.') {
            e += 1;
        }
        let with = EXTREME_TEXT[d.below(EXTREME_TEXT.len())].as_bytes();
        bytes.splice(s..e, with.iter().copied());
    }
}

/// One input for `family`: the target whose reader takes it, and the bytes.
fn mutate(family: &Family, d: &mut Draw) -> (usize, Vec<u8>) {
    let which = d.below(family.targets.len());
    let seed = &family.targets[which].seed;
    if d.chance(8) {
        // Random bytes, half of them behind the seed's first bytes (its magic and header).
        let mut bytes = if d.chance(2) {
            seed[..d.below(seed.len().min(64) + 1)].to_vec()
        } else {
            Vec::new()
        };
        let n = d.below(600);
        bytes.extend((0..n).map(|_| d.byte()));
        return (which, bytes);
    }
    let mut bytes = seed.clone();
    for _ in 0..1 + d.below(4) {
        let len = bytes.len();
        match d.below(8) {
            // Truncation.
            0 => bytes.truncate(d.below(len + 1)),
            // A byte overwritten, inserted or dropped.
            1 if len > 0 => {
                let i = d.below(len);
                match d.below(3) {
                    0 => bytes[i] = d.byte(),
                    1 => bytes.insert(i, d.byte()),
                    _ => {
                        bytes.remove(i);
                    }
                }
            }
            // An extreme little-endian integer over 4 or 8 bytes (a count, a length, an id).
            2 if len >= 8 => {
                let i = d.below(len - 7);
                let v = EXTREMES[d.below(EXTREMES.len())];
                if d.chance(2) {
                    bytes[i..i + 8].copy_from_slice(&v.to_le_bytes());
                } else {
                    bytes[i..i + 4].copy_from_slice(&(v as u32).to_le_bytes());
                }
            }
            // A number in a text file replaced by an extreme one.
            // (Binary formats too: PLY, .npy and the NeRF file have text headers.)
            3 => replace_number(&mut bytes, d),
            // The NeRF file's JSON header changed as text, its length field rewritten to match
            // (a change of length alone would only ever reach the JSON parser's error).
            7 if family.name.starts_with("nerf") && len > 20 => {
                let hlen = u64::from_le_bytes(bytes[12..20].try_into().unwrap_or([0; 8])) as usize;
                if 20 + hlen <= len {
                    let mut json = bytes[20..20 + hlen].to_vec();
                    replace_number(&mut json, d);
                    let data = bytes.split_off(20 + hlen);
                    bytes.truncate(12);
                    bytes.extend_from_slice(&(json.len() as u64).to_le_bytes());
                    bytes.extend_from_slice(&json);
                    bytes.extend_from_slice(&data);
                }
            }
            // A region duplicated (a repeated line, record or tensor) or removed.
            4 if len > 0 => {
                let a = d.below(len);
                let b = (a + 1 + d.below(64)).min(len);
                if d.chance(2) {
                    let chunk = bytes[a..b].to_vec();
                    let at = d.below(len + 1);
                    bytes.splice(at..at, chunk);
                } else {
                    bytes.drain(a..b);
                }
            }
            // Every byte of a short run flipped.
            5 if len > 0 => {
                let a = d.below(len);
                for b in &mut bytes[a..(a + 1 + d.below(16)).min(len)] {
                    *b ^= 0xff;
                }
            }
            // Bytes appended.
            _ => {
                let n = d.below(32);
                bytes.extend((0..n).map(|_| d.byte()));
            }
        }
    }
    (which, bytes)
}

/// What a run of one family found.
#[derive(Debug)]
pub struct Outcome {
    pub family: &'static str,
    pub inputs: u64,
    /// Inputs the reader accepted.
    pub accepted: u64,
    pub elapsed: Duration,
    pub panics: u64,
    /// Where the first panicking input was saved, and its message.
    pub first_panic: Option<(PathBuf, String)>,
    pub slowest: Duration,
    /// The most heap bytes one input had live beyond the input itself, and that input's size.
    pub peak_alloc: usize,
    pub peak_alloc_input: usize,
    /// Inputs over the allocation bound (the first saved).
    pub over_alloc: u64,
    pub first_over_alloc: Option<PathBuf>,
}

impl Outcome {
    pub fn ok(&self) -> bool {
        self.panics == 0 && self.over_alloc == 0
    }
    pub fn line(&self) -> String {
        format!(
            "fuzz {:<17} {:>9} inputs ({} accepted) in {:>7.1} s ({:>7.0}/s): {} panics, slowest {:.2} ms, \
             peak heap {} KiB (input {} B), {} over the heap bound",
            self.family,
            self.inputs,
            self.accepted,
            self.elapsed.as_secs_f64(),
            self.inputs as f64 / self.elapsed.as_secs_f64().max(1e-9),
            self.panics,
            self.slowest.as_secs_f64() * 1e3,
            self.peak_alloc / 1024,
            self.peak_alloc_input,
            self.over_alloc
        )
    }
}

/// The heap one input may use: a multiple of its size (the decoded values may be wider than
/// their bytes, e.g. a u8 property becomes f32 in every splat group) plus a fixed allowance for
/// the parsers' own tables (the configuration's defaults, serde's buffers).
pub fn heap_bound(input_len: usize) -> usize {
    64 * input_len + (8 << 20)
}

thread_local! {
    static LAST_PANIC: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
}

/// Installs (once) a panic hook that records the message of a panic on a fuzzing thread
/// instead of printing it, and leaves other threads' panics to the previous hook.
fn quiet_panics_while_fuzzing() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if COUNTING.try_with(Cell::get).unwrap_or(false) {
                let _ = LAST_PANIC.try_with(|m| *m.borrow_mut() = info.to_string());
            } else {
                previous(info);
            }
        }));
    });
}

/// Runs `count` inputs of `family` (or until `budget` has passed) from `seed`; inputs that
/// panic or allocate past [`heap_bound`] are saved under `save_dir`. An input running past
/// `limit` is saved and the process exits with status 3 (see the module header).
pub fn run(
    family: &Family,
    count: u64,
    budget: Duration,
    seed: u64,
    limit: Duration,
    save_dir: &Path,
) -> Outcome {
    quiet_panics_while_fuzzing();
    let mut seed_bytes = [0u8; 32];
    seed_bytes[..8].copy_from_slice(&seed.to_le_bytes());
    seed_bytes[8..16].copy_from_slice(&(family.name.len() as u64).to_le_bytes());
    for (i, b) in family.name.bytes().enumerate() {
        seed_bytes[16 + i % 16] ^= b;
    }
    let mut draw = Draw(TestRng::from_seed(RngAlgorithm::ChaCha, &seed_bytes));
    // The watchdog: the start of the input in progress (ms since `origin`, 0 = none) and a copy
    // of it to save if it never ends.
    let origin = Instant::now();
    let started = Arc::new(AtomicU64::new(0));
    let current: Arc<Mutex<Vec<u8>>> = Arc::default();
    let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let watchdog = {
        let (started, current, done) = (started.clone(), current.clone(), done.clone());
        let hang_file = save_dir.join(format!("{}-hang.bin", family.name));
        let name = family.name;
        std::thread::spawn(move || {
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(50));
                let s = started.load(Ordering::Relaxed);
                if s != 0 && origin.elapsed().as_millis() as u64 > s + limit.as_millis() as u64 {
                    let bytes = current.lock().map(|b| b.clone()).unwrap_or_default();
                    let _ = std::fs::create_dir_all(hang_file.parent().unwrap_or(Path::new(".")));
                    let _ = std::fs::write(&hang_file, &bytes);
                    eprintln!(
                        "fuzz {name}: an input ran past {limit:?}; saved to {}",
                        hang_file.display()
                    );
                    std::process::exit(3);
                }
            }
        })
    };
    let mut out = Outcome {
        family: family.name,
        inputs: 0,
        accepted: 0,
        elapsed: Duration::ZERO,
        panics: 0,
        first_panic: None,
        slowest: Duration::ZERO,
        peak_alloc: 0,
        peak_alloc_input: 0,
        over_alloc: 0,
        first_over_alloc: None,
    };
    let save = |kind: &str, which: &str, bytes: &[u8]| {
        let path = save_dir.join(format!(
            "{}-{kind}-{}.bin",
            family.name,
            which.replace(['/', '-'], "_")
        ));
        let _ = std::fs::create_dir_all(save_dir);
        let _ = std::fs::write(&path, bytes);
        path
    };
    let t0 = Instant::now();
    while out.inputs < count && t0.elapsed() < budget {
        let (which, bytes) = mutate(family, &mut draw);
        let t = &family.targets[which];
        if let Ok(mut c) = current.lock() {
            c.clear();
            c.extend_from_slice(&bytes);
        }
        started.store(origin.elapsed().as_millis() as u64 + 1, Ordering::Relaxed);
        LIVE.with(|l| l.set(0));
        PEAK.with(|p| p.set(0));
        COUNTING.with(|c| c.set(true));
        let start = Instant::now();
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (t.parse)(&bytes)));
        let took = start.elapsed();
        COUNTING.with(|c| c.set(false));
        started.store(0, Ordering::Relaxed);
        let peak = PEAK.with(Cell::get).max(0) as usize;
        out.inputs += 1;
        out.slowest = out.slowest.max(took);
        if peak > out.peak_alloc {
            out.peak_alloc = peak;
            out.peak_alloc_input = bytes.len();
        }
        match result {
            Ok(accepted) => out.accepted += u64::from(accepted),
            Err(_) => {
                out.panics += 1;
                if out.first_panic.is_none() {
                    let message = LAST_PANIC.with(|m| m.borrow().clone());
                    out.first_panic = Some((save("panic", t.name, &bytes), message));
                }
            }
        }
        if peak > heap_bound(bytes.len()) {
            out.over_alloc += 1;
            if out.first_over_alloc.is_none() {
                out.first_over_alloc = Some(save("alloc", t.name, &bytes));
            }
        }
    }
    out.elapsed = t0.elapsed();
    done.store(true, Ordering::Relaxed);
    let _ = watchdog.join();
    out
}
