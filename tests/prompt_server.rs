//! `homer::serve` over real HTTP on 127.0.0.1 (port 0) with a generated scene: every endpoint's
//! contract, bad input answered with a clear 4xx and a message (never a panic, never a file from
//! outside the output folder), the overlay equal to HoMM's own source-view masks, and jobs run
//! off the request threads, one at a time; and the server under load and abuse (the short form
//! of `scripts/load_prompt_server.sh`).

mod prompt_util;

use std::net::SocketAddr;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use homer::homm::{HommConfig, Prompts, propagate_masks};
use homer::image::{Mask, RgbImage};
use homer::models::matcher_builtin::BuiltinMatcher;
use homer::models::segment_builtin::BuiltinSegmenter;
use homer::serve::{
    JobProgress, Listener, Models, RemoveOutcome, Remover, ServeOptions, Workspace,
    WorkspaceOptions, rle_decode,
};
use prompt_util::{get, post_json, q, request, send, wait_job};

/// What the test remover does: wait for the gate then succeed, fail, or panic.
#[derive(Default)]
struct Control {
    mode: AtomicU8,
    gate: Mutex<bool>,
    opened: Condvar,
}

struct TestRemover(Arc<Control>);

impl Remover for TestRemover {
    fn remove(
        &self,
        images: &[RgbImage],
        names: &[String],
        _geometry: Option<&homer::inpaint::FillGeometry>,
        _prompts: &Prompts,
        out: &Path,
        progress: &JobProgress,
    ) -> Result<RemoveOutcome, Box<dyn std::error::Error + Send + Sync>> {
        progress.phase("waiting for the test");
        progress.steps(1, 2);
        let c = &self.0;
        let mut open = c.gate.lock().unwrap();
        while !*open {
            let (g, timeout) = c
                .opened
                .wait_timeout(open, Duration::from_secs(30))
                .unwrap();
            open = g;
            if timeout.timed_out() {
                return Err("the test never opened the gate".into());
            }
        }
        drop(open); // before a deliberate panic, so it does not poison the test's gate
        match c.mode.load(Ordering::SeqCst) {
            1 => return Err(std::io::Error::other("inpainter exploded").into()),
            2 => panic!("remover panicked on purpose"),
            _ => {}
        }
        let mut inpainted = Vec::new();
        for (name, image) in names.iter().zip(images) {
            let rel = Path::new("inpainted").join(name);
            homer::image::save_rgb(image, &out.join(&rel))?;
            inpainted.push((name.clone(), rel));
        }
        std::fs::write(out.join("report.json"), "{\"command\": \"remove\"}")?;
        Ok(RemoveOutcome {
            inpainted,
            report: Some("report.json".into()),
            // As a removal that trained would say (the page shows the `homer view` command).
            model: Some(Path::new("train").join("model.spz")),
            message: format!("{} views", names.len()),
        })
    }
}

struct Running {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    control: Arc<Control>,
    names: Vec<String>,
    images: Vec<RgbImage>,
    _dir: tempfile::TempDir,
    out: std::path::PathBuf,
    synth: homer::synth::SynthScene,
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        *self.control.gate.lock().unwrap() = true;
        self.control.opened.notify_all();
        if let Some(t) = self.thread.take() {
            t.join().unwrap();
        }
    }
}

fn start() -> Running {
    start_with(ServeOptions::default())
}

