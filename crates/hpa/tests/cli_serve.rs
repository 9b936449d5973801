//! `hpa serve` as a process: it binds loopback by default, prints its address, answers HTTP on
//! it (page and API), refuses a bad bind address, and stops on SIGTERM.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

mod common;

struct Server {
    child: Child,
    addr: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start() -> Server {
    let mut child = common::command()
        .args(["serve", "--port", "0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start hpa serve");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line
        .split("http://")
        .nth(1)
        .and_then(|s| s.split('/').next())
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_string();
    Server { child, addr }
}

/// One HTTP/1.1 request; returns (status, body).
fn http(addr: &str, method: &str, path: &str, body: &str) -> (u16, String) {
    http_host(addr, addr, method, path, body)
}

/// One HTTP/1.1 request with the given `Host` header.
fn http_host(addr: &str, host: &str, method: &str, path: &str, body: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\n\
         Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    let mut resp = String::new();
    s.read_to_string(&mut resp).unwrap();
    let status = resp[9..12].parse().unwrap();
    let body = resp.split_once("\r\n\r\n").map(|x| x.1).unwrap_or("");
    (status, body.to_string())
}

#[test]
fn serve_binds_loopback_and_answers_the_page_and_the_api() {
    let server = start();
    assert!(server.addr.starts_with("127.0.0.1:"), "{}", server.addr);
    let (status, page) = http(&server.addr, "GET", "/", "");
    assert_eq!(status, 200);
    assert!(page.contains("hydrocortisone dosing assistant"));
    let (status, body) = http(
        &server.addr,
        "POST",
        "/api/recommend",
        r#"{"patient": "primary", "reference": 10, "days": 2, "compare": false, "sample_min": 60}"#,
    );
    assert_eq!(status, 200, "{body}");
    assert!(body.contains("\"schedule\""), "{body}");
    let (status, body) = http(
        &server.addr,
        "POST",
        "/api/recommend",
        r#"{"patient": "x"}"#,
    );
    assert_eq!(status, 400, "{body}");
}

#[cfg(unix)]
#[test]
fn serve_stops_on_sigterm() {
    let mut server = start();
    let pid = server.child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success()
    );
    for _ in 0..100 {
        if let Some(status) = server.child.try_wait().unwrap() {
            assert!(status.success(), "{status}");
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("hpa serve did not stop within 5 s of SIGTERM");
}

#[test]
fn serve_rejects_a_bad_bind_address() {
    let o = common::command()
        .args(["serve", "--bind", "localhost:80"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--bind"));
}

/// Whether the server has closed `s`: a read gives end of file or a reset within `wait`.
fn closed_by_server(s: &mut TcpStream, wait: Duration) -> bool {
    s.set_read_timeout(Some(wait)).unwrap();
    let mut buf = [0u8; 4096];
    loop {
        match s.read(&mut buf) {
            Ok(0) => return true,
            Ok(_) => continue, // an answer (e.g. 408) before the close
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return false;
            }
            Err(_) => return true,
        }
    }
}

/// Slow, idle and surplus clients on 127.0.0.1 only, bounded in number (at most 64 + 8
/// connections) and time (about 15 s): each is closed by the server, which keeps answering.
#[test]
fn serve_closes_slow_idle_and_surplus_connections_and_keeps_answering() {
    let server = start();
    assert!(server.addr.starts_with("127.0.0.1:"), "{}", server.addr);
    let connect = || {
        let s = TcpStream::connect(&server.addr).unwrap();
        s.set_write_timeout(Some(Duration::from_secs(5))).unwrap();
        s
    };
    // Headers that never end.
    let mut slow_headers: Vec<TcpStream> = (0..8)
        .map(|_| {
            let mut s = connect();
            s.write_all(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
                .unwrap();
            s
        })
        .collect();
    // A body that never arrives in full.
    let mut slow_body = connect();
    write!(
        slow_body,
        "POST /api/simulate HTTP/1.1\r\nHost: {}\r\nContent-Type: application/json\r\n\
         Content-Length: 100\r\n\r\n{{\"patient\"",
        server.addr
    )
    .unwrap();
    // One request answered, then the connection is kept alive and left idle.
    let mut idle = connect();
    write!(
        idle,
        "GET /api/presets HTTP/1.1\r\nHost: {}\r\n\r\n",
        server.addr
    )
    .unwrap();
    idle.set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let mut first = [0u8; 12];
    idle.read_exact(&mut first).unwrap();
    assert_eq!(&first[9..12], b"200");
    // A cross-site form post is not read as JSON.
    let mut s = connect();
    write!(
        s,
        "POST /api/recommend HTTP/1.1\r\nHost: {}\r\nContent-Type: text/plain\r\n\
         Content-Length: 22\r\nConnection: close\r\n\r\n{{\"patient\": \"primary\"}}",
        server.addr
    )
    .unwrap();
    let mut resp = String::new();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.read_to_string(&mut resp).unwrap();
    assert!(resp.starts_with("HTTP/1.1 415"), "{resp}");
    // Fill the connection limit (64 in all with the ones above); more are closed at once.
    let mut fillers: Vec<TcpStream> = (0..(64 - 10)).map(|_| connect()).collect();
    std::thread::sleep(Duration::from_millis(300));
    let mut surplus: Vec<TcpStream> = (0..8).map(|_| connect()).collect();
    for s in &mut surplus {
        assert!(
            closed_by_server(s, Duration::from_secs(3)),
            "a surplus connection stayed open"
        );
    }
    // Past the header time limit (5 s) and the body time limit (10 s), every one is closed.
    std::thread::sleep(Duration::from_secs(11));
    for s in slow_headers.iter_mut().chain(fillers.iter_mut()) {
        assert!(
            closed_by_server(s, Duration::from_secs(2)),
            "a slow-header connection stayed open"
        );
    }
    assert!(
        closed_by_server(&mut idle, Duration::from_secs(2)),
        "the idle connection stayed open"
    );
    assert!(
        closed_by_server(&mut slow_body, Duration::from_secs(2)),
        "the slow body stayed open"
    );
    let (status, _) = http(&server.addr, "GET", "/api/presets", "");
    assert_eq!(status, 200);
}
