//! The long fuzz run of `scripts/fuzz.sh`: every reader family in turn, a million inputs each
//! by default (harness: `tests/fuzz_util`). Arguments: `[inputs per family] [seconds per
//! family] [seed] [families, comma-separated]`. Inputs that panic or allocate past the bound
//! are saved under `target/fuzz-found/`; an input slower than 1 s ends the run (status 3).

#[path = "../tests/fuzz_util/mod.rs"]
mod fuzz_util;

use std::time::Duration;

#[global_allocator]
static ALLOC: fuzz_util::CountingAlloc = fuzz_util::CountingAlloc;

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let count: u64 = args
        .first()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1_000_000);
    let budget = Duration::from_secs(args.get(1).and_then(|v| v.parse().ok()).unwrap_or(600));
    let seed: u64 = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(1);
    let only: Option<Vec<String>> = args
        .get(3)
        .map(|v| v.split(',').map(str::to_string).collect());
    let dir = tempfile::tempdir().expect("a temporary folder for the seeds");
    let save_dir = std::env::var_os("HOMER_FUZZ_FOUND")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::PathBuf::from("target/fuzz-found"));
    let mut all_ok = true;
    let mut total = 0;
    let t0 = std::time::Instant::now();
    for family in fuzz_util::families(dir.path()) {
        if only
            .as_ref()
            .is_some_and(|o| !o.iter().any(|n| n == family.name))
        {
            continue;
        }
        let out = fuzz_util::run(
            &family,
            count,
            budget,
            seed,
            Duration::from_secs(1),
            &save_dir,
        );
        println!("{}", out.line());
        if let Some((path, message)) = &out.first_panic {
            println!("  first panic saved to {}: {message}", path.display());
        }
        if let Some(path) = &out.first_over_alloc {
            println!(
                "  first input over the heap bound saved to {}",
                path.display()
            );
        }
        all_ok &= out.ok();
        total += out.inputs;
    }
    println!(
        "fuzz: {total} inputs in {:.0} s (seed {seed}): {}",
        t0.elapsed().as_secs_f64(),
        if all_ok {
            "no panic, no input over the heap bound"
        } else {
            "FAILURES above"
        }
    );
    if !all_ok {
        std::process::exit(1);
    }
}