fn start_with(options: ServeOptions) -> Running {
    let dir = tempfile::tempdir().unwrap();
    let scene_dir = dir.path().join("scene");
    let synth = prompt_util::scene(&scene_dir, 256, 192);
    let out = dir.path().join("out");
    // A file beside the output folder that must never be served.
    std::fs::write(dir.path().join("secret.txt"), "SECRET").unwrap();
    let ws = Workspace::load(&scene_dir, &out, &WorkspaceOptions::default()).unwrap();
    let (names, images) = (ws.names.clone(), ws.images.clone());
    let control = Arc::new(Control::default());
    let homm = HommConfig::default();
    let models = Models {
        segmenter: Box::new(BuiltinSegmenter::new(homm.builtin.clone())),
        matcher: Box::new(BuiltinMatcher::new(homm.builtin_matcher.clone())),
        homm,
        remover: Box::new(TestRemover(control.clone())),
    };
    let listener = Listener::bind("127.0.0.1", 0).unwrap();
    let addr = listener.local_addr();
    assert!(addr.ip().is_loopback() && addr.port() != 0);
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let thread =
        std::thread::spawn(move || homer::serve::serve(&listener, &ws, &models, &options, &s));
    Running {
        addr,
        stop,
        thread: Some(thread),
        control,
        names,
        images,
        out,
        _dir: dir,
        synth,
    }
}

fn reference_models() -> (HommConfig, BuiltinSegmenter, BuiltinMatcher) {
    let homm = HommConfig::default();
    let seg = BuiltinSegmenter::new(homm.builtin.clone());
    let mat = BuiltinMatcher::new(homm.builtin_matcher.clone());
    (homm, seg, mat)
}

fn decode_object(res: &serde_json::Value, k: usize) -> Mask {
    let runs: Vec<u32> = serde_json::from_value(res["objects"][k]["rle"].clone()).unwrap();
    rle_decode(
        res["width"].as_u64().unwrap() as u32,
        res["height"].as_u64().unwrap() as u32,
        &runs,
    )
    .unwrap()
}

