//! Time to encode a camera-path video at SPIn-NeRF's render size: 60 frames at 1008×567 (padded
//! to 1008×568), H.264 in MP4 through `homer::video`, at 30 fps. The frames are views of a
//! generated scene (textured walls and floor, a camera moving along a path), so the encoder
//! sees the kind of detail and motion a render has. Prints the encoding time per frame (RGB to
//! YUV, H.264, excluding making the frames) and the file size.
//!
//! Run: `cargo bench --profile dev --bench video_encode`; `VIDEO_BENCH_FRAMES=N` for another count.

use std::time::Instant;

use homer::synth::{SynthConfig, generate};
use homer::video::VideoWriter;

fn main() {
    let n: u32 = std::env::var("VIDEO_BENCH_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(60);
    let scene = generate(&SynthConfig {
        views: n,
        test_views: 0,
        width: 1008,
        height: 567,
        objects: 1,
        points: 0,
        ..SynthConfig::default()
    })
    .expect("generating the frames");
    let frames: Vec<_> = scene.views.iter().map(|v| v.image.clone()).collect();
    let dir = tempfile::tempdir().expect("a temporary folder");
    let path = dir.path().join("bench.mp4");
    let t = Instant::now();
    let mut writer = VideoWriter::create(&path, 30.0).expect("creating the video");
    for f in &frames {
        writer.push(f).expect("encoding");
    }
    let info = writer.finish().expect("writing the video");
    let wall = t.elapsed().as_secs_f64();
    println!(
        "{} frames {}×{} (coded {}×{}): {:.1} ms a frame encoding ({:.1} ms with the MP4 write), \
         {:.0} KB a frame, {:.2} MB in all",
        info.frames,
        frames[0].width(),
        frames[0].height(),
        info.width,
        info.height,
        1000.0 * info.encode_seconds / f64::from(n),
        1000.0 * wall / f64::from(n),
        info.bytes as f64 / 1e3 / f64::from(n),
        info.bytes as f64 / 1e6
    );
}
