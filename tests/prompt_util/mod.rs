//! Shared by the `homer prompt` and `homer view` tests: a generated scene on disk and a minimal HTTP/1.1 client
//! (raw requests, so a test can send what a browser would normalise away, such as `/out/../x`).

#![allow(dead_code)]

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use homer::homm::{ObjectPrompt, Prompts};
use homer::scene::Split;
use homer::synth::{SynthConfig, SynthScene, generate, write};

/// A small generated scene (5 training views with one object, 1 test view) written to `dir`.
pub fn scene(dir: &Path, width: u32, height: u32) -> SynthScene {
    let synth = generate(&SynthConfig {
        views: 5,
        test_views: 1,
        width,
        height,
        objects: 1,
        seed: 3,
        points: 200,
        ..Default::default()
    })
    .unwrap();
    write(&synth, dir).unwrap();
    synth
}

/// The first training view's name and the prompt a user would give for its object.
pub fn prompts_for(synth: &SynthScene) -> Prompts {
    let v = synth
        .views
        .iter()
        .find(|v| v.split == Split::Train && v.object_masks[0].count() > 100)
        .expect("a training view showing the object");
    Prompts {
        view: v.name.clone(),
        objects: vec![ObjectPrompt::from_mask(&v.object_masks[0]).unwrap()],
        keep_points: Vec::new(),
    }
}

pub struct Resp {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Resp {
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", self.text()))
    }
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
    /// The `error` message of a JSON error reply.
    pub fn error(&self) -> String {
        self.json()["error"]
            .as_str()
            .unwrap_or_else(|| panic!("no error message in {}", self.text()))
            .to_string()
    }
}

/// Sends `raw` (a whole request) and reads the reply to the end (requests say
/// `Connection: close`).
pub fn send(addr: SocketAddr, raw: &[u8]) -> Resp {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    s.write_all(raw).unwrap();
    let mut buf = Vec::new();
    s.read_to_end(&mut buf).unwrap();
    let split = buf
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .unwrap_or_else(|| panic!("no header end in {:?}", String::from_utf8_lossy(&buf)));
    let head = String::from_utf8_lossy(&buf[..split]).into_owned();
    let mut lines = head.split("\r\n");
    let status: u16 = lines
        .next()
        .and_then(|l| l.split(' ').nth(1))
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("bad status line in {head}"));
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    Resp {
        status,
        headers,
        body: buf[split + 4..].to_vec(),
    }
}

pub fn request(
    addr: SocketAddr,
    method: &str,
    path: &str,
    content_type: Option<&str>,
    body: &[u8],
) -> Resp {
    let mut raw = format!("{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n");
    if let Some(ct) = content_type {
        raw.push_str(&format!("Content-Type: {ct}\r\n"));
    }
    if method == "POST" || !body.is_empty() {
        raw.push_str(&format!("Content-Length: {}\r\n", body.len()));
    }
    raw.push_str("\r\n");
    let mut bytes = raw.into_bytes();
    bytes.extend_from_slice(body);
    send(addr, &bytes)
}

pub fn get(addr: SocketAddr, path: &str) -> Resp {
    request(addr, "GET", path, None, b"")
}

pub fn post_json(addr: SocketAddr, path: &str, body: &str) -> Resp {
    request(
        addr,
        "POST",
        path,
        Some("application/json"),
        body.as_bytes(),
    )
}

/// Polls `/api/job` until job `id` is no longer running (at most `limit`).
pub fn wait_job(addr: SocketAddr, id: u64, limit: Duration) -> serde_json::Value {
    let start = Instant::now();
    loop {
        let j = get(addr, "/api/job").json();
        if j["id"] == id && j["state"] != "running" {
            return j;
        }
        assert!(
            start.elapsed() < limit,
            "job {id} still running after {limit:?}: {j}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Percent-encodes a query value.
pub fn q(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' => {
                (b as char).to_string()
            }
            _ => format!("%{b:02X}"),
        })
        .collect()
}

/// A running `homer prompt` process, killed on drop; its log goes to `log`.
pub struct PromptProcess {
    pub child: std::process::Child,
    pub addr: SocketAddr,
    pub url: String,
    pub log: std::path::PathBuf,
}

impl PromptProcess {
    /// Starts `homer prompt ARGS --port 0` and waits for the address it prints.
    pub fn start(args: &[&std::ffi::OsStr], log: &Path) -> Self {
        Self::start_command("prompt", args, log)
    }

    /// Starts `homer COMMAND ARGS --port 0` (a command serving a page: prompt, view) and waits
    /// for the address it prints.
    pub fn start_command(command: &str, args: &[&std::ffi::OsStr], log: &Path) -> Self {
        use std::io::BufRead;
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_homer"))
            .arg(command)
            .args(args)
            .args(["--port", "0"])
            .stdout(std::process::Stdio::piped())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let mut lines = std::io::BufReader::new(stdout).lines();
        let url = loop {
            match lines.next() {
                Some(Ok(line)) => {
                    if let Some(rest) = line.strip_prefix("open ") {
                        break rest.split_whitespace().next().unwrap().to_string();
                    }
                }
                _ => {
                    let _ = child.kill();
                    panic!(
                        "homer {command} printed no address; its log:\n{}",
                        std::fs::read_to_string(log).unwrap_or_default()
                    );
                }
            }
        };
        // Keep reading what it prints (a removal prints a line): a closed pipe would make the
        // server's next print fail.
        std::thread::spawn(move || for _ in lines {});
        let addr: SocketAddr = url
            .trim_start_matches("http://")
            .trim_end_matches('/')
            .parse()
            .unwrap();
        Self {
            child,
            addr,
            url,
            log: log.to_path_buf(),
        }
    }

    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for PromptProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// What the browser tests need (Chromium, node, playwright-core), or why they cannot run.
pub fn browser_tools() -> Result<(PathBuf, PathBuf), String> {
    let chromium = PathBuf::from(
        std::env::var("HOMER_CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into()),
    );
    if !chromium.is_file() {
        return Err(format!(
            "{} not found (apt-get install chromium)",
            chromium.display()
        ));
    }
    let node = Command::new("node").arg("--version").output();
    if !node.is_ok_and(|o| o.status.success()) {
        return Err("node not found (apt-get install nodejs npm)".into());
    }
    let playwright = std::env::var("HOMER_PLAYWRIGHT_CORE")
        .map(PathBuf::from)
        .unwrap_or_else(|_| {
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join(".cache/playwright/node_modules/playwright-core")
        });
    if !playwright.join("package.json").is_file() {
        return Err(format!(
            "playwright-core not found at {} (scripts/fetch_playwright.sh)",
            playwright.display()
        ));
    }
    Ok((chromium, playwright))
}