#[test]
fn endpoints_answer_their_contract_and_refuse_bad_input() {
    let r = start();
    let a = r.addr;
    let prompts = prompt_util::prompts_for(&r.synth);
    let body = serde_json::to_string(&prompts).unwrap();

    // The page and its assets.
    let page = get(a, "/");
    assert_eq!(page.status, 200);
    assert!(
        page.header("Content-Type")
            .unwrap()
            .starts_with("text/html")
    );
    assert!(page.text().contains("/app.js"));
    assert!(get(a, "/app.js").text().contains("/api/segment"));
    assert_eq!(get(a, "/app.css").status, 200);

    // The scene: training views only (the scene has a split), sizes, models.
    let scene = get(a, "/api/scene").json();
    let views = scene["views"].as_array().unwrap();
    assert_eq!(views.len(), 5);
    assert_eq!(views[0]["name"], r.names[0].as_str());
    assert_eq!(
        (views[0]["width"].as_u64(), views[0]["height"].as_u64()),
        (Some(256), Some(192))
    );
    assert_eq!(scene["segmenter"], "builtin-graphcut");
    assert!(scene["prompts"].is_null());

    // Views by name: thumbnail and full image as JPEG, of the right size.
    let thumb = get(a, &format!("/api/thumb?view={}", q(&r.names[1])));
    assert_eq!(
        (thumb.status, thumb.header("Content-Type")),
        (200, Some("image/jpeg"))
    );
    let full = get(a, &format!("/api/image?view={}", q(&r.names[1])));
    let decoded = image::load_from_memory(&full.body).unwrap();
    assert_eq!((decoded.width(), decoded.height()), (256, 192));

    // Prepare caches: the second time is free.
    let prep = format!("{{\"view\": \"{}\"}}", prompts.view);
    let first = post_json(a, "/api/prepare", &prep).json();
    assert_eq!(first["cached"], false);
    assert_eq!(post_json(a, "/api/prepare", &prep).json()["cached"], true);

    // The overlay is exactly HoMM's source-view result for the same prompts.
    let seg = post_json(a, "/api/segment", &body);
    assert_eq!(seg.status, 200, "{}", seg.text());
    let seg = seg.json();
    assert_eq!(seg["timing"]["cached"], true);
    let overlay = decode_object(&seg, 0);
    let v = r.names.iter().position(|n| *n == prompts.view).unwrap();
    let (homm, s, m) = reference_models();
    let reference = propagate_masks(
        std::slice::from_ref(&r.images[v]),
        std::slice::from_ref(&r.names[v]),
        &prompts,
        &m,
        &s,
        &homm,
    )
    .unwrap();
    assert_eq!(overlay, reference.object_masks[0][0]);
    let truth = &r
        .synth
        .views
        .iter()
        .find(|x| x.name == prompts.view)
        .unwrap()
        .object_masks[0];
    assert!(overlay.iou(truth) > 0.8, "IoU {}", overlay.iou(truth));
    assert_eq!(seg["objects"][0]["pixels"], overlay.count());

    // Two objects and a keep point: one mask each, again exactly HoMM's (the second object's
    // point is a negative for the first, as in propagation).
    let mut two = prompts.clone();
    two.objects.push(homer::homm::ObjectPrompt {
        bbox: Some([2.0, 2.0, 60.0, 40.0]),
        polygon: Vec::new(),
        points: vec![[30.5, 20.5]],
    });
    two.keep_points.push([250.5, 180.5]);
    let seg2 = post_json(a, "/api/segment", &serde_json::to_string(&two).unwrap()).json();
    assert_eq!(seg2["objects"].as_array().unwrap().len(), 2);
    let reference2 = propagate_masks(
        std::slice::from_ref(&r.images[v]),
        std::slice::from_ref(&r.names[v]),
        &two,
        &m,
        &s,
        &homm,
    )
    .unwrap();
    for k in 0..2 {
        assert_eq!(
            decode_object(&seg2, k),
            reference2.object_masks[0][k],
            "object {k}"
        );
    }

    // Bad input: each a 4xx with a message that says what is wrong.
    let mut other_view = prompts.clone();
    other_view.view = "no_such_view.png".into();
    let mut outside = prompts.clone();
    outside.objects[0].points.push([900.0, 10.0]);
    let mut inverted = prompts.clone();
    inverted.objects[0].bbox = Some([50.0, 50.0, 10.0, 60.0]);
    let cases: Vec<(Resp, u16, &str)> = vec![
        (
            post_json(
                a,
                "/api/segment",
                &serde_json::to_string(&other_view).unwrap(),
            ),
            404,
            "no_such_view.png",
        ),
        (
            post_json(a, "/api/segment", &serde_json::to_string(&outside).unwrap()),
            400,
            "objects[0].points",
        ),
        (
            post_json(
                a,
                "/api/segment",
                &serde_json::to_string(&inverted).unwrap(),
            ),
            400,
            "objects[0].box",
        ),
        (
            post_json(a, "/api/segment", "{\"view\": \"x\", \"objects\": [}"),
            400,
            "malformed JSON",
        ),
        (
            post_json(a, "/api/segment", "[1, 2]"),
            400,
            "malformed JSON",
        ),
        (
            post_json(
                a,
                "/api/segment",
                &format!(
                    "{{\"view\": \"{}\", \"objects\": [{{\"pointz\": [[1,1]]}}]}}",
                    prompts.view
                ),
            ),
            400,
            "pointz",
        ),
        (
            post_json(
                a,
                "/api/segment",
                &format!("{{\"view\": \"{}\", \"objects\": []}}", prompts.view),
            ),
            400,
            "objects",
        ),
        (
            post_json(a, "/api/prepare", "{\"view\": \"../secret.txt\"}"),
            404,
            "../secret.txt",
        ),
        (
            request(
                a,
                "POST",
                "/api/segment",
                Some("text/plain"),
                body.as_bytes(),
            ),
            415,
            "Content-Type",
        ),
        (
            request(a, "POST", "/api/segment", None, body.as_bytes()),
            415,
            "application/json",
        ),
        (get(a, "/api/segment"), 405, "POST"),
        (post_json(a, "/api/scene", "{}"), 405, "GET"),
        (
            request(a, "DELETE", "/api/prompts", None, b""),
            405,
            "GET, POST",
        ),
        (get(a, "/api/nothing"), 404, "/api/nothing"),
        (get(a, "/../secret.txt"), 404, "no such page"),
        (get(a, "/api/thumb"), 400, "view"),
        (
            get(a, "/api/thumb?view=..%2Fsecret.txt"),
            404,
            "not one of the scene's",
        ),
        (get(a, "/api/image?view=%zz"), 400, "percent"),
        (get(a, "/api/mask?view=x"), 404, "x"),
        (
            get(a, &format!("/api/mask?view={}", q(&r.names[0]))),
            404,
            "Propagate",
        ),
        (get(a, "/api/propagation"), 404, "Propagate"),
        (get(a, "/api/prompts"), 404, "Save"),
        (get(a, "/out/../secret.txt"), 400, ".."),
        (get(a, "/out/%2e%2e/secret.txt"), 400, ".."),
        (get(a, "/out/inpainted/%2E%2E/%2E%2E/secret.txt"), 400, ".."),
        (get(a, "/out//etc/passwd"), 400, "relative"),
        (get(a, "/out/..%5Csecret.txt"), 400, "backslash"),
        (get(a, "/out/nothing.png"), 404, "nothing.png"),
        (
            post_json(a, "/api/prompts/check", "{\"view\": 3}"),
            400,
            "loaded file",
        ),
        (post_json(a, "/api/remove", "{"), 400, "malformed"),
        (
            post_json(
                a,
                "/api/propagate",
                &serde_json::to_string(&other_view).unwrap(),
            ),
            404,
            "not one of",
        ),
    ];
    for (i, (resp, status, needle)) in cases.iter().enumerate() {
        assert_eq!(resp.status, *status, "case {i}: {}", resp.text());
        let msg = resp.error();
        assert!(
            msg.contains(needle),
            "case {i}: `{msg}` should mention `{needle}`"
        );
        assert!(!resp.text().contains("SECRET"));
    }
    // Raw targets a browser would normalise, and a path escaping through a link.
    for raw in [
        "GET /out/../secret.txt HTTP/1.1\r\n",
        "GET /out/./../secret.txt HTTP/1.1\r\n",
        "GET /out/../../../../../../etc/passwd HTTP/1.1\r\n",
    ] {
        let resp = send(
            a,
            format!("{raw}Host: {a}\r\nConnection: close\r\n\r\n").as_bytes(),
        );
        assert_eq!(resp.status, 400, "{raw}: {}", resp.text());
        assert!(!resp.text().contains("SECRET") && !resp.text().contains("root:"));
    }
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(r._dir.path().join("secret.txt"), r.out.join("link.txt"))
            .unwrap();
        let resp = get(a, "/out/link.txt");
        assert_eq!(resp.status, 403, "{}", resp.text());
        assert!(!resp.text().contains("SECRET"));
    }
    // Requests the connection layer refuses: not HTTP, chunked bodies, oversized headers.
    let garbage = send(a, b"hello there\r\n\r\n");
    assert_eq!(garbage.status, 400, "{}", garbage.text());
    assert!(garbage.error().contains("malformed request"));
    let chunked = send(
        a,
        format!(
            "POST /api/segment HTTP/1.1\r\nHost: {a}\r\nContent-Type: application/json\r\n\
             Transfer-Encoding: chunked\r\nConnection: close\r\n\r\n2\r\n{{}}\r\n0\r\n\r\n"
        )
        .as_bytes(),
    );
    assert_eq!(chunked.status, 411, "{}", chunked.text());
    let long = format!(
        "GET /api/scene HTTP/1.1\r\nHost: {a}\r\nX-Long: {}\r\nConnection: close\r\n\r\n",
        "x".repeat(40_000)
    );
    assert_eq!(send(a, long.as_bytes()).status, 431);
    let bad_length = send(
        a,
        format!("POST /api/segment HTTP/1.1\r\nHost: {a}\r\nContent-Length: lots\r\n\r\n")
            .as_bytes(),
    );
    assert_eq!(bad_length.status, 400);
    assert!(bad_length.error().contains("Content-Length"));

    // Too large a body; a request for another host name (DNS rebinding).
    let huge = vec![b' '; (1 << 20) + 10];
    let resp = request(a, "POST", "/api/segment", Some("application/json"), &huge);
    assert_eq!(resp.status, 413, "{}", resp.text());
    let resp = send(
        a,
        b"GET /api/scene HTTP/1.1\r\nHost: evil.example:80\r\nConnection: close\r\n\r\n",
    );
    assert_eq!(resp.status, 403);
    assert!(resp.error().contains("evil.example"));

    // Save writes the prompt file the other commands read; the page can load it back.
    let saved = post_json(a, "/api/prompts", &body);
    assert_eq!(saved.status, 200, "{}", saved.text());
    assert_eq!(Prompts::load(&r.out.join("prompts.json")).unwrap(), prompts);
    let loaded: Prompts = serde_json::from_value(get(a, "/api/prompts").json()).unwrap();
    assert_eq!(loaded, prompts);
    assert_eq!(
        get(a, "/api/scene").json()["prompts"]["view"],
        prompts.view.as_str()
    );
    let served = get(a, "/out/prompts.json");
    assert_eq!(
        Prompts::from_json(&served.text(), "served").unwrap(),
        prompts
    );
    let bad_save = post_json(a, "/api/prompts", &serde_json::to_string(&outside).unwrap());
    assert_eq!(bad_save.status, 400);
    assert_eq!(
        Prompts::load(&r.out.join("prompts.json")).unwrap(),
        prompts,
        "a bad save keeps the file"
    );
    // A file opened in the page is checked against the scene, not only parsed.
    let checked = post_json(a, "/api/prompts/check", &prompts.to_json());
    assert_eq!(
        serde_json::from_value::<Prompts>(checked.json()).unwrap(),
        prompts
    );
    let wrong = post_json(a, "/api/prompts/check", &outside.to_json());
    assert_eq!(wrong.status, 400);

    // After all that the server still answers.
    assert_eq!(get(a, "/api/job").json()["state"], "idle");
}

use prompt_util::Resp;

#[test]
fn jobs_run_off_the_request_threads_one_at_a_time() {
    let r = start();
    let a = r.addr;
    let prompts = prompt_util::prompts_for(&r.synth);
    let body = serde_json::to_string(&prompts).unwrap();

    // Propagation: 202, then the masks equal HoMM run directly on the same views.
    let started = post_json(a, "/api/propagate", &body);
    assert_eq!(started.status, 202, "{}", started.text());
    let id = started.json()["job"].as_u64().unwrap();
    let job = wait_job(a, id, Duration::from_secs(120));
    assert_eq!(job["state"], "done", "{job}");
    let summary = get(a, "/api/propagation").json();
    assert_eq!(summary["views"].as_array().unwrap().len(), r.names.len());
    assert_eq!(summary["source"], prompts.view.as_str());
    assert_eq!(summary["prompts"]["view"], prompts.view.as_str());
    // The masks were checked by the cameras, as `homer masks` checks them: the object's plane,
    // agreed on by the views (the generated scene's masks all agree, so none is replaced).
    let planes = summary["posed"].as_array().expect("the check's planes");
    assert_eq!(planes.len(), 1, "{summary}");
    assert!(planes[0]["depth"].as_f64().unwrap() > 0.0, "{summary}");
    assert!(
        planes[0]["support_iou"].as_f64().unwrap() >= 0.5,
        "{summary}"
    );
    let (homm, s, m) = reference_models();
    let reference = propagate_masks(&r.images, &r.names, &prompts, &m, &s, &homm).unwrap();
    for (v, name) in r.names.iter().enumerate() {
        let png = get(a, &format!("/api/mask?view={}&kind=png", q(name)));
        assert_eq!(png.header("Content-Type"), Some("image/png"));
        let mask = Mask::from_gray(&image::load_from_memory(&png.body).unwrap().to_luma8());
        assert_eq!(mask, reference.union_masks[v], "view {name}");
        assert_eq!(summary["views"][v]["pixels"], mask.count());
        let thumb = get(a, &format!("/api/mask?view={}", q(name)));
        assert_eq!(
            (thumb.status, thumb.header("Content-Type")),
            (200, Some("image/jpeg"))
        );
    }
    let obj = get(
        a,
        &format!("/api/mask?view={}&kind=png&object=0", q(&r.names[0])),
    );
    assert_eq!(obj.status, 200);
    assert_eq!(
        get(a, &format!("/api/mask?view={}&object=5", q(&r.names[0]))).status,
        404
    );
    assert_eq!(
        get(a, &format!("/api/mask?view={}&kind=gif", q(&r.names[0]))).status,
        400
    );

    // A removal waits on the gate: a second job is refused as busy, the page keeps answering.
    let started = post_json(a, "/api/remove", &body);
    assert_eq!(started.status, 202, "{}", started.text());
    let id = started.json()["job"].as_u64().unwrap();
    let busy = post_json(a, "/api/remove", &body);
    assert_eq!(busy.status, 409);
    assert!(
        busy.error().contains("busy") && busy.error().contains("remove"),
        "{}",
        busy.error()
    );
    assert_eq!(post_json(a, "/api/propagate", &body).status, 409);
    let seg = post_json(a, "/api/segment", &body);
    assert_eq!(seg.status, 200, "segmenting goes on during a job");
    // The job reports its phase and steps.
    let job = loop {
        let j = get(a, "/api/job").json();
        if j["phase"] == "waiting for the test" {
            break j;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(
        (
            job["state"].as_str(),
            job["done"].as_u64(),
            job["total"].as_u64()
        ),
        (Some("running"), Some(1), Some(2))
    );
    assert_eq!(job["kind"], "remove");
    *r.control.gate.lock().unwrap() = true;
    r.control.opened.notify_all();
    let job = wait_job(a, id, Duration::from_secs(30));
    assert_eq!(job["state"], "done", "{job}");
    let result = &job["result"];
    assert_eq!(result["report"], "report.json");
    assert_eq!(result["model"], "train/model.spz");
    let view = result["view_command"].as_str().unwrap();
    let model = r.out.join("train/model.spz");
    assert!(
        view.starts_with("homer view ")
            && view.contains(model.to_str().unwrap())
            && view.contains(" --scene "),
        "{view}"
    );
    assert!(result["train_command"].is_null());
    let first = &result["inpainted"][0];
    let after = get(a, &format!("/out/{}", first["path"].as_str().unwrap()));
    assert_eq!(
        (after.status, after.header("Content-Type")),
        (200, Some("image/png"))
    );
    assert_eq!(get(a, "/out/report.json").json()["command"], "remove");

    // A failing removal and a panicking one: the job says so, the server goes on.
    for (mode, needle) in [
        (1u8, "inpainter exploded"),
        (2, "remover panicked on purpose"),
    ] {
        r.control.mode.store(mode, Ordering::SeqCst);
        let started = post_json(a, "/api/remove", &body);
        assert_eq!(started.status, 202);
        let job = wait_job(
            a,
            started.json()["job"].as_u64().unwrap(),
            Duration::from_secs(30),
        );
        assert_eq!(job["state"], "failed");
        assert!(job["error"].as_str().unwrap().contains(needle), "{job}");
    }
    assert_eq!(get(a, "/api/scene").status, 200);
}

/// Issue 28's short form of `scripts/load_prompt_server.sh`: 50 clients for 3 s on the
/// thumbnail and overlay (`/api/segment`) endpoints get only 200s (or a clear 503), while a
/// client sending a byte a second is cut off with 408 at the deadline without delaying them, a
/// body over the limit is refused with 413 before it is sent, and clients that disconnect before
/// or during their reply leave the server answering.
#[test]
fn load_slow_clients_oversize_bodies_and_disconnects() {
    use std::io::{Read, Write};
    let options = ServeOptions {
        request_deadline: Duration::from_secs(3),
        ..ServeOptions::default()
    };
    let max_body = options.max_body;
    let r = start_with(options);
    let a = r.addr;
    let body = serde_json::to_string(&prompt_util::prompts_for(&r.synth)).unwrap();
    assert_eq!(post_json(a, "/api/segment", &body).status, 200);
    let thumb = format!("/api/thumb?view={}", q(&r.names[0]));

    // The slow client: a request head at one byte a second.
    let slow = std::thread::spawn(move || {
        let mut s = std::net::TcpStream::connect(a).unwrap();
        // Waiting a second for a reply between bytes is the client's pace.
        s.set_read_timeout(Some(Duration::from_secs(1))).unwrap();
        let t0 = std::time::Instant::now();
        let mut reply = Vec::new();
        let mut buf = [0u8; 4096];
        for b in format!("GET /api/scene HTTP/1.1\r\nHost: {a}\r\n\r\n").bytes() {
            if s.write_all(&[b]).is_err() || t0.elapsed() > Duration::from_secs(8) {
                break;
            }
            match s.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    reply.extend_from_slice(&buf[..n]);
                    break;
                }
                Err(_) => {} // nothing yet
            }
        }
        let took = t0.elapsed();
        let _ = s.read_to_end(&mut reply);
        (String::from_utf8_lossy(&reply).into_owned(), took)
    });

    let until = std::time::Instant::now() + Duration::from_secs(3);
    let clients: Vec<_> = (0..50)
        .map(|i| {
            let (thumb, body) = (thumb.clone(), body.clone());
            std::thread::spawn(move || {
                let (mut ok, mut busy, mut slowest) = (0u32, 0u32, Duration::ZERO);
                while std::time::Instant::now() < until {
                    let t = std::time::Instant::now();
                    let resp = if i % 2 == 0 {
                        get(a, &thumb)
                    } else {
                        post_json(a, "/api/segment", &body)
                    };
                    slowest = slowest.max(t.elapsed());
                    match resp.status {
                        200 => ok += 1,
                        503 => {
                            assert!(resp.error().contains("busy"), "{}", resp.text());
                            busy += 1;
                        }
                        other => panic!("status {other}: {}", resp.text()),
                    }
                }
                (ok, busy, slowest)
            })
        })
        .collect();

    // Abuse beside the load: a body over the limit (refused before it is sent), a client that
    // closes before sending anything, one that reads a few bytes of a full-size image and goes.
    let mut s = std::net::TcpStream::connect(a).unwrap();
    s.write_all(
        format!(
            "POST /api/segment HTTP/1.1\r\nHost: {a}\r\nContent-Type: application/json\r\n\
             Content-Length: {}\r\n\r\n",
            max_body + 1
        )
        .as_bytes(),
    )
    .unwrap();
    let mut head = String::new();
    s.read_to_string(&mut head).unwrap();
    assert!(head.starts_with("HTTP/1.1 413"), "{head}");
    assert!(
        head.contains(&format!("limit of {max_body} bytes")),
        "{head}"
    );
    drop(std::net::TcpStream::connect(a).unwrap());
    for _ in 0..5 {
        let mut s = std::net::TcpStream::connect(a).unwrap();
        let path = format!("/api/image?view={}", q(&r.names[1]));
        s.write_all(format!("GET {path} HTTP/1.1\r\nHost: {a}\r\n\r\n").as_bytes())
            .unwrap();
        let mut few = [0u8; 16];
        s.read_exact(&mut few).unwrap();
        drop(s);
    }

    let (mut ok, mut busy, mut slowest) = (0, 0, Duration::ZERO);
    for c in clients {
        let (o, b, s) = c.join().expect("a load client failed a request");
        ok += o;
        busy += b;
        slowest = slowest.max(s);
    }
    println!("load: {ok} requests served, {busy} answered 503, slowest {slowest:?}");
    assert!(ok >= 50, "only {ok} requests served in 3 s");
    // The slow client held one thread, not the others: no request waited for it.
    assert!(
        slowest < Duration::from_secs(3),
        "slowest request {slowest:?}"
    );
    let (reply, took) = slow.join().unwrap();
    assert!(reply.starts_with("HTTP/1.1 408"), "{reply}");
    assert!(took < Duration::from_secs(6), "cut off after {took:?}");
    assert_eq!(get(a, "/api/scene").status, 200);
}

/// On a scene without points the page triangulates them for the check by the cameras, as `homer
/// masks` and `homer remove` do, so its Propagate and Remove see the object's relief; a scene
/// with points, or the check turned off, leaves the geometry as loaded.
#[test]
fn the_page_triangulates_points_for_the_check_where_the_scene_has_none() {
    let dir = tempfile::tempdir().unwrap();
    let scene_dir = dir.path().join("scene");
    let synth = prompt_util::scene(&scene_dir, 256, 192);
    let out = dir.path().join("out");
    let mut config = homer::config::Config::default();
    config.points.matcher = homer::points::PointsMatcherKind::Builtin;

    let mut ws = Workspace::load(&scene_dir, &out, &WorkspaceOptions::default()).unwrap();
    let scene_points = ws.geometry.points.clone();
    assert!(!scene_points.is_empty(), "the generated scene has points");
    ws.complete_points_for_the_check(&config).unwrap();
    assert_eq!(
        ws.geometry.points, scene_points,
        "the scene's own points are kept"
    );
    assert!(ws.check_points.is_none());

    ws.geometry.points.clear();
    let mut off = config.clone();
    off.homm.posed.enabled = false;
    ws.complete_points_for_the_check(&off).unwrap();
    assert!(ws.geometry.points.is_empty() && ws.check_points.is_none());

    assert!(config.homm.posed.enabled, "the check is on by default");
    ws.complete_points_for_the_check(&config).unwrap();
    let count = match &ws.check_points {
        Some(homer::points::PointsOrigin::Triangulated { count, .. }) => *count,
        other => panic!("expected triangulated points, got {other:?}"),
    };
    assert_eq!(count, ws.geometry.points.len());
    assert!(count >= 50, "{count} points triangulated from 5 views");
    // The generated scene's own points span its surfaces: triangulated points lie among them
    // (within their bounding box grown by a tenth of its diagonal), not scattered by bad matches.
    let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for q in &scene_points {
        for k in 0..3 {
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
        }
    }
    let margin = (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f32>().sqrt() * 0.1;
    let inside = ws
        .geometry
        .points
        .iter()
        .filter(|p| (0..3).all(|k| p[k] >= lo[k] - margin && p[k] <= hi[k] + margin))
        .count();
    assert!(
        inside * 10 >= count * 9,
        "{inside} of {count} triangulated points among the scene's own"
    );

    // The page's Remove (the pipeline's, as `homer prompt` builds it) records them in its
    // report as `homer remove` does. Built-in models keep it quick; the recording is the same.
    config.homm.segmenter = homer::homm::SegmenterKind::Builtin;
    config.inpaint.method = homer::inpaint::InpainterKind::Patchmatch;
    let models = Models::from_config(&config, &ws).unwrap();
    let listener = Listener::bind("127.0.0.1", 0).unwrap();
    let a = listener.local_addr();
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let server = std::thread::spawn(move || {
        homer::serve::serve(&listener, &ws, &models, &ServeOptions::default(), &s)
    });
    let body = serde_json::to_string(&prompt_util::prompts_for(&synth)).unwrap();
    let started = post_json(a, "/api/remove", &body);
    assert_eq!(started.status, 202, "{}", started.text());
    let job = wait_job(
        a,
        started.json()["job"].as_u64().unwrap(),
        Duration::from_secs(300),
    );
    assert_eq!(job["state"], "done", "{job}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let recorded = &report["metrics"]["check_points"];
    assert_eq!(recorded["source"], "triangulated", "{report}");
    assert_eq!(recorded["count"].as_u64(), Some(count as u64), "{report}");
    assert_eq!(report["metrics"]["started_from"], "homer prompt");
    stop.store(true, Ordering::SeqCst);
    server.join().unwrap();
}
